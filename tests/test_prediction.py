"""The MPCs' CasADi prediction model against the plant's equations and the simulator."""

import mujoco
import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from uwsim import Simulator, load_params
from uwsim.dynamics import frames
from uwsim.dynamics.currents import as_current
from uwsim.dynamics.fossen import body_state_derivative
from uwsim.dynamics.prediction import (
    BodyWrenchInput,
    LinearThrustInput,
    PredictionModel,
    discretize_zoh,
    model_parameters,
    rk4_step,
    state_from,
)

CURRENT = np.array([0.2, -0.1, 0.05])


def random_states(seed, n=5):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        eta = np.concatenate([rng.normal(size=3) * 5, rng.uniform(-0.6, 0.6, 3)])
        yield eta, rng.normal(size=6) * 0.5, rng.normal(size=6) * np.array([10, 10, 10, 1, 1, 1]), \
            rng.normal(size=3) * 0.3


def odin_allocation_matrix(sim):
    """6 x 8 wrench per newton of each thruster, from the model's sites (models/odin/README.md)."""
    m = sim.model
    cols = []
    for s in "hv":
        for i in range(1, 5):
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"thruster_{s}{i}")
            r = frames.vector_frd_from_flu(m.site_pos[sid])
            f = frames.vector_frd_from_flu(frames.rotation_from_quat(m.site_quat[sid])[:, 2])
            cols.append(np.concatenate([f, np.cross(r, f)]))
    return np.column_stack(cols)


def test_casadi_dynamics_match_fossen(vehicle):
    """f(x, u, p) against uwsim.dynamics.fossen.body_state_derivative and eta' = J(eta) nu (Fossen eq. 2.40).

    The same arithmetic in another order: agreement to round-off. Accelerations
    here are at most ~100 (LAUV roll), so 1e-10 absolute leaves a 1e3 margin over
    double precision.
    """
    params = load_params(vehicle)
    model = PredictionModel(params)
    for eta, nu, tau, v_c in random_states(3):
        R = frames.rotation_from_euler(*eta[3:])
        nu_dot = body_state_derivative(params, 0.0, eta[:3], R, nu, tau, as_current(v_c))
        xdot = model.f_numpy(state_from(eta, nu), tau, model_parameters(v_c))
        np.testing.assert_allclose(xdot[6:], nu_dot, rtol=0, atol=1e-10)
        np.testing.assert_allclose(xdot[:3], R @ nu[:3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(xdot[3:6], frames.euler_rate_matrix(*eta[3:5]) @ nu[3:], rtol=0, atol=1e-12)


def test_disturbance_wrench_and_current_acceleration_enter_like_the_plant(vehicle):
    """d_b adds M^-1 d_b; a_c_n gives the Froude-Krylov and M_A nu_c' terms of fossen (to 1e-10)."""
    params = load_params(vehicle)
    model = PredictionModel(params)
    eta, nu, tau, v_c = next(random_states(4))
    a_c = np.array([0.05, -0.02, 0.01])
    x = state_from(eta, nu)
    d = np.array([1.0, -2.0, 0.5, 0.1, -0.2, 0.3])
    base = model.f_numpy(x, tau, model_parameters(v_c))
    with_d = model.f_numpy(x, tau, model_parameters(v_c, d_b=d))
    np.testing.assert_allclose(with_d[6:] - base[6:], np.linalg.solve(params.M, d), atol=1e-10)

    class Accelerating:
        def velocity(self, t, p):
            return v_c

        def acceleration(self, t, p):
            return a_c

    R = frames.rotation_from_euler(*eta[3:])
    nu_dot = body_state_derivative(params, 0.0, eta[:3], R, nu, tau, Accelerating())
    np.testing.assert_allclose(model.f_numpy(x, tau, model_parameters(v_c, a_c))[6:], nu_dot, atol=1e-10)


ONE_STEP_BOUND = {"lauv": 1e-6, "odin": 2e-7, "bluerov2": 3e-7}
"""Bound on the simulator's RK4 error over one control period, per shipped vehicle (below)."""


def test_one_step_prediction_matches_simulator(vehicle):
    """RK4 prediction over one 0.1 s control period against uwsim.Simulator (RK4, body wrench, current).

    The model is integrated with 100 substeps (its own error is < 1e-9: halving
    the substeps changes it by less). The simulator's RK4 error over the
    period is what remains: measured 2.9e-7 (LAUV, whose roll accelerates at
    ~10 rad/s^2 here), 6e-8 (ODIN) and 9.6e-8 (BlueROV2) at dt = 5 ms, shrinking ~8x per halving of
    dt (MuJoCo's RK4 on the quaternion). Bounds: about 3x the measured error;
    the halving must cut the error by more than 5x (so it is integration error,
    not a model difference, which would not shrink).
    """
    model = PredictionModel(load_params(vehicle))
    eta0 = np.array([1.0, 2.0, 5.0, 0.1, -0.2, 0.3])
    nu0 = np.array([0.5, 0.1, -0.1, 0.2, 0.1, -0.2])
    tau = np.array([5.0, -3.0, 2.0, 0.5, -0.7, 0.4])
    F = model.rk4(0.1, steps=100)
    x_pred = np.asarray(F(state_from(eta0, nu0), tau, model_parameters(CURRENT))).ravel()
    errors = []
    for dt in (0.01, 0.005):
        sim = Simulator(vehicle, dt=dt, integrator="RK4", current=CURRENT)
        sim.reset(eta0, nu0)
        sim.apply_body_wrench(tau)
        sim.step(round(0.1 / dt))
        e = x_pred - state_from(sim.eta, sim.nu)
        e[3:6] = frames.wrap_angle(e[3:6])
        errors.append(np.abs(e).max())
    assert errors[1] < ONE_STEP_BOUND[vehicle]
    assert errors[0] / errors[1] > 5.0


def test_jacobians_match_central_differences(vehicle):
    """CasADi's A = df/dx, B = df/du against central differences (h = 1e-6: error ~1e-9 of the scale)."""
    model = PredictionModel(load_params(vehicle))
    eta, nu, tau, v_c = next(random_states(7))
    x, p = state_from(eta, nu), model_parameters(v_c)
    lin = model.linearize(x, tau, p)
    h = 1e-6
    A_fd = np.column_stack([(model.f_numpy(x + h * e, tau, p) - model.f_numpy(x - h * e, tau, p)) / (2 * h)
                            for e in np.eye(12)])
    B_fd = np.column_stack([(model.f_numpy(x, tau + h * e, p) - model.f_numpy(x, tau - h * e, p)) / (2 * h)
                            for e in np.eye(6)])
    scale = max(1.0, np.abs(lin.A).max())
    np.testing.assert_allclose(lin.A, A_fd, atol=1e-6 * scale)
    np.testing.assert_allclose(lin.B, B_fd, atol=1e-6 * max(1.0, np.abs(lin.B).max()))
    np.testing.assert_allclose(lin.A @ x + lin.B @ tau + lin.c, lin.f0, atol=1e-12 * scale * 10)


def test_zoh_discretization_is_exact():
    """discretize_zoh against the exact solution of x' = A x + B u + c with u held (DOP853, 1e-12).

    A scalar case against the closed form too: Ad = e^{a dt}, Bd = (e^{a dt} - 1) b / a.
    """
    a, b, c, dt = -0.7, 2.0, 0.3, 0.4
    Ad, Bd, cd = discretize_zoh(np.array([[a]]), np.array([[b]]), np.array([c]), dt)
    assert Ad[0, 0] == pytest.approx(np.exp(a * dt), rel=1e-14)
    assert Bd[0, 0] == pytest.approx((np.exp(a * dt) - 1) * b / a, rel=1e-13)
    assert cd[0] == pytest.approx((np.exp(a * dt) - 1) * c / a, rel=1e-13)

    model = PredictionModel(load_params("odin"))
    eta, nu, tau, v_c = next(random_states(9))
    x0 = state_from(eta, nu)
    p = model_parameters(v_c)
    lin = model.linearize(x0, tau, p)
    Ad, Bd, cd = discretize_zoh(lin.A, lin.B, lin.c, 0.1)
    u = tau + 1.0
    sol = solve_ivp(lambda t, x: lin.A @ x + lin.B @ u + lin.c, (0, 0.1), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Ad @ x0 + Bd @ u + cd, sol.y[:, -1], atol=1e-10)
    np.testing.assert_allclose(Ad, scipy.linalg.expm(lin.A * 0.1), atol=1e-13)


def test_rk4_of_linear_model_is_fourth_order():
    """rk4_step on x' = a x: one step gives the degree-4 Taylor polynomial of e^{a h} (exactly)."""
    import casadi as ca

    x = ca.SX.sym("x")
    f = ca.Function("f", [x, ca.SX.sym("u", 0), ca.SX.sym("p", 0)], [-2.0 * x])
    step = ca.Function("s", [x], [rk4_step(f, x, ca.DM.zeros(0), ca.DM.zeros(0), 0.1)])
    z = -0.2
    assert float(step(1.0)) == pytest.approx(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24, rel=1e-15)


def test_linear_thrust_map_equals_wrench_model():
    """ODIN with eight thrusters, tau = B u (B from the model's sites): same dynamics as the wrench B u.

    steady_input inverts the map (least norm): B (B^+ tau) = tau for B of rank 6 (to 1e-12).
    """
    sim = Simulator("odin")
    B = odin_allocation_matrix(sim)
    assert np.linalg.matrix_rank(B) == 6
    thrusters = PredictionModel(sim.params, LinearThrustInput(B))
    wrench = PredictionModel(sim.params, BodyWrenchInput())
    rng = np.random.default_rng(1)
    u = rng.normal(size=8) * 10
    eta, nu, _, v_c = next(random_states(11))
    x, p = state_from(eta, nu), model_parameters(v_c)
    np.testing.assert_allclose(thrusters.f_numpy(x, u, p), wrench.f_numpy(x, B @ u, p), atol=1e-12)
    tau = rng.normal(size=6) * 10
    np.testing.assert_allclose(B @ thrusters.input_map.steady_input(tau, nu), tau, atol=1e-12)
    assert thrusters.nu == 8 and thrusters.linearize(x, u, p).B.shape == (12, 8)


def test_steady_input_holds_the_reference(vehicle):
    """u_ss = steady_input(x_ref, p) makes nu' = 0 at x_ref (exact for full-rank maps: 1e-10)."""
    model = PredictionModel(load_params(vehicle))
    x_ref = state_from([3, 1, 8, 0.1, -0.1, 0.5], [1.0, 0, 0, 0, 0, 0])
    p = model_parameters([0.3, -0.2, 0.0])
    u_ss = model.steady_input(x_ref, p)
    assert np.abs(model.f_numpy(x_ref, u_ss, p)[6:]).max() < 1e-10


def test_actuator_input_wrench_matches_the_plant_actuators():
    """ActuatorInput (CasADi) against uwsim.plant.actuators' numpy fin and thruster forces, LAUV.

    Random relative velocities (forward flow, 0.3-2.5 m/s, with sway, heave and turn rates),
    thrusts within +-50 N and fin angles within the MPC's bound min(angle_limit, stall); the
    plant's angle of attack stays inside the stall angle there (checked), so its lift clip is
    inactive (samples beyond it are skipped) and the two are the same formulas: to 1e-9 N, N m (the map's V^2 + 1e-12
    smoothing changes them by < 1e-11). The same through the prediction model: f(x, u, p)
    equals the wrench model driven by the numpy wrench (current included). At rest the map is
    finite with finite derivatives (the smoothing) and the fins make no force.
    """
    from actuator_reference import fin_flow_velocity, fin_forces, forces_wrench
    from uwsim.plant.actuators import actuator_set_for
    from uwsim.dynamics.prediction import ActuatorInput

    act = actuator_set_for("lauv")
    amap = ActuatorInput(act)
    assert amap.names == act.names == ("propeller", "fin_top", "fin_bottom", "fin_port", "fin_starboard")
    fins = act.fins
    r = np.array([f.r_b for f in fins])
    bound = min(fins[0].angle_limit, fins[0].stall_angle)
    np.testing.assert_allclose(amap.u_max, [50.0] + [bound] * 4)
    rng = np.random.default_rng(5)
    params = load_params("lauv")
    actuators_model, wrench_model = PredictionModel(params, amap), PredictionModel(params)
    worst, checked = 0.0, 0
    for _ in range(200):
        nu_r = np.concatenate([[rng.uniform(0.3, 2.5)], rng.normal(size=2) * 0.1, rng.normal(size=3) * 0.2])
        u = np.concatenate([rng.uniform(-50, 50, 1), rng.uniform(-bound, bound, 4)])
        v = fin_flow_velocity(nu_r, r)
        F, alpha = fin_forces(v, np.array([f.hinge_b for f in fins]), np.array([f.chord_b for f in fins]), u[1:],
                              np.array([f.lift_constant for f in fins]), np.array([f.drag_constant for f in fins]),
                              np.array([f.stall_angle for f in fins]))
        if np.abs(alpha).max() >= fins[0].stall_angle:
            continue
        expected = act.B_thrusters @ u[:1] + forces_wrench(F, r)
        got = amap.wrench_numpy(u, nu_r)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
        worst = max(worst, np.abs(got - expected).max())
        checked += 1
    assert checked >= 100 and worst < 1e-9  # measured: 127 of 200 inside stall, worst 3.6e-12
    eta, nu, _, v_c = next(random_states(12))
    nu = np.array([1.2, 0.05, -0.05, 0.1, -0.1, 0.1])
    R = frames.rotation_from_euler(*eta[3:])
    nu_r = nu - np.concatenate([R.T @ v_c, np.zeros(3)])
    u = np.array([20.0, 0.1, -0.2, 0.15, 0.05])
    x, p = state_from(eta, nu), model_parameters(v_c)
    np.testing.assert_allclose(actuators_model.f_numpy(x, u, p),
                               wrench_model.f_numpy(x, amap.wrench_numpy(u, nu_r), p), atol=1e-10)
    lin = actuators_model.linearize(state_from(eta, np.zeros(6)), np.array([0.0, 0.1, 0.1, 0.1, 0.1]),
                                    model_parameters())
    assert np.all(np.isfinite(lin.A)) and np.all(np.isfinite(lin.B))
    np.testing.assert_allclose(amap.wrench_numpy([0, 0.3, -0.3, 0.2, 0.1], np.zeros(6)), 0.0, atol=1e-12)
    # rotor command for the thrust: T = k w|w|
    k = act.thrusters[0].rotor_constant
    w = amap.commands([-18.0, 0.1, 0, 0, 0])[0]
    assert k * w * abs(w) == pytest.approx(-18.0, rel=1e-12)


def lauv_actuator_models():
    """The LAUV's actuator-input prediction model with actuator states, and without."""
    from uwsim.controllers.mpc_common import actuator_input_map, actuator_lags

    params = load_params("lauv")
    amap = actuator_input_map(params)
    return amap, PredictionModel(params, amap, actuator_lags(amap, "states")), PredictionModel(params, amap)


def test_actuator_states_predict_the_lagging_plant():
    """The model with actuator states (the propeller's and the fin servos' lags) over one 0.1 s
    control period against the simulator driven through its actuators, LAUV at 1.5 m/s.

    The propeller is first run to its steady speed (1 s, 20 time constants), so that its
    thrust, whose lag is on the rotor speed (T = k w|w|), is constant; the fins are then
    commanded 3-5 deg, within their rate limit (the first-order response starts at
    0.4 rad/s, the limit is 1.57 rad/s) and their stall angle, so the plant has no effect
    the model lacks. The actuator outputs follow the model's exact lag to 1e-12 (measured
    1.3e-13). The vehicle state differs by the plant's actuator discretization: it holds
    the actuator wrench over each physics step, an O(dt) error, measured 2.5e-3 / 1.3e-3 /
    6.3e-4 (dt 10 / 5 / 2.5 ms, in the roll rate), halving with dt (ratio 2.0). Bounds:
    twice the measured error at 5 ms, a halving ratio in [1.8, 2.2] (first order, so an
    integration error and not a model difference, which would not shrink), and the model
    without actuator states (the commands taken as applied at once: measured 6.5e-2)
    at least 20x worse.
    """
    amap, lagged, instant = lauv_actuator_models()
    assert lagged.nx == 17 and list(lagged.lagged) == [0, 1, 2, 3, 4]
    F, F_instant = lagged.rk4(0.1, 100), instant.rk4(0.1, 100)
    thrust, fins = 8.34, np.array([0.05, -0.05, 0.08, -0.03])
    u = np.concatenate([[thrust], fins])
    errors, errors_instant = [], []
    for dt in (0.01, 0.005):
        sim = Simulator("lauv", dt=dt, integrator="RK4")
        sim.reset([0, 0, 5, 0, 0, 0], [1.5, 0, 0, 0, 0, 0])
        sim.set_actuator_commands(amap.commands([thrust, 0, 0, 0, 0]))
        sim.step(round(1.0 / dt))
        x0 = state_from(sim.eta, sim.nu)
        a0 = np.concatenate([sim.thrusts, sim.fin_angles])
        sim.set_actuator_commands(amap.commands(u))
        sim.step(round(0.1 / dt))
        x1 = state_from(sim.eta, sim.nu)
        a1 = np.concatenate([sim.thrusts, sim.fin_angles])
        pred = np.asarray(F(lagged.augment(x0, a0[lagged.lagged]), u, model_parameters())).ravel()
        np.testing.assert_allclose(pred[12:], a1, rtol=0, atol=1e-12)
        np.testing.assert_allclose(lagged.lag_step(a0, u, 0.1), a1, rtol=0, atol=1e-12)
        e = pred[:12] - x1
        e_instant = np.asarray(F_instant(x0, u, model_parameters())).ravel() - x1
        errors.append(np.abs(e).max())
        errors_instant.append(np.abs(e_instant).max())
    assert errors[1] < 2.6e-3
    assert 1.8 < errors[0] / errors[1] < 2.2
    assert errors_instant[1] > 20 * errors[1]


def test_mean_applied_input_is_the_mean_of_the_lag_response():
    """mean_applied_input = (1/dt) int_0^dt a(t) dt for a(t) = u + (a0 - u) e^{-t/T}, against
    a 2001-point Simpson quadrature of the response (error ~1e-14); unlagged inputs pass."""
    from scipy.integrate import simpson

    _, lagged, instant = lauv_actuator_models()
    a0, u, dt = np.array([3.0, 0.1, -0.2, 0.05, 0.0]), np.array([10.0, -0.1, 0.2, 0.05, 0.3]), 0.1
    t = np.linspace(0.0, dt, 2001)
    T = lagged.time_constants
    response = u + (a0 - u) * np.exp(-t[:, None] / T)
    np.testing.assert_allclose(lagged.mean_applied_input(a0, u, dt), simpson(response, x=t, axis=0) / dt,
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(instant.mean_applied_input(np.zeros(0), u, dt), u)
    with pytest.raises(ValueError, match="input_lag"):
        PredictionModel(load_params("lauv"), lagged.input_map, [0.1, -1.0, 0.2, 0.2, 0.2])


def test_partly_lagged_inputs_act_through_their_outputs():
    """With lags on some inputs only (T = 0 for the propeller and the bottom fin), x = [eta, nu,
    a] has the 3 lagged outputs, the vehicle is driven by the unlagged commands and the lagged
    outputs (f equals the lag-free model's at those inputs, 1e-12), and a' = (u - a) / T."""
    amap, _, instant = lauv_actuator_models()
    params = load_params("lauv")
    model = PredictionModel(params, amap, [0.0, 0.2, 0.0, 0.1, 0.3])
    assert model.nx == 15 and list(model.lagged) == [1, 3, 4]
    eta, nu, _, v_c = next(random_states(3))
    nu[0] = 1.5
    u = np.array([20.0, 0.1, -0.2, 0.15, 0.05])
    a = np.array([-0.05, 0.02, 0.1])
    p = model_parameters(v_c)
    acting = u.copy()
    acting[[1, 3, 4]] = a
    xdot = model.f_numpy(model.augment(state_from(eta, nu), a), u, p)
    np.testing.assert_allclose(xdot[:12], instant.f_numpy(state_from(eta, nu), acting, p), rtol=0, atol=1e-12)
    np.testing.assert_allclose(xdot[12:], (u[[1, 3, 4]] - a) / np.array([0.2, 0.1, 0.3]), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="expected 3 actuator outputs"):
        model.augment(state_from(eta, nu), np.zeros(5))


def test_mpc_relative_velocity_is_the_terms_definition():
    """The MPCs' numpy nu_r (mpc_common.relative_velocity, kept off CasADi for its ~70 us a call)
    against the one CasADi definition (terms.relative_velocity, Fossen 2011 eq. 10.5) with the
    current rotated into FRD by R_nb': the same float64 products and differences, so equal to a
    few ulp of the largest term (|v_c| and |nu| below 3 here: 1e-14 absolute)."""
    from uwsim.controllers.mpc_common import relative_velocity
    from uwsim.dynamics import terms

    rng = np.random.default_rng(7)
    for _ in range(50):
        x = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-1.5, 1.5, 3), rng.uniform(-2, 2, 6)])
        p = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 2)])
        R_nb = frames.rotation_from_euler(*x[3:6])
        expected = np.asarray(terms.relative_velocity(x[6:12], R_nb.T @ p[0:3]), dtype=float).ravel()
        np.testing.assert_allclose(relative_velocity(x, p), expected, rtol=0, atol=1e-14)
