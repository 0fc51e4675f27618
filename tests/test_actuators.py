"""Actuators: files, thruster dynamics, fin forces, faults, and the vehicles they drive.

Conventions under test (models/lauv/README.md, models/odin/README.md, "Actuators"):
a thruster pushes along its site's z axis; a fin turns right-handed about its site's
z axis (the hinge, pointing out of the hull), its chord along body x at zero angle.
"""

import math
import os

import mujoco
import numpy as np
import pytest

from uwsim import ConfigError, Simulator, load_params
from uwsim.dynamics import frames
from uwsim.dynamics.actuator_models import (fin_plane_forces, fin_wrench, lag_gain, rotor_speed_for_thrust,
                                           rotor_thrust, servo_step, wrench_columns)
from actuator_reference import dead_band, fin_flow_velocity, fin_forces, first_order_lag, forces_wrench, rate_limited
from uwsim.plant.actuators import ActuatorSet
from uwsim.dynamics.currents import as_current
from uwsim.dynamics.fossen import body_state_derivative

LAUV_NAMES = ("propeller", "fin_top", "fin_bottom", "fin_port", "fin_starboard")
ODIN_NAMES = tuple(f"thruster_{s}{i}" for s in "hv" for i in range(1, 5))


def neutral(vehicle):
    """Override for neutral buoyancy (W = B), so that level straight motion is an equilibrium."""
    p = load_params(vehicle)
    return {"volume": p.mass / p.rho}


# ------------------------------------------------------------------ files
def test_actuator_files_load_in_documented_order():
    lauv, odin = Simulator("lauv"), Simulator("odin")
    assert lauv.actuators.names == LAUV_NAMES
    assert odin.actuators.names == ODIN_NAMES
    assert lauv.actuators.thrusters[0].type == "rotor" and lauv.actuators.n_fins == 4
    assert all(t.type == "thrust" for t in odin.actuators.thrusters) and odin.actuators.n_fins == 0
    prop = lauv.actuators.thrusters[0]
    np.testing.assert_allclose(prop.r_b, [-0.54, 0, 0], atol=1e-12)
    np.testing.assert_allclose(prop.e_b, [1, 0, 0], atol=1e-12)
    hinges = {f.name: f.hinge_b for f in lauv.actuators.fins}  # FRD: out of the hull
    np.testing.assert_allclose(hinges["fin_top"], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(hinges["fin_starboard"], [0, 1, 0], atol=1e-12)
    fin = lauv.actuators.fins[0]
    assert fin.lift_constant == pytest.approx(9.87, abs=5e-3)  # 0.5 rho A C_L, vehicles.md


BASE_THRUSTER = {"site": "thruster_h1", "type": "thrust", "time_constant": 0.2,
                 "thrust_max": 80.0, "thrust_min": -50.0}


@pytest.mark.parametrize(
    "text, match",
    [
        ("[[thruster]]\nsite = 'thruster_h1'\ntype = 'thrust'\ntime_constant = 0.2\nthrust_max = 80.0\n"
         "thrust_min = -50.0\nthrust_maks = 3.0\n", r"thruster\[0\]\.thrust_maks: unknown field.*thrust_max"),
        ("[[thruster]]\nsite = 'thruster_h1'\ntype = 'thrust'\ntime_constant = 0.2\nthrust_max = 80.0\n"
         "thrust_min = 5.0\n", r"thruster\[0\]\.thrust_min: must be < 0"),
        ("[[thruster]]\nsite = 'thruster_h1'\ntype = 'rotor'\ntime_constant = 0.2\nthrust_max = 80.0\n"
         "thrust_min = -5.0\n", r"thruster\[0\]\.rotor_constant: a thruster of type 'rotor' needs"),
        ("[[thruster]]\nsite = 'thruster_h1'\ntype = 'jet'\ntime_constant = 0.2\nthrust_max = 80.0\n"
         "thrust_min = -5.0\n", r"thruster\[0\]\.type: found 'jet'"),
        ("[[thruster]]\nsite = 'thruster_h1'\ntype = 'thrust'\ntime_constant = 0.0\nthrust_max = 80.0\n"
         "thrust_min = -5.0\n", r"thruster\[0\]\.time_constant: must be > 0"),
        ("[[thruster]]\nsite = 'nowhere'\ntype = 'thrust'\ntime_constant = 0.2\nthrust_max = 80.0\n"
         "thrust_min = -5.0\n", r"thruster\[0\]\.site: site 'nowhere' not found"),
        ("[[fin]]\nsite = 'thruster_h1'\narea = 0.01\nlift_coefficient = 3.0\ndrag_coefficient = 2.0\n"
         "stall_angle_deg = 25.0\nangle_limit_deg = 30.0\ntime_constant = 0.2\n",
         r"fin\[0\]\.site: hinge axis .* must be normal to the body x axis"),
        ("[allocation]\nweights = [1.0, 1.0]\n", r"allocation\.weights: expected 6 numbers"),
    ],
)
def test_bad_actuator_files_name_file_and_field(tmp_path, text, match):
    path = tmp_path / "actuators.toml"
    path.write_text(text)
    model = Simulator("odin").model
    with pytest.raises(ConfigError, match=match) as info:
        ActuatorSet.from_model(model, "odin", path, 998.0)
    assert str(path) in str(info.value)


def test_bad_commands_raise_clear_errors():
    sim = Simulator("odin")
    with pytest.raises(ConfigError, match=r"expected 8 numbers in the order \['thruster_h1'"):
        sim.set_actuator_commands([1.0, 2.0])
    with pytest.raises(ConfigError, match="unknown actuator 'thruster_x9'; expected one of"):
        sim.set_actuator_commands({"thruster_x9": 1.0})
    with pytest.raises(ConfigError, match="non-finite"):
        sim.set_actuator_commands([np.nan] * 8)
    with pytest.raises(ConfigError, match="unknown allocator 'lsq'"):
        sim.set_desired_wrench(np.zeros(6), allocator="lsq")
    with pytest.raises(ConfigError, match="unknown actuator"):
        sim.set_fault("fin_top")


# ------------------------------------------------------------------ thrusters
def test_actuator_step_equals_the_reference_oracle():
    """ActuatorSet.step against the hand-written numpy saturation, dead band, lag and rate limit
    of tests/actuator_reference.py (round-off, 1e-12). ODIN."""
    act = Simulator("odin").actuators
    dt, cmd = 0.01, np.array([100.0, -80.0, 0.5, 20.0, -3.0, 5.0, 60.0, -49.0])
    lo, hi = np.array([t.thrust_min for t in act.thrusters]), np.array([t.thrust_max for t in act.thrusters])
    tau, rate, band = (np.array([getattr(t, k) for t in act.thrusters])
                       for k in ("time_constant", "rate_limit", "dead_band"))
    act.set_commands(cmd)
    x = np.zeros(8)
    for k in range(50):
        target = dead_band(np.clip(cmd, lo, hi), band)
        x = rate_limited(x, first_order_lag(x, target, dt, tau), rate, dt)
        wrench = act.step(dt, k * dt, np.zeros(6))
        np.testing.assert_allclose(act.thrust, x, atol=1e-12, rtol=0)
    F = x[:, None] * np.array([t.e_b for t in act.thrusters])
    np.testing.assert_allclose(wrench, forces_wrench(F, np.array([t.r_b for t in act.thrusters])), atol=1e-12)


def test_lag_is_exact_for_a_held_command():
    """The servo step with no limits (servo_step with the gain lag_gain(dt, tau)) equals the ODE's
    solution x(t) = target + (x0 - target) e^(-t/tau) at any dt (zero-order hold), so n steps
    of dt equal one step of n dt (round-off, 1e-15 and 1e-14 relative)."""
    inf = math.inf
    x1 = float(servo_step(2.0, 7.0, lag_gain(0.3, 0.2), inf, -inf, inf))
    assert x1 == pytest.approx(7.0 + (2.0 - 7.0) * math.exp(-1.5), rel=1e-15)
    x = 2.0
    for _ in range(10):
        x = float(servo_step(x, 7.0, lag_gain(0.03, 0.2), inf, -inf, inf))
    assert x == pytest.approx(x1, rel=1e-14)
    assert x1 == pytest.approx(first_order_lag(2.0, 7.0, 0.3, 0.2), rel=1e-15)


def thrust_history(sim, commands, steps):
    sim.reset([0, 0, 5, 0, 0, 0])
    sim.set_actuator_commands(commands)
    out = []
    for _ in range(steps):
        sim.step(1)
        out.append(sim.actuator_state().outputs.copy())
    return np.array(out)


def test_thruster_step_response_has_its_time_constant():
    """ODIN thruster, 20 N step (inside the rate limit: initial rate 20 / 0.2 = 100 < 144.4 N/s).

    The lag is integrated exactly (zero-order hold), so after k steps the thrust is
    20 (1 - exp(-k dt / tau)) to round-off (bound 1e-12 N), and 63.2 % at t = tau.
    """
    sim = Simulator("odin", dt=0.005, overrides=neutral("odin"))
    tau = sim.actuators.thrusters[0].time_constant
    assert tau == 0.2
    out = thrust_history(sim, {"thruster_h1": 20.0}, 200)
    t = 0.005 * np.arange(1, 201)
    np.testing.assert_allclose(out[:, 0], 20.0 * (1 - np.exp(-t / tau)), rtol=0, atol=1e-12)
    k = round(tau / 0.005) - 1
    assert out[k, 0] / 20.0 == pytest.approx(1 - math.exp(-1), abs=1e-12)
    assert np.all(out[:, 1:] == 0.0)  # the others were not commanded


def test_rotor_speed_step_response_and_thrust_law():
    """LAUV propeller: rotor speed follows with tau = 0.05 s; thrust = k w|w| (k = 0.0002), both exact."""
    sim = Simulator("lauv", dt=0.005, overrides=neutral("lauv"))
    prop = sim.actuators.thrusters[0]
    assert (prop.time_constant, prop.rotor_constant) == (0.05, 0.0002)
    w = float(rotor_speed_for_thrust(8.34, 0.0002))
    assert rotor_thrust(w, 0.0002) == pytest.approx(8.34, rel=1e-14)
    out = thrust_history(sim, [w, 0, 0, 0, 0], 60)
    t = 0.005 * np.arange(1, 61)
    np.testing.assert_allclose(out[:, 0], w * (1 - np.exp(-t / 0.05)), rtol=0, atol=1e-10)
    assert sim.thrusts[0] == pytest.approx(0.0002 * out[-1, 0] ** 2, rel=1e-14)
    # saturation: 50 N is 500 rad/s; a larger command settles there
    out = thrust_history(sim, [2000.0, 0, 0, 0, 0], 400)
    assert out[-1, 0] == pytest.approx(500.0, abs=1e-9) and sim.thrusts[0] == pytest.approx(50.0, abs=1e-9)


def test_thruster_rate_limit_is_the_seed_ramp():
    """0 -> 80 N: the lag would start at 400 N/s, so the rate limit (144.4 N/s, seed 002's
    0.9 s ramp over 130 N) holds the slope until the lag is slower: at 0.3 s the thrust is
    exactly 0.3 x 144.4 N (the lag there asks for (80 - 43.3)(1 - e^(-dt/tau)) / dt = 181 N/s)."""
    sim = Simulator("odin", dt=0.005, overrides=neutral("odin"))
    rate = sim.actuators.thrusters[0].rate_limit
    assert rate == pytest.approx(130.0 / 0.9, rel=1e-3)
    out = thrust_history(sim, {"thruster_h1": 80.0}, 60)
    np.testing.assert_allclose(out[:, 0], rate * 0.005 * np.arange(1, 61), rtol=1e-12)


def test_thruster_saturation_is_asymmetric_and_dead_band_holds_small_commands():
    """Steady states after 5 s (>> tau = 0.2 s and the 0.9 s ramp): clipped to [-50, 80] N;
    commands inside the 1 N dead band give no thrust at all."""
    sim = Simulator("odin", overrides=neutral("odin"))
    out = thrust_history(sim, [500.0, -500.0, 0.5, -0.9, 1.5, 0, 0, 0], 1000)
    np.testing.assert_allclose(out[-1, :5], [80.0, -50.0, 0.0, 0.0, 1.5], atol=1e-9)
    assert np.all(out[:, 2:4] == 0.0)


def test_thruster_wrench_is_the_allocation_matrix_times_thrust():
    """The applied actuator wrench is B @ thrust (forces at the sites, moments r x F), to round-off.
    After 10 s = 50 tau the thrusts have settled to e^-50 of the step."""
    sim = Simulator("odin", overrides=neutral("odin"))
    thrusts = [10.0, -5.0, 20.0, 3.0, -7.0, 8.0, 12.0, -2.5]
    sim.set_actuator_commands(thrusts)
    sim.step(2000)
    np.testing.assert_allclose(sim.thrusts, thrusts, atol=1e-9)
    np.testing.assert_allclose(sim.actuator_wrench, sim.actuators.B_thrusters @ sim.thrusts, atol=1e-12)
    np.testing.assert_allclose(sim.applied_wrench, sim.actuator_wrench, atol=0)


def test_a_thruster_fails_at_its_time_and_stays_stuck():
    sim = Simulator("odin", dt=0.01, overrides=neutral("odin"))
    sim.set_fault("thruster_v2", value=12.0, time=1.0)
    sim.set_actuator_commands([0, 0, 0, 0, 30.0, 30.0, 30.0, 30.0])
    sim.step(99)  # up to t = 0.99 s: working
    assert sim.thrusts[5] == pytest.approx(sim.thrusts[4], abs=1e-12) and sim.thrusts[5] > 20
    assert sim.actuator_state().failed == ()
    sim.step(1)  # the step from t = 0.99 s: still before the fault
    sim.step(1)  # the step from t = 1.00 s: stuck
    assert sim.thrusts[5] == 12.0 and sim.actuator_state().failed == ("thruster_v2",)
    sim.set_actuator_commands([0, 0, 0, 0, 0, -40.0, 0, 0])
    sim.step(100)
    assert sim.thrusts[5] == 12.0
    sim.clear_faults()
    sim.step(600)  # 0.4 s of ramp, then 5.6 s = 28 tau of lag: within e^-28 x 52 N ~ 4e-11 N
    assert sim.thrusts[5] == pytest.approx(-40.0, abs=1e-9)


def test_the_thrusts_alone_are_the_set_outputs_first_output():
    """ActuatorSet.thrust and the record's thrusts (set_thrust_function) equal the first output of
    the whole set's output function (set_output_function) for thrust- and rotor-speed thrusters, at
    states within and beyond their limits: the same expression in a smaller Function (1e-15
    relative: only CasADi's evaluation order could differ)."""
    rng = np.random.default_rng(3)
    for vehicle in ("lauv", "odin", "bluerov2"):
        act = Simulator(vehicle).actuators
        for _ in range(20):
            act._x[:] = rng.normal(scale=2.0 * max(t.thrust_max for t in act.thrusters), size=len(act.thrusters))
            expected = act._output_fn(act._x, act._delta, np.zeros(6))[0]  # set_output_function, the live coefficients
            np.testing.assert_allclose(act.thrust, expected, rtol=1e-15, atol=0)
            np.testing.assert_allclose(act.record_parts()[-1], expected, rtol=1e-15, atol=0)
            assert np.any(expected != 0)


def test_no_actuator_command_means_the_old_pure_body_wrench():
    """Actuators never commanded: the run is the body-wrench run, bit for bit; commanding zero
    thrusts (ODIN has no fins) adds exactly zero, so it is bit-identical too."""
    tau = [20.0, -5.0, 3.0, 0.5, -0.3, 0.8]
    runs = []
    for command in (False, True):
        sim = Simulator("odin")
        sim.reset([0, 0, 5, 0.1, 0, 0.2], [0.2, 0, 0, 0, 0, 0.1])
        sim.apply_body_wrench(tau)
        if command:
            sim.set_actuator_commands(np.zeros(8))
        sim.step(500)
        runs.append((sim.eta, sim.nu))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert np.all(Simulator("odin").actuator_wrench == 0.0)


def test_compiled_and_python_callbacks_agree_with_actuators():
    """Same actuator commands through the compiled and the Python water callback: the two
    evaluate the same equations in a different order, so they agree to round-off (1e-10)."""
    from uwsim.plant import native as uwsim_native

    reason = uwsim_native.unavailable_reason()
    if reason and os.environ.get("UWSIM_NO_NATIVE"):  # same policy as tests/test_native.py
        pytest.skip(f"UWSIM_NO_NATIVE is set and the compiled callback is unavailable: {reason}")
    assert reason is None, f"compiled hydrodynamics unavailable: {reason} (set UWSIM_NO_NATIVE=1 to skip)"
    finals = []
    for native in (True, False):
        sim = Simulator("lauv", dt=0.005, native=native, current=[0.2, 0.1, 0.0])
        sim.reset([0, 0, 5, 0, 0, 0], [1.2, 0, 0, 0, 0, 0])
        sim.set_actuator_commands([200.0, 0.1, -0.1, 0.05, 0.0])
        sim.step(400)
        finals.append(np.concatenate([sim.eta, sim.nu, sim.actuator_wrench]))
    np.testing.assert_allclose(finals[0], finals[1], atol=1e-10, rtol=0)


# ------------------------------------------------------------------ fins
def settle_fins(act: ActuatorSet, commands, nu_r_b, seconds=5.0, dt=0.005):
    """Run the actuator models alone (no vehicle) until the servos have settled (5 s = 25 tau)."""
    act.reset()
    act.set_commands(commands)
    for k in range(round(seconds / dt)):
        act.step(dt, k * dt, nu_r_b)
    return act


def test_fin_lift_at_known_speed_and_angle_matches_the_formula():
    """LAUV port fin (hinge -y FRD) at delta = 0.1 rad, vehicle at u_r = 1.5 m/s:
    lift 0.5 rho A C_L delta V^2 = 9.8688 x 0.1 x 2.25 = 2.2205 N along hinge x x = +z (down),
    drag 0.5 rho A C_D delta^2 V^2 along -x, at the fin centre (-0.4, -0.115, 0) m.
    The servo has settled to e^-25 of the step (~1e-12 rad): bound 1e-9 N."""
    sim = Simulator("lauv")
    act = sim.actuators
    rho, A = sim.params.rho, 0.0064
    nu_r = np.array([1.5, 0, 0, 0, 0, 0])
    settle_fins(act, [0, 0, 0, 0.1, 0], nu_r)
    assert act.fin_angles[2] == pytest.approx(0.1, abs=1e-10)
    lift = 0.5 * rho * A * 3.0 * 0.1 * 1.5 ** 2
    drag = 0.5 * rho * A * 1.98 * 0.1 ** 2 * 1.5 ** 2
    assert lift == pytest.approx(2.2205, abs=1e-4)
    F = np.array([-drag, 0.0, lift])
    r = np.array([-0.4, -0.115, 0.0])
    np.testing.assert_allclose(act.wrench(nu_r), np.concatenate([F, np.cross(r, F)]), atol=1e-9)


def _definition_fin(v, h, c, delta, kl, kd, stall):
    """(F, alpha) of one fin at the body origin moving at v through the water, from the one
    definition (fin_wrench through its wrench columns): F is the force part of the wrench."""
    B_x, B_n = wrench_columns(np.zeros((1, 3)), c), wrench_columns(np.zeros((1, 3)), np.cross(h, c))
    tau, alpha = fin_wrench(np.concatenate([v[0], np.zeros(3)]), delta[0], B_x, B_n, kl, kd, stall)
    return np.asarray(tau).ravel()[None, :3], np.asarray(alpha).ravel()


def test_fin_forces_in_3d_equal_the_plane_model():
    """The definition's fin force (any 3-D flow) against the vector oracle of
    tests/actuator_reference.py and hand values: flow along the span makes no lift; the lift is
    normal to the flow; reversed flow reverses the lift."""
    h, c = np.array([[0.0, 0, -1]]), np.array([[1.0, 0, 0]])
    kl, kd, stall = 9.87, 6.5, math.radians(25)
    for v in ([[1.2, 0.0, 0.7]], [[1.0, 0.2, 0.0]], [[-1.0, 0.3, 0.2]], [[0.1, -1.0, 0.0]]):
        F_def, alpha_def = _definition_fin(np.array(v), h, c, np.array([0.05]), kl, kd, stall)
        F_ref, alpha_ref = fin_forces(np.array(v), h, c, np.array([0.05]), kl, kd, stall)
        np.testing.assert_allclose(F_def, F_ref, atol=1e-13)
        np.testing.assert_allclose(alpha_def, alpha_ref, atol=1e-15)
    # hand values, on the definition
    F, alpha = _definition_fin(np.array([[1.2, 0.0, 0.7]]), h, c, np.array([0.05]), kl, kd, stall)
    F0, _ = _definition_fin(np.array([[1.2, 0.0, 0.0]]), h, c, np.array([0.05]), kl, kd, stall)
    np.testing.assert_allclose(F, F0, atol=1e-14)  # the span component (z here) changes nothing
    # side flow v_n: alpha = delta - atan2(v_n, v_x), n = h x c = (0, -1, 0)
    v = np.array([[1.0, 0.2, 0.0]])
    F, alpha = _definition_fin(v, h, c, np.array([0.05]), kl, kd, stall)
    a = 0.05 - math.atan2(-0.2, 1.0)
    assert alpha[0] == pytest.approx(a, abs=1e-15)
    V2 = 1.04
    lift_dir = np.cross(h[0], v[0]) / math.sqrt(V2)
    expected = kl * a * V2 * lift_dir - kd * a * a * V2 * v[0] / math.sqrt(V2)
    np.testing.assert_allclose(F[0], expected, atol=1e-13)
    Fx, Fn, _ = (float(f) for f in fin_plane_forces(1.0, -0.2, 0.05, kl, kd, stall))
    np.testing.assert_allclose(F[0], Fx * c[0] + Fn * np.array([0, -1, 0]), atol=1e-14)
    # moving backward at the same speed: the lift of a positive angle reverses
    Fb, alpha_b = _definition_fin(np.array([[-1.0, 0.0, 0.0]]), h, c, np.array([0.05]), kl, kd, stall)
    Ff, _ = _definition_fin(np.array([[1.0, 0.0, 0.0]]), h, c, np.array([0.05]), kl, kd, stall)
    assert alpha_b[0] == pytest.approx(0.05, abs=1e-15)
    assert Fb[0, 1] == pytest.approx(-Ff[0, 1], abs=1e-14)
    # no flow, no force
    F, _ = _definition_fin(np.zeros((1, 3)), h, c, np.array([0.3]), kl, kd, stall)
    assert np.all(F == 0.0)


def test_fin_lift_is_held_at_its_stall_value():
    """Beyond the 25 deg stall angle the lift stays at 0.5 rho A C_L alpha_stall V^2; drag goes on as alpha^2."""
    kl, kd, stall = 9.87, 6.5, math.radians(25)
    deltas = np.radians([10.0, 25.0, 30.0, 40.0])
    Fx, Fn, alpha = (np.asarray(f).ravel() for f in fin_plane_forces(np.ones(4), np.zeros(4), deltas, kl, kd, stall))
    np.testing.assert_allclose(Fn, kl * np.minimum(deltas, stall), rtol=1e-14)
    np.testing.assert_allclose(Fx, -kd * deltas ** 2, rtol=1e-14)


def test_fin_in_a_current_lifts_relative_to_the_water_not_the_ground():
    """LAUV at rest on the ground in a 1 m/s current from ahead (the water flows south past a
    north-facing vehicle): its rudder (fin_top at 0.2 rad) lifts as at u_r = 1 m/s. Moving
    with the water (nu = the current, nu_r = 0) it makes no force at all. One physics step from
    each state; the wrench uses nu_r at the step's start: bound round-off, 1e-12."""
    current = [-1.0, 0.0, 0.0]
    delta = 0.2
    for nu0, u_r in (([0, 0, 0, 0, 0, 0], 1.0), ([-1.0, 0, 0, 0, 0, 0], 0.0)):
        sim = Simulator("lauv", current=current, overrides=neutral("lauv"))
        sim.reset([0, 0, 5, 0, 0, 0], nu0)
        np.testing.assert_allclose(sim.nu_r[:3], [u_r, 0, 0], atol=1e-15)
        settle_fins(sim.actuators, [0, delta, 0, 0, 0], np.zeros(6))  # servo only, vehicle untouched
        sim.set_actuator_commands([0, delta, 0, 0, 0])  # switches the actuators on, keeps the states
        nu_r0 = sim.nu_r
        sim.step(1)
        f = sim.actuators.fins[0]
        F, _ = fin_forces(fin_flow_velocity(nu_r0, f.r_b[None, :]), f.hinge_b[None, :], f.chord_b[None, :],
                          sim.fin_angles[:1], f.lift_constant, f.drag_constant, f.stall_angle)
        expected = np.concatenate([F[0], np.cross(f.r_b, F[0])])
        np.testing.assert_allclose(sim.actuator_wrench, expected, atol=1e-12)
        if u_r > 0:
            lift = f.lift_constant * delta * u_r ** 2
            assert sim.actuator_wrench[1] == pytest.approx(-lift, rel=1e-6)  # to port (hinge -z x x = -y)
        else:
            assert np.all(np.abs(sim.actuator_wrench) < 1e-15)


def test_fins_turn_their_visual_geoms():
    """The fin plates are shown at their angles (appearance only: the rigid body is unchanged)."""
    sim = Simulator("lauv")
    gid = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, "fin_top_geom")
    q0 = sim.model.geom_quat[gid].copy()
    mass0 = sim.model.body_mass.copy()
    sim.set_actuator_commands([0, 0.3, 0, 0, 0])
    sim.step(400)
    turn = frames.rotation_from_quat(sim.model.geom_quat[gid]) @ frames.rotation_from_quat(q0).T
    angle = math.atan2(turn[1, 0], turn[0, 0])  # about FLU +z, the top fin's hinge
    assert angle == pytest.approx(sim.fin_angles[0], abs=1e-12) and angle > 0.29
    np.testing.assert_array_equal(sim.model.body_mass, mass0)
    sim.reset()
    np.testing.assert_allclose(sim.model.geom_quat[gid], q0, atol=1e-15)


# ------------------------------------------------------------------ the LAUV with fins
def lauv_linearization(with_fins: bool) -> np.ndarray:
    """Eigenvalues of the LAUV's straight level run at 8.34 N (u = 1.43 m/s), neutral buoyancy.

    State (nu, phi, theta); Fossen's ODE (uwsim.dynamics.fossen) plus, with fins, the fin wrench at zero
    angle (ActuatorSet.wrench); central differences with h = 1e-6 (error ~1e-10).
    """
    sim = Simulator("lauv", overrides=neutral("lauv"))
    p, act, still = sim.params, sim.actuators, as_current(None)
    u0 = (-2.4 + math.sqrt(2.4 ** 2 + 4 * 2.4 * 8.34)) / 4.8

    def f(x):
        R = frames.rotation_from_euler(x[6], x[7], 0.0)
        tau = np.array([8.34, 0, 0, 0, 0, 0]) + (act.wrench(x[:6]) if with_fins else 0.0)
        nu_dot = body_state_derivative(p, 0.0, np.zeros(3), R, x[:6], tau, still)
        return np.concatenate([nu_dot, (frames.euler_rate_matrix(x[6], x[7]) @ x[3:6])[:2]])

    x0 = np.array([u0, 0, 0, 0, 0, 0, 0, 0])
    J = np.column_stack([(f(x0 + e) - f(x0 - e)) / 2e-6 for e in 1e-6 * np.eye(8)])
    return np.linalg.eigvals(J)


def test_fins_at_zero_angle_make_the_straight_run_stable():
    """Bare hull: unstable (Munk moment; README "Known limitations"); with the fins at zero angle
    every mode of the straight run decays (slowest, the pitch-heave mode, at -0.14 /s)."""
    bare, finned = lauv_linearization(False), lauv_linearization(True)
    assert bare.real.max() > 0.3
    assert finned.real.max() < -0.1


def test_lauv_runs_straight_at_the_trim_speed_of_its_damping_law():
    """Propeller at the speed for 8.34 N, fins at zero, from a perturbed start
    (v = w = p = q = r = 0.02): the perturbation decays (slowest mode -0.141 /s, so after 100 s
    it is e^-14 x 0.02 ~ 2e-8) and u settles at the root of 2.4 u + 2.4 u^2 = 8.34 (1.4300 m/s,
    B's trim): fin drag is alpha^2 and vanishes on the straight run. Bounds 1e-7 (measured
    2e-9 and 2e-14).
    Neutral buoyancy: with the shipped +1 N the vehicle trims into a steady straight glide
    instead (pitch -0.14 rad, descending ~0.2 m/s), not a level run.
    The bare hull from the same start does not run straight (control case)."""
    w = float(rotor_speed_for_thrust(8.34, 0.0002))
    u_root = (-2.4 + math.sqrt(2.4 ** 2 + 4 * 2.4 * 8.34)) / 4.8
    nu0 = [u_root, 0.02, 0.02, 0.02, 0.02, 0.02]
    sim = Simulator("lauv", dt=0.01, overrides=neutral("lauv"))
    sim.reset([0, 0, 5, 0, 0, 0], nu0)
    sim.set_actuator_commands([w, 0, 0, 0, 0])
    sim.step(10_000)
    assert sim.thrusts[0] == pytest.approx(8.34, rel=1e-12)
    assert sim.nu[0] == pytest.approx(u_root, abs=1e-7)
    assert np.abs(sim.nu[1:]).max() < 1e-7
    assert u_root == pytest.approx(1.43, abs=5e-3)
    bare = Simulator("lauv", dt=0.01, overrides=neutral("lauv"))
    bare.reset([0, 0, 5, 0, 0, 0], nu0)
    bare.apply_body_wrench([8.34, 0, 0, 0, 0, 0])
    bare.step(3000)
    assert np.abs(bare.nu[1:]).max() > 0.05


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rudder_step_turns_the_right_way(sign):
    """fin_top +delta, fin_bottom -delta (a positive yaw moment N by the README's convention:
    trailing edges to starboard) turns the LAUV to starboard: r > 0, heading increasing; the
    opposite step turns it to port. 10 deg at trim speed: steady r about 0.24 rad/s."""
    sim = Simulator("lauv", overrides=neutral("lauv"))
    sim.reset([0, 0, 5, 0, 0, 0], [1.43, 0, 0, 0, 0, 0])
    d = sign * math.radians(10)
    sim.set_actuator_commands([float(rotor_speed_for_thrust(8.34, 0.0002)), d, -d, 0, 0])
    sim.step(20)
    assert sign * sim.actuator_wrench[5] > 0  # the yaw moment comes first
    sim.step(1600)  # 8 s
    assert sign * sim.nu[5] > 0.2
    assert sign * sim.eta[5] > 1.0


def test_elevator_step_pitches_the_nose_up():
    """fin_port +delta, fin_starboard -delta: positive pitch moment M, nose up (theta > 0), and
    the vehicle climbs (NED z decreases)."""
    sim = Simulator("lauv", overrides=neutral("lauv"))
    sim.reset([0, 0, 5, 0, 0, 0], [1.43, 0, 0, 0, 0, 0])
    d = math.radians(5)
    sim.set_actuator_commands([float(rotor_speed_for_thrust(8.34, 0.0002)), 0, 0, d, -d])
    sim.step(20)
    assert sim.actuator_wrench[4] > 0
    sim.step(400)
    assert sim.eta[4] > 0.05 and sim.eta[2] < 5.0


def test_a_fault_value_outside_the_actuator_range_is_refused():
    sim = Simulator("odin")
    with pytest.raises(ConfigError, match="outside the actuator's range"):
        sim.set_fault("thruster_h1", value=1e9)
    with pytest.raises(ConfigError, match="outside the actuator's range"):
        Simulator("lauv").set_fault("fin_top", value=1.0)  # 57 deg, beyond the 30 deg limit
