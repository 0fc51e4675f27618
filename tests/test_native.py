"""The compiled water callback (uwsim.native) against the Python reference path.

If the compiled callback cannot be built here, every test fails with the reason;
set UWSIM_NO_NATIVE=1 to skip them instead (for machines without a C compiler).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

import uwsim
from uwsim import native as uwsim_native

VEHICLES = ("lauv", "odin")
DT = 1e-3


@pytest.fixture(autouse=True)
def _require_native():
    reason = uwsim_native.unavailable_reason()
    if reason is None:
        return
    if os.environ.get("UWSIM_NO_NATIVE"):
        pytest.skip(f"UWSIM_NO_NATIVE is set and the compiled callback is unavailable: {reason}")
    pytest.fail(f"compiled hydrodynamics unavailable: {reason} (set UWSIM_NO_NATIVE=1 to skip)")


def _random_case(seed: int):
    """Initial pose and velocity, two body wrenches and a constant current, drawn from seed."""
    rng = np.random.default_rng(seed)
    eta = np.concatenate([rng.uniform(-2, 2, 3) + [0, 0, 10], rng.uniform(-0.5, 0.5, 3)])
    nu = np.concatenate([rng.uniform(-1.0, 1.0, 3), rng.uniform(-0.5, 0.5, 3)])
    taus = rng.uniform(-20.0, 20.0, (2, 6)) * [1, 1, 1, 0.1, 1, 1]
    current = rng.uniform(-0.5, 0.5, 3)
    return eta, nu, taus, current


def _run(vehicle, integrator, native, eta, nu, taus, current, steps=2000):
    sim = uwsim.Simulator(vehicle, dt=DT, integrator=integrator, current=current, native=native)
    assert sim.native is native
    sim.reset(eta=eta, nu=nu)
    for tau in taus:  # the wrench changes halfway
        sim.apply_body_wrench(tau)
        sim.step(steps // len(taus))
    return sim


@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("seed", [0, 1])
def test_native_matches_python(vehicle, integrator, seed):
    """Same equations in C and numpy: only the floating-point summation order differs.

    Round-off (~1e-16 relative) grows over 2000 steps of a damped, stable system to
    ~1e-14 here; 1e-9 leaves a wide margin yet catches any wrong term, which shows
    at the size of the force times dt (>1e-6).
    """
    case = _random_case(seed)
    py = _run(vehicle, integrator, False, *case)
    c = _run(vehicle, integrator, True, *case)
    assert py.time == c.time == pytest.approx(2.0)
    np.testing.assert_allclose(c.data.qpos, py.data.qpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.data.qvel, py.data.qvel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.eta, py.eta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.nu, py.nu, rtol=0, atol=1e-9)
    # it moved: the comparison is not between two resting vehicles
    assert np.linalg.norm(c.eta[:3] - case[0][:3]) > 0.1


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_native_forward_matches_python(vehicle):
    """forward() runs the water callback too: same accelerations (round-off only)."""
    eta, nu, taus, current = _random_case(7)
    sims = [uwsim.Simulator(vehicle, current=current, native=flag) for flag in (False, True)]
    for sim in sims:
        sim.reset(eta=eta, nu=nu)
        sim.apply_body_wrench(taus[0])
        sim.forward()
    np.testing.assert_allclose(sims[1].acceleration_b, sims[0].acceleration_b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sims[1].data.qfrc_passive, sims[0].data.qfrc_passive, rtol=0, atol=1e-9)


@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
def test_native_divergence_raises_like_python(integrator):
    """A huge wrench beyond a small max_speed stops both paths at the same time, same message."""
    errors = []
    for flag in (False, True):
        sim = uwsim.Simulator("lauv", dt=DT, integrator=integrator, max_speed=2.0, native=flag)
        sim.apply_body_wrench([5000.0, 0, 0, 0, 0, 0])
        with pytest.raises(uwsim.SimulationDiverged, match="exceeds max_speed = 2.0") as info:
            sim.step(5000)
        assert sim.time < 1.0  # stopped at the divergence, not after all 5000 steps
        errors.append(info.value)
        with pytest.raises(uwsim.SimulationDiverged):  # stays failed until reset
            sim.step(1)
        sim.reset()  # clears the failure (native flag included) and the wrench
        sim.step(100)
        assert sim.time == pytest.approx(0.1)
    assert str(errors[1]) == str(errors[0])
    assert errors[1].time == errors[0].time


@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
def test_two_native_simulators_interleaved(integrator):
    """Each simulator's context serves only its own MjData: alternating steps change nothing."""
    cases = {"lauv": _random_case(11), "odin": _random_case(12)}
    alone = {v: _run(v, integrator, True, *case, steps=1000) for v, case in cases.items()}
    sims = {}
    for v, (eta, nu, _, current) in cases.items():
        sims[v] = uwsim.Simulator(v, dt=DT, integrator=integrator, current=current, native=True)
        sims[v].reset(eta=eta, nu=nu)
    for tau_index in (0, 1):  # as in _run: the wrench changes halfway
        for v, sim in sims.items():
            sim.apply_body_wrench(cases[v][2][tau_index])
        for _ in range(50):
            for sim in sims.values():
                sim.step(10)
    for v, sim in sims.items():  # same code, same order of operations: bit for bit
        np.testing.assert_array_equal(sim.data.qpos, alone[v].data.qpos)
        np.testing.assert_array_equal(sim.data.qvel, alone[v].data.qvel)


def test_native_and_python_simulators_interleaved():
    eta, nu, taus, current = _random_case(3)
    ref = _run("lauv", "RK4", True, eta, nu, taus[:1], current, steps=300)
    sim = uwsim.Simulator("lauv", dt=DT, current=current, native=True)
    other = uwsim.Simulator("odin", dt=DT, current=current, native=False)
    sim.reset(eta=eta, nu=nu)
    sim.apply_body_wrench(taus[0])
    for _ in range(30):
        sim.step(10)
        other.step(10)
    np.testing.assert_array_equal(sim.data.qpos, ref.data.qpos)
    np.testing.assert_array_equal(sim.data.qvel, ref.data.qvel)


def test_callbacks_restored_and_compiling_works():
    before = mujoco.get_mjcb_passive()
    sim = uwsim.Simulator("lauv", dt=DT, current=[0.3, 0, 0], native=True)
    sim.step(50)
    assert mujoco.get_mjcb_passive() is before
    mujoco.MjModel.from_xml_string("<mujoco/>")
    # plain MuJoCo on the same model is untouched by the (uninstalled) callback
    d = mujoco.MjData(sim.model)
    mujoco.mj_step(sim.model, d)
    assert np.all(d.qfrc_passive == 0.0)


def test_native_choice():
    field = uwsim.FieldCurrent(lambda t, p: np.array([0.1, 0.0, 0.0]))
    assert uwsim.Simulator("lauv").native
    assert uwsim.Simulator("lauv").native_reason is None
    sim = uwsim.Simulator("lauv", current=field)
    assert not sim.native and "ConstantCurrent" in sim.native_reason
    assert not uwsim.Simulator("lauv", native=False).native
    with pytest.raises(uwsim.ConfigError, match="ConstantCurrent"):
        uwsim.Simulator("lauv", current=field, native=True)
    with pytest.raises(uwsim.ConfigError, match="native"):
        uwsim.Simulator("lauv", native="yes")
