"""The Simulator's public API: errors, isolation, determinism, divergence."""

import mujoco
import numpy as np
import pytest

from uwsim import (ConfigError, GaussMarkovChannel, GaussMarkovCurrent, SimulationDiverged,
                   Simulator, UnknownVehicleError, vehicle_names)


def test_ships_both_vehicles():
    assert {"lauv", "odin"} <= set(vehicle_names())


def test_unknown_vehicle_names_the_choices():
    with pytest.raises(UnknownVehicleError, match="unknown vehicle 'remus'.*lauv.*odin"):
        Simulator("remus")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dt": 0.0}, "dt: must be a positive"),
        ({"dt": float("nan")}, "dt: must be a positive"),
        ({"integrator": "rk4"}, "unknown integrator 'rk4'"),
        ({"current": [0.1, 0.2]}, r"current: expected shape \(3,\)"),
        ({"current": [0.1, np.nan, 0]}, "current: non-finite"),
        ({"seed": -1}, "seed: must be a non-negative integer"),
        ({"overrides": {"M_A": np.ones((5, 5))}}, r"M_A: expected shape \(6, 6\)"),
        ({"overrides": {"mass_kg": 3}}, "unknown parameter"),
        ({"overrides": {"M_A": np.diag([1, 1, 1, 1, 1, 1.0]) + np.eye(6, k=1)}}, "symmetric"),
        ({"overrides": {"D_l": -np.eye(6)}}, "positive semi-definite"),
    ],
)
def test_bad_arguments_raise_clear_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Simulator("lauv", **kwargs)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda s: s.reset(eta=[0, 0, 0]), r"eta: expected shape \(6,\)"),
        (lambda s: s.reset(nu=[0, 0, 0, 0, 0, np.inf]), "nu: non-finite"),
        (lambda s: s.apply_body_wrench([1, 2, 3]), r"tau: expected shape \(6,\)"),
        (lambda s: s.apply_body_wrench([np.nan] * 6), "tau: non-finite"),
        (lambda s: s.apply_body_wrench("push"), "tau: expected numbers"),
        (lambda s: s.step(-1), "non-negative integer"),
        (lambda s: s.step(1.5), "non-negative integer"),
    ],
)
def test_bad_state_and_commands_raise_clear_errors(call, match):
    sim = Simulator("odin")
    with pytest.raises(ConfigError, match=match):
        call(sim)


def test_runaway_stops_with_divergence_error():
    sim = Simulator("lauv", max_speed=5.0)
    sim.apply_body_wrench([1e5, 0, 0, 0, 0, 0])
    with pytest.raises(SimulationDiverged, match="diverged at t = .* exceeds max_speed = 5.0"):
        sim.step(2000)
    assert sim.time < 0.01  # stopped as soon as it ran away, not 10 s later


def test_non_finite_force_from_a_current_model_stops_the_run():
    from uwsim import FieldCurrent

    sim = Simulator("odin", current=FieldCurrent(lambda t, p: np.array([np.nan, 0, 0]),
                                                 lambda t, p: np.zeros(3)))
    with pytest.raises(SimulationDiverged):
        sim.step(10)


def test_exception_in_a_current_model_is_reported_not_swallowed():
    from uwsim import FieldCurrent

    def broken(t, p):
        raise KeyError("no data at this position")

    with pytest.raises(SimulationDiverged, match="KeyError.*no data at this position"):
        Simulator("odin", current=FieldCurrent(broken, lambda t, p: np.zeros(3)))


def run(sim, n=500):
    sim.reset([0, 0, 5, 0.1, 0, 0], [0.5, 0.1, 0, 0, 0, 0.2])
    sim.apply_body_wrench([3, 1, 0, 0, 0, 0.2])
    sim.step(n)
    return sim.eta, sim.nu


def test_simulators_side_by_side_do_not_interact():
    alone_lauv = run(Simulator("lauv"))
    alone_odin = run(Simulator("odin"))
    a, b = Simulator("lauv"), Simulator("odin")
    for s in (a, b):
        s.reset([0, 0, 5, 0.1, 0, 0], [0.5, 0.1, 0, 0, 0, 0.2])
        s.apply_body_wrench([3, 1, 0, 0, 0, 0.2])
    for _ in range(50):  # interleaved
        a.step(10)
        b.step(10)
    np.testing.assert_array_equal(a.eta, alone_lauv[0])
    np.testing.assert_array_equal(b.nu, alone_odin[1])


def test_other_mujoco_use_keeps_working():
    """The passive callback is installed only while a Simulator steps."""
    sim = Simulator("lauv")
    sim.step(10)
    assert mujoco.get_mjcb_passive() is None
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data)
    assert data.qvel[2] == pytest.approx(-9.81 * model.opt.timestep)  # plain free fall, no water


def test_user_callback_is_restored_after_stepping():
    calls = []

    def mine(m, d):
        calls.append(d.time)

    mujoco.set_mjcb_passive(mine)
    try:
        Simulator("odin").step(5)
        assert mujoco.get_mjcb_passive() is mine
        assert calls == []  # not called for the Simulator's own model
    finally:
        mujoco.set_mjcb_passive(None)


def gm_current():
    return GaussMarkovCurrent(
        speed=GaussMarkovChannel(mean=0.3, sigma=0.1, tau=20.0, lo=0.0, hi=0.6),
        direction=GaussMarkovChannel(mean=0.5, sigma=0.3, tau=30.0),
        sample_period=0.5,
    )


def test_same_seed_gives_bit_identical_run():
    runs = [run(Simulator("lauv", current=gm_current(), seed=7), 2000) for _ in range(2)]
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    other = run(Simulator("lauv", current=gm_current(), seed=8), 2000)
    assert np.abs(other[0] - runs[0][0]).max() > 1e-6


def test_reset_replays_the_same_run():
    sim = Simulator("odin", current=gm_current(), seed=3)
    first = run(sim, 1000)
    second = run(sim, 1000)
    np.testing.assert_array_equal(first[0], second[0])


def test_state_properties_are_copies_in_fossen_conventions():
    sim = Simulator("lauv")
    sim.reset([1.0, 2.0, 3.0, 0.1, 0.2, 0.3], [0.4, 0.5, 0.6, 0.07, 0.08, 0.09])
    np.testing.assert_allclose(sim.eta, [1.0, 2.0, 3.0, 0.1, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(sim.nu, [0.4, 0.5, 0.6, 0.07, 0.08, 0.09], atol=1e-12)
    eta = sim.eta
    eta[0] = 99.0
    assert sim.eta[0] == pytest.approx(1.0)
    assert sim.time == 0.0 and sim.dt == 0.005
    for key in ("M_RB", "M_A", "D_l", "D_q", "r_g", "r_b"):
        assert isinstance(getattr(sim.params, key), np.ndarray)
    assert sim.params.W > 0 and sim.params.B > 0


def test_a_scene_with_mujocos_fluid_model_is_refused():
    from uwsim.catalog import vehicle_dir

    xml = (vehicle_dir("odin") / "odin.xml").read_text().replace('density="0"', 'density="1000"')
    with pytest.raises(ConfigError, match="fluid model"):
        Simulator("odin", xml=xml)
