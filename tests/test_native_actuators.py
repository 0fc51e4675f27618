"""The compiled actuators (uwsim.plant.native.NativeActuators, native/actuators.c) against Python.

Every actuator type of the shipped vehicles is covered: thrusters commanded in thrust (ODIN,
BlueROV2: lag, rate limit, asymmetric saturation, dead band), a rotor thruster (the LAUV's
propeller: T = k omega |omega|) and fins (the LAUV's four: servo lag, rate and angle limits,
lift and drag from the flow relative to the water, stall). Both paths evaluate the one
definition (uwsim.dynamics.actuator_models through uwsim.plant.actuator_kernel): C generated
from it against CasADi evaluating it, so these tests hold the generated code, the C loop and
the packing of coefficients to the Python step; the physics itself is checked against hand
values and the independent oracle tests/actuator_reference.py in tests/test_actuators.py. If
the compiled code cannot be built here, every test fails with the reason; set
UWSIM_NO_NATIVE=1 to skip them instead (as tests/test_native.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import uwsim
from uwsim import ConfigError
from uwsim.plant import native as uwsim_native

VEHICLES = ("lauv", "odin", "bluerov2")
DT = 1e-3


pytestmark = pytest.mark.usefixtures("native_required")  # conftest: fail where C cannot be built


def _ranges(act) -> tuple[np.ndarray, np.ndarray]:
    """Each actuator's command range (N, rad/s or rad), in names order."""
    lo = [t.command_min for t in act.thrusters] + [-f.angle_limit for f in act.fins]
    hi = [t.command_max for t in act.thrusters] + [f.angle_limit for f in act.fins]
    return np.array(lo), np.array(hi)


def _commands(act, rng) -> np.ndarray:
    """Random commands up to 1.5x each range (so some saturate), a few inside the dead bands."""
    lo, hi = _ranges(act)
    u = rng.uniform(1.5 * lo, 1.5 * hi)
    dead = np.array([t.dead_band for t in act.thrusters] + [0.0] * act.n_fins)
    inside = rng.random(act.n) < 0.25
    return np.where(inside & (dead > 0), 0.5 * dead * rng.uniform(-1, 1, act.n), u)


def _flows(rng, count: int) -> np.ndarray:
    """Body velocities through the water (FRD): forward, astern, sideways, spinning, still."""
    nu = np.concatenate([rng.uniform(-2.0, 2.0, (count, 3)), rng.uniform(-1.0, 1.0, (count, 3))], axis=1)
    nu[0] = 0.0  # no flow: atan2(0, 0) and V = 0
    nu[1] = [-1.5, 0, 0, 0, 0, 0]  # astern: the angle of attack folds through +-pi/2
    return nu


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_compiled_actuator_step_equals_the_python_step(vehicle):
    """One step at a time from the same states: C and CasADi evaluate the same expressions.

    Commands change every 50 steps (saturation, dead band and rate limits all reached), the
    flow every step, and an actuator sticks at a value midway. Differences are round-off of
    the sums (1e-15 of the wrench); 1e-9 is the tolerance the compiled paths share.
    """
    rng = np.random.default_rng(["lauv", "odin", "bluerov2"].index(vehicle))
    sim = uwsim.Simulator(vehicle, dt=DT)
    py = sim.actuators.copy_specification()
    c_set = sim.actuators.copy_specification()
    compiled = uwsim_native.NativeActuators(c_set, np.zeros(6))
    lo, hi = _ranges(py)
    stuck = py.names[-1]
    for act in (py, c_set):
        act.set_fault(stuck, value=0.5 * hi[-1], time=0.3)
    flows = _flows(rng, 600)
    hit = {"saturated": False, "dead band": False, "rate limit": False, "stall": False}
    dt = 0.01  # long enough for the rate limits of ODIN (seed 002's 0.9 s ramp) and the fins to act
    for k, nu_r in enumerate(flows):
        t = k * dt
        if k % 50 == 0:
            u = _commands(py, rng)
            py.set_commands(u)
            c_set.set_commands(u)
            hit["saturated"] |= bool(np.any((u < lo) | (u > hi)))
            hit["dead band"] |= any(0 < abs(u[i]) < th.dead_band for i, th in enumerate(py.thrusters))
        before = py.outputs
        tau_py = py.step(dt, t, nu_r).copy()
        tau_c = compiled.step(dt, t, nu_r)
        step = np.concatenate([py._t_step, py._f_step])
        hit["rate limit"] |= bool(np.any(np.isclose(np.abs(py.outputs - before), step, rtol=1e-12)))
        hit["stall"] |= bool(np.any(np.abs(py.state().fin_alpha) > np.array([f.stall_angle for f in py.fins]))
                             if py.n_fins else True)
        np.testing.assert_allclose(c_set.outputs, py.outputs, rtol=0, atol=1e-12)
        np.testing.assert_allclose(c_set.state().fin_alpha, py.state().fin_alpha, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tau_c, tau_py, rtol=0, atol=1e-9)
        assert c_set.state().time == py.state().time
    assert c_set.outputs[-1] == py.outputs[-1] == 0.5 * hi[-1]  # stuck since t = 0.3 s
    expected = {"saturated", "stall"}
    expected |= {"dead band"} if any(t.dead_band > 0 for t in py.thrusters) else set()
    expected |= {"rate limit"} if np.isfinite(step).any() else set()
    assert {name for name, seen in hit.items() if seen} >= expected, hit


def _actuated_run(vehicle, integrator, seed, **paths):
    """A long run through the actuators: new commands every 0.5 s, a fault at 1.2 s cleared at
    2.5 s, a body wrench too, in a constant current; returns the Simulator."""
    rng = np.random.default_rng(seed)
    sim = uwsim.Simulator(vehicle, dt=DT, integrator=integrator, current=rng.uniform(-0.3, 0.3, 3), **paths)
    sim.reset(eta=[0, 0, 10, 0.1, -0.1, 0.3], nu=[1.2, 0.1, -0.1, 0.05, 0.05, -0.05])
    sim.apply_body_wrench(rng.uniform(-2, 2, 6))
    lo, hi = _ranges(sim.actuators)
    stuck = int(rng.integers(sim.actuators.n))
    sim.set_fault(sim.actuators.names[stuck], value=0.3 * hi[stuck], time=1.2)
    for k in range(8):
        sim.set_actuator_commands(0.6 * _commands(sim.actuators, rng))
        if k == 5:
            sim.clear_faults()
        sim.step(250 if k % 2 else 1)
        sim.step(250 if k % 2 else 499)  # the runner's way: several calls per control period
    return sim


@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_compiled_actuators_match_python_over_a_long_run(vehicle, integrator):
    """4 s (4000 steps) with mid-run command changes, a fault and its repair: the compiled
    actuators in the C loop against the Python actuators, on the same compiled water.

    As for the water callback (tests/test_native.py), only round-off differs; it grows over
    a damped, stable run to far below 1e-9, while any wrong term shows at the size of a
    force times dt (> 1e-6).
    """
    py = _actuated_run(vehicle, integrator, 3, native=True, native_actuators=False)
    c = _actuated_run(vehicle, integrator, 3, native=True, native_actuators=True)
    assert py.compute_paths["actuators"] == "python" and c.compute_paths["actuators"] == "compiled"
    assert py.time == c.time == pytest.approx(4.0)
    for got, want in ((c.data.qpos, py.data.qpos), (c.data.qvel, py.data.qvel),
                      (c.actuators.outputs, py.actuators.outputs), (c.actuator_wrench, py.actuator_wrench),
                      (c.applied_wrench, py.applied_wrench),
                      (c.actuator_state().fin_alpha, py.actuator_state().fin_alpha)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert c.actuator_state().time == py.actuator_state().time
    assert np.linalg.norm(c.eta[:3] - [0, 0, 10]) > 0.5  # it moved
    assert np.any(c.actuators.outputs != 0.0)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_all_compiled_matches_all_python(vehicle):
    """The whole compiled path (water and actuators in C) against the whole Python path."""
    py = _actuated_run(vehicle, "RK4", 5, native=False)
    c = _actuated_run(vehicle, "RK4", 5)
    assert py.compute_paths == {"water": "python", "water_reason": "native=False was asked for",
                                "actuators": "python",
                                "actuators_reason": "the water callback runs in Python: native=False was asked for"}
    assert c.compute_paths == {"water": "compiled", "water_reason": None, "actuators": "compiled",
                               "actuators_reason": None}
    np.testing.assert_allclose(c.data.qpos, py.data.qpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.data.qvel, py.data.qvel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.actuators.outputs, py.actuators.outputs, rtol=0, atol=1e-9)


def _gauss_markov(period):
    return uwsim.GaussMarkovCurrent(
        speed=uwsim.GaussMarkovChannel(mean=0.3, sigma=0.1, tau=20.0, lo=0.0, hi=0.6),
        direction=uwsim.GaussMarkovChannel(mean=0.5, sigma=0.3, tau=30.0),
        vertical=uwsim.GaussMarkovChannel(mean=0.0, sigma=0.05, tau=30.0, lo=-0.2, hi=0.2),
        sample_period=period,
    )


def test_compiled_actuators_in_a_gauss_markov_current_match_python():
    """The C loop stops for each hand-over of the current's samples and goes on: the fins see
    the same flow relative to the water as in Python (samples every 3.7 steps: hand-overs
    fall inside the calls)."""
    sims = []
    for flag in (False, True):
        sim = uwsim.Simulator("lauv", dt=DT, current=_gauss_markov(3.7 * DT), seed=1, native_actuators=flag)
        sim.reset(eta=[0, 0, 5, 0, 0, 0.2], nu=[1.0, 0, 0, 0, 0, 0])
        sim.set_actuator_commands([150.0, 0.2, -0.1, 0.05, -0.3])
        sim.step(700)
        sims.append(sim)
    assert sims[1].compute_paths["actuators"] == "compiled"
    np.testing.assert_allclose(sims[1].data.qpos, sims[0].data.qpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sims[1].data.qvel, sims[0].data.qvel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sims[1].actuator_wrench, sims[0].actuator_wrench, rtol=0, atol=1e-9)


def test_native_actuators_choice():
    """None follows the water; True is refused, with the reason, when the water runs in Python."""
    assert uwsim.Simulator("odin").compute_paths["actuators"] == "compiled"
    field = uwsim.FieldCurrent(lambda t, p: np.array([0.1, 0.0, 0.0]))
    sim = uwsim.Simulator("odin", current=field)
    assert sim.compute_paths["actuators"] == "python"
    assert "FieldCurrent" in sim.compute_paths["actuators_reason"]
    with pytest.raises(ConfigError, match="compiled actuators unavailable.*native=False"):
        uwsim.Simulator("odin", native=False, native_actuators=True)
    with pytest.raises(ConfigError, match="native_actuators"):
        uwsim.Simulator("odin", native_actuators="yes")


def test_compiled_run_stops_at_a_divergence_like_python():
    """A runaway under the compiled actuators raises SimulationDiverged at the same step."""
    times = []
    for flag in (False, True):
        sim = uwsim.Simulator("odin", dt=DT, max_speed=0.2, native_actuators=flag)
        sim.reset(eta=[0, 0, 5, 0, 0, 0])
        sim.set_actuator_commands({"thruster_h1": 40.0})
        with pytest.raises(uwsim.SimulationDiverged):
            sim.step(20000)
        times.append(sim.time)
    assert times[0] == times[1] and math.isfinite(times[0])
