"""The compiled water callback (uwsim.plant.native) against the Python reference path.

If the compiled callback cannot be built here, every test fails with the reason;
set UWSIM_NO_NATIVE=1 to skip them instead (for machines without a C compiler).
"""

from __future__ import annotations


import mujoco
import numpy as np
import pytest

import uwsim
from uwsim.catalog import vehicle_names
from uwsim.plant.pointmass import is_point_mass

VEHICLES = [v for v in vehicle_names() if not is_point_mass(v)]  # the Fossen vehicles
DT = 1e-3


pytestmark = pytest.mark.usefixtures("native_required")  # conftest: fail where C cannot be built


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
    assert "FieldCurrent is arbitrary Python code" in sim.native_reason
    assert not uwsim.Simulator("lauv", native=False).native
    with pytest.raises(uwsim.ConfigError, match="ConstantCurrent or a GaussMarkovCurrent"):
        uwsim.Simulator("lauv", current=field, native=True)
    with pytest.raises(uwsim.ConfigError, match="native"):
        uwsim.Simulator("lauv", native="yes")
    gm = uwsim.Simulator("lauv", current=_gauss_markov(0.5))
    assert gm.native and gm.native_reason is None

    class MyCurrent(uwsim.GaussMarkovCurrent):  # may change the equations: Python
        pass

    sub = uwsim.Simulator("lauv", current=MyCurrent(*_gauss_markov(0.5).channels))
    assert not sub.native and "MyCurrent" in sub.native_reason


# ------------------------------------------------------------ Gauss-Markov current

def _gauss_markov(sample_period: float) -> uwsim.GaussMarkovCurrent:
    """A lively current: speed, direction and vertical angle all move within a second.

    Its acceleration (the slope of each segment, ~ sigma sqrt(2 P / tau) / P) is
    0.1-20 m/s^2 for these periods, so every a_c term (Froude-Krylov, M_A nu_c') is
    a force of tens of newtons.
    """
    return uwsim.GaussMarkovCurrent(
        speed=uwsim.GaussMarkovChannel(mean=0.4, sigma=0.2, tau=2.0, lo=0.0, hi=1.0),
        direction=uwsim.GaussMarkovChannel(mean=0.5, sigma=1.0, tau=1.0),
        vertical=uwsim.GaussMarkovChannel(mean=0.0, sigma=0.2, tau=1.0, lo=-0.5, hi=0.5),
        sample_period=sample_period,
    )


# shorter than dt (every step straddles two or three sample times), equal to dt (the
# sample times fall on the step times, up to the round-off of the accumulated time),
# not a multiple of dt (one step in 3.7 straddles one), and long
GM_PERIODS = (0.4 * DT, DT, 3.7 * DT, 0.25)


def _run_gm(vehicle, integrator, native, period, seed, steps=3000, history=False):
    """A random start and three random wrenches in a Gauss-Markov current (seeded)."""
    eta, nu, _, _ = _random_case(seed)
    taus = np.random.default_rng(100 + seed).uniform(-20.0, 20.0, (3, 6)) * [1, 1, 1, 0.1, 1, 1]
    current = None if period is None else _gauss_markov(period)  # None: still water
    sim = uwsim.Simulator(vehicle, dt=DT, integrator=integrator, current=current, seed=seed, native=native)
    assert sim.native is native
    sim.reset(eta=eta, nu=nu)
    currents = []
    for tau in taus:
        sim.apply_body_wrench(tau)
        if history:
            for _ in range(steps // len(taus)):
                sim.step(1)
                currents.append(sim.current_velocity_n)
        else:
            sim.step(steps // len(taus))
    return sim, np.array(currents)


@pytest.mark.parametrize("period", GM_PERIODS)
@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_native_matches_python_gauss_markov(vehicle, integrator, period):
    """A Gauss-Markov current, compiled and in Python: round-off only.

    3 s with three random wrenches; the C side computes v_c_n and a_c_n at each
    stage's d->time (RK4: t, t + dt/2, t + dt/2, t + dt) from the segments handed
    over. As in test_native_matches_python, round-off grows to ~1e-14 (measured
    <= 9e-15 over these 16 cases), and 1e-9 still catches any wrong or missing term:
    a current force of tens of newtons on a 20-70 kg body moves it by far more than
    1e-9 in 3 s; evaluating an RK4 stage at the step's start time shifts the current
    by a_c dt/2 there, and taking the neighbouring segment at a sample time changes
    a_c for that stage (measured: each such mistake, and dropping any a_c term,
    shows at >5e-4 in every case).
    """
    py, _ = _run_gm(vehicle, integrator, False, period, seed=5)
    c, _ = _run_gm(vehicle, integrator, True, period, seed=5)
    assert py.time == c.time == pytest.approx(3.0)
    np.testing.assert_allclose(c.data.qpos, py.data.qpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.data.qvel, py.data.qvel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.eta, py.eta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.nu, py.nu, rtol=0, atol=1e-9)
    # the current mattered: the same run in still water ends elsewhere
    still, _ = _run_gm(vehicle, integrator, True, None, seed=5)
    assert np.abs(still.eta[:3] - c.eta[:3]).max() > 0.05


@pytest.mark.parametrize("integrator", ["RK4", "Euler", "implicitfast"])
def test_callback_stage_times_lie_within_the_step(integrator):
    """What the hand-over relies on: MuJoCo calls the callback at d->time within [t, t + dt].

    mj_RungeKutta sets d->time = t + C_i dt before each stage (RK4: t, t + dt/2,
    t + dt/2, t + dt); the other integrators call it once, at t.
    """
    sim = uwsim.Simulator("lauv", dt=DT, integrator=integrator, current=_gauss_markov(0.01), native=False)
    seen = []
    apply_water = sim.water._apply_water
    sim.water._apply_water = lambda m, d: (seen.append(d.time), apply_water(m, d))
    for _ in range(20):
        t = sim.time
        seen.clear()
        sim.step(1)
        if integrator == "RK4":
            assert seen == [t, t + 0.5 * DT, t + 0.5 * DT, t + DT]
        else:
            assert seen == [t]
        assert sim.time == t + DT


def _gauss_markov_reference(current: uwsim.GaussMarkovCurrent, seed: int, t: np.ndarray) -> np.ndarray:
    """v_c_n (len(t), 3) by the definition, independently of the class: samples x_0 = the means,
    x_{k+1} the exact Ornstein-Uhlenbeck step over P (GaussMarkovChannel.step) with three normals
    of default_rng(seed) per sample, joined linearly, then [V, beta, alpha] to NED."""
    P, rng = current.sample_period, np.random.default_rng(seed)
    k = np.floor(t / P).astype(int)
    x = [np.array([c.mean for c in current.channels])]
    for _ in range(k.max() + 1):
        xi = rng.standard_normal(3)
        x.append(np.array([c.step(x[-1][i], P, xi[i]) for i, c in enumerate(current.channels)]))
    x = np.array(x)
    s = (t / P - k)[:, None]
    V, beta, alpha = ((1 - s) * x[k] + s * x[k + 1]).T
    return np.stack([V * np.cos(alpha) * np.cos(beta), V * np.cos(alpha) * np.sin(beta), V * np.sin(alpha)], axis=1)


@pytest.mark.parametrize("period, straddling", [(0.4 * DT, 1.0), (3.7 * DT, 1 / 3.7)])
def test_gauss_markov_steps_straddle_sample_times(period, straddling):
    """RK4 steps whose stages (t, t + dt/2, t + dt) fall in two or more segments of the current:
    every step at P = 0.4 dt, one in 3.7 at P = 3.7 dt (counted from the simulators' own times).

    Stepped side by side, the compiled simulator (segments handed over by
    NativeHydro.hand_over, the window covering each step's [t, t + dt]) and the Python one
    stay within round-off after every step (1e-9, as in test_native_matches_python_gauss_markov:
    a stage current from the wrong segment shows at > 5e-4), and the Python current after each
    step equals the definition's value (_gauss_markov_reference) to 1e-12 (a few ulps of the
    interpolation and the exp / sqrt of the exact steps).
    """
    sims = [uwsim.Simulator("lauv", dt=DT, integrator="RK4", current=_gauss_markov(period), seed=3, native=flag)
            for flag in (False, True)]
    for sim in sims:
        sim.reset(eta=[0, 0, 10, 0, 0, 0], nu=[1.0, 0, 0, 0, 0, 0])
        sim.apply_body_wrench([5.0, 0, 1.0, 0, 0.5, 0.5])
    py, c = sims
    assert c.native and not py.native
    t_start, t_end, v_py = [], [], []
    for _ in range(300):
        t_start.append(c.time)
        for sim in sims:
            sim.step(1)
        t_end.append(c.time)
        lo, hi = c.water.native_hydro.window
        assert lo <= t_start[-1] / period and t_end[-1] / period < hi
        np.testing.assert_allclose(c.data.qpos, py.data.qpos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(c.data.qvel, py.data.qvel, rtol=0, atol=1e-9)
        v_py.append(py.current_velocity_n)
    t_start, t_end = np.array(t_start), np.array(t_end)
    straddles = np.floor(t_end / period) > np.floor(t_start / period)
    assert np.mean(straddles) == pytest.approx(straddling, abs=0.01)
    np.testing.assert_allclose(v_py, _gauss_markov_reference(py.current, 3, t_end), rtol=0, atol=1e-12)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_native_forward_matches_python_gauss_markov(vehicle):
    """forward() in a Gauss-Markov current, mid-segment and after some steps: same accelerations."""
    eta, nu, taus, _ = _random_case(8)
    sims = [uwsim.Simulator(vehicle, current=_gauss_markov(0.0137), seed=4, native=flag)
            for flag in (False, True)]
    for sim in sims:
        sim.reset(eta=eta, nu=nu)
        sim.apply_body_wrench(taus[0])
        sim.step(7)
        sim.forward()
    np.testing.assert_allclose(sims[1].acceleration_b, sims[0].acceleration_b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sims[1].data.qfrc_passive, sims[0].data.qfrc_passive, rtol=0, atol=1e-9)


@pytest.mark.parametrize("period", [0.4 * DT, 3.7 * DT])
@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
def test_gauss_markov_same_seed_same_current_on_both_paths(integrator, period):
    """Same seed, same current history, bit for bit: the Python side draws the samples for both.

    The compiled path draws samples ahead of time (to hand them over); they come from
    the same generator in the same order, so the current at every step is identical,
    and so is what the C side was given: x_k of the definition (mean start, exact
    Ornstein-Uhlenbeck steps with the seed's normals, three per sample).
    """
    py, hist_py = _run_gm("lauv", integrator, False, period, seed=9, steps=600, history=True)
    c, hist_c = _run_gm("lauv", integrator, True, period, seed=9, steps=600, history=True)
    np.testing.assert_array_equal(hist_c, hist_py)
    assert np.ptp(hist_c, axis=0).max() > 0.05  # it did vary
    other, hist_other = _run_gm("lauv", integrator, True, period, seed=10, steps=600, history=True)
    assert np.abs(hist_other - hist_c).max() > 1e-3
    # the samples in the C context: those of the definition, drawn from the seed
    native = c.water.native_hydro
    k0, n = int(native._ctx.gm_k0), native._ctx.gm_n
    assert n >= 2 and k0 * period <= c.time
    rng = np.random.default_rng(9)
    channels = c.current.channels
    x, expected = np.array([ch.mean for ch in channels]), []
    for k in range(k0 + n):
        if k >= k0:
            expected.append(x)
        xi = rng.standard_normal(3)
        x = np.array([ch.step(x[i], period, xi[i]) for i, ch in enumerate(channels)])
    np.testing.assert_array_equal(native._gm_buffer[:n], np.array(expected))


def test_gauss_markov_samples_ahead_leave_the_path_unchanged():
    """GaussMarkovCurrent.samples (the hand-over's source) does not change what queries see."""
    ts = np.arange(0.0, 3.0, 0.013)
    ref = _gauss_markov(0.1)
    ref.reset(np.random.default_rng(2))
    expected = np.array([np.concatenate([ref.velocity(t, None), ref.acceleration(t, None)]) for t in ts])
    cur = _gauss_markov(0.1)
    cur.reset(np.random.default_rng(2))
    got = []
    for i, t in enumerate(ts):
        if i % 17 == 0:  # draw ahead now and then, by various amounts
            k = int(np.floor(t / 0.1))
            x = cur.samples(k, k + 2 + i % 5)
            assert x.shape == (3 + i % 5, 3)
        got.append(np.concatenate([cur.velocity(t, None), cur.acceleration(t, None)]))
    np.testing.assert_array_equal(np.array(got), expected)
    with pytest.raises(uwsim.ConfigError, match="before its present segment"):
        cur.samples(0, 3)


def test_gauss_markov_missing_segment_fails_loudly():
    """A stage whose segment was not handed over stops the run (never extrapolates).

    The C loop of steps checks the samples itself before each step (and returns to Python
    for a hand-over); forward() trusts Python's record of them, so emptying the buffer
    behind Python's back leaves the callback without its segment.
    """
    sim = uwsim.Simulator("lauv", dt=DT, current=_gauss_markov(0.01), native=True)
    sim.step(5)
    sim.water.native_hydro._ctx.gm_n = 0  # as if the hand-over had been skipped
    with pytest.raises(uwsim.SimulationDiverged, match="no Gauss-Markov segment for t = 0.005"):
        sim.forward()
    assert sim.time == pytest.approx(0.005)
    with pytest.raises(uwsim.SimulationDiverged):  # stays failed until reset
        sim.step(1)
    sim.reset()
    sim.step(20)
    assert sim.time == pytest.approx(0.02)


def test_gauss_markov_with_actuators_matches_python():
    """The actuator path (a step at a time, wrench held) hands segments over too."""
    sims = []
    for flag in (False, True):
        sim = uwsim.Simulator("lauv", dt=DT, current=_gauss_markov(3.7 * DT), seed=1, native=flag)
        sim.reset(eta=[0, 0, 5, 0, 0, 0.2], nu=[1.0, 0, 0, 0, 0, 0])
        sim.set_desired_wrench([20.0, 0, 0, 0, 0, 1.0], allocator="pinv")
        sim.step(500)
        sims.append(sim)
    np.testing.assert_allclose(sims[1].data.qpos, sims[0].data.qpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sims[1].data.qvel, sims[0].data.qvel, rtol=0, atol=1e-9)
