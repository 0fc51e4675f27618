"""Nonlinear MPC: against the linear MPC on a linear model; FATROP against IPOPT on the same NLP;
fallback on forced and real failures."""

import casadi as ca
import numpy as np
import pytest

from uwsim import ConfigError, Simulator, load_params
from uwsim.controllers import make_controller
from uwsim.controllers.base import ControlContext
from uwsim.controllers.linear_mpc import (
    LinearMPCController,
    LinearMPCProblem,
    LinearMPCSettings,
)
from uwsim.controllers.weights import dare_terminal_weight
from uwsim.controllers.mpc_common import FallbackSettings, Setpoint
from uwsim.controllers.nmpc import (
    NMPCController,
    NMPCProblem,
    NMPCSettings,
    NMPCSolution,
)
from uwsim.controllers.pid import OdinPidController
from uwsim.controllers.time_grid import resample_rows
from uwsim.dynamics.prediction import PredictionModel, model_parameters, state_from

SOLVERS = {
    "ipopt": {"ipopt": {"tol": 1e-12, "constr_viol_tol": 1e-12, "compl_inf_tol": 1e-12, "max_iter": 500}},
    "rti": {"osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True, "max_iter": 200000}},
    "sqp": {"max_iter": 1, "qpsol_options": {"osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10,
                                                      "polishing": True, "max_iter": 200000}}},
    "fatrop": {"fatrop": {"tolerance": 1e-12, "max_iter": 500}},
    "rti_compiled": {},  # DAQP: an active set, exact to rounding
}


@pytest.fixture(scope="module")
def linear_odin():
    model = PredictionModel(load_params("odin"))
    x_eq = state_from([0, 0, 5, 0, 0, 0], np.zeros(6))
    p = model_parameters()
    u_eq = model.steady_input(x_eq, p)
    Ad, Bd, cd = model.discrete_linearization(x_eq, u_eq, p, 0.1)
    x, u, par = ca.SX.sym("x", 12), ca.SX.sym("u", 6), ca.SX.sym("p", 12)
    F = ca.Function("F", [x, u, par], [ca.DM(Ad) @ x + ca.DM(Bd) @ u + ca.DM(cd)])
    return F, Ad, Bd, cd, x_eq, u_eq


@pytest.mark.parametrize("constrained", [False, True], ids=["free", "constrained"])
@pytest.mark.parametrize("solver", ["ipopt", "rti", "rti_compiled", "sqp", "fatrop"])
def test_nmpc_on_linear_model_reproduces_linear_mpc(linear_odin, solver, constrained):
    """The NMPC's OCP with F(x, u) = Ad x + Bd u + cd is the linear MPC's QP: same inputs.

    With input, rate and soft pitch bounds active or not. The linear MPC is
    solved by OSQP at eps 1e-10 (with polishing); IPOPT and FATROP at tol 1e-12
    (interior points: ~1e-6 of the scale near active bounds; FATROP also keeps
    its 1e-8 bound relaxation, measured 1e-7 of the input scale and 4e-7 of the
    cost here); the RTI and one sqpmethod iteration are one QP from any guess,
    so exact up to OSQP. Bound: 1e-4 of the input scale for the interior
    points, 1e-6 for the QP-based ones.
    """
    F, Ad, Bd, cd, x_eq, u_eq = linear_odin
    N = 20
    Q, R = np.ones(12), np.full(6, 1e-3)
    P, _ = dare_terminal_weight(Ad, Bd, Q, R)
    cons = dict(u_min=-np.ones(6) * 5, u_max=np.ones(6) * 5, du_max=np.ones(6) * 2,
                soft=[(4, -0.01, 0.01)]) if constrained else {}
    x0 = x_eq + np.r_[0.5, -0.3, 0.2, 0.1, -0.1, 0.3, 0.1, 0, 0, 0, 0.1, 0]
    lin = LinearMPCProblem(12, 6, N, Q, R, P, osqp_settings=dict(eps_abs=1e-10, eps_rel=1e-10, polishing=True,
                                                                 max_iter=200000), **cons)
    lin.update(Ad, Bd, cd, x0, x_eq, u_eq, u_eq)
    ref = lin.solve()
    nl = NMPCProblem(F, 12, 6, 12, N, Q, R, P, solver=solver, options=SOLVERS[solver], **cons)
    sol = nl.solve(nl.parameters(x0, x_eq, u_eq, u_eq, model_parameters()), nl.initial_guess(x0, u_eq))
    assert ref.ok and sol.ok, (ref.status, sol.status)
    scale = np.abs(ref.u).max()
    tol = 1e-4 if solver in ("ipopt", "fatrop") else 1e-6
    np.testing.assert_allclose(sol.u, ref.u, atol=tol * scale)
    np.testing.assert_allclose(sol.x, ref.x, atol=tol * max(1.0, np.abs(ref.x).max()))
    assert sol.cost == pytest.approx(ref.cost, rel=1e-5)


# ------------------------------------------------------------------ FATROP
# The same NLP for both interior points. FATROP relaxes every inequality bound by 1e-8 (a fixed
# bound_relax_factor it does not expose) and returns that relaxed problem's solution; IPOPT is set
# to the same relaxation (its bound_relax_factor 1e-8, which it caps at constr_viol_tol, so that
# is 1e-8 as well) and keeps it (honor_original_bounds no). Both to tol = 1e-12 (acceptable level
# too). Tolerance: an interior point stopped at tol eps sits within O(sqrt(eps)) of the exact
# optimum (a weakly active bound moves as sqrt(mu)), so the two solutions differ by at most
# 2 sqrt(eps) = 2e-6 of the scale (inputs: per input, their largest magnitude; states:
# max(1, |x|)) and the costs by 2e-6 relative. Measured: 3e-10 (linear model, constrained),
# 8e-10 (with the obstacle), 4e-11 (LAUV); costs 2e-13, 1e-13, 9e-14. (IPOPT at its defaults,
# relaxing by min(1e-8, constr_viol_tol) and moving the iterate back into the original bounds,
# differs from FATROP by the relaxation alone: 1e-7 of the input scale and 4e-7 of the cost on
# the constrained linear model, whose slack weights are steep.)
EPS = 1e-12
TIGHT = {"ipopt": {"ipopt": {"tol": EPS, "acceptable_tol": EPS, "compl_inf_tol": EPS, "constr_viol_tol": 1e-8,
                             "bound_relax_factor": 1e-8, "honor_original_bounds": "no", "max_iter": 1000}},
         "fatrop": {"fatrop": {"tolerance": EPS, "tol_acceptable": EPS, "max_iter": 1000}}}
AGREE = 2 * EPS ** 0.5


def assert_same_solution(a, b):
    """Two solutions' inputs, states and costs (NMPCSolution fields u, x, cost) agree to AGREE of their scales."""
    u_scale = np.maximum(np.abs(a.u).max(axis=0), 1e-3)
    np.testing.assert_allclose(b.u / u_scale, a.u / u_scale, rtol=0, atol=AGREE)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=AGREE * max(1.0, np.abs(a.x).max()))
    assert b.cost == pytest.approx(a.cost, rel=AGREE)


def assert_stages_detected(problem):
    """CasADi's structure detection (its stats after a solve) found N intervals, N + 1 stages, of the
    sizes the stage-wise layout poses; at stage 0 it takes as many variables as states as x~_1 has
    (so with lifted copies all of x_0, u_0), which only splits that stage's variables differently."""
    st, L, N = problem.solver.stats(), problem.layout, problem.N
    assert st["N"] == N and len(st["nx"]) == len(st["nu"]) == len(st["ng"]) == N + 1
    assert st["nx"][1:] == L.nx[1:] and st["nu"][1:] == L.nu[1:] and st["ng"] == L.ng
    assert st["nx"][0] + st["nu"][0] == L.nx[0] + L.nu[0] == problem.nx + problem.nu
    assert len(L.nx) == N + 1 and sum(L.nx) + sum(L.nu) == len(L.z_from_w)
    return st


@pytest.mark.parametrize("case", ["free", "constrained", "obstacle"])
def test_fatrop_reproduces_ipopt_on_linear_model(linear_odin, case):
    """FATROP and IPOPT on the NLP of test_nmpc_on_linear_model_reproduces_linear_mpc (constrained:
    input, rate and soft pitch bounds, so the rate bound's lifted copies of u_{k-1} are in play;
    obstacle: those and a (static) ship in the way, 5 cm radius at (0.6, -0.31) m, whose soft
    distance rows and slacks are stage-wise too: the plan passes 1.9 cm from its centre, the slack
    taking 2.9 cm): the same inputs, states and cost (see TIGHT and AGREE), and the detected stages."""
    F, Ad, Bd, _, x_eq, u_eq = linear_odin
    N = 20
    Q, R = np.ones(12), np.full(6, 1e-3)
    P, _ = dare_terminal_weight(Ad, Bd, Q, R)
    cons = dict(u_min=-np.ones(6) * 5, u_max=np.ones(6) * 5, du_max=np.ones(6) * 2,
                soft=[(4, -0.01, 0.01)]) if case != "free" else {}
    obstacle = {}
    if case == "obstacle":
        cons["n_obs"] = 1
        obstacle = dict(obstacles=np.tile([0.6, -0.31], (N, 1, 1)), radii=np.array([0.05]), active=np.ones(1))
    x0 = x_eq + np.r_[0.5, -0.3, 0.2, 0.1, -0.1, 0.3, 0.1, 0, 0, 0, 0.1, 0]
    sols = {}
    for solver in ("ipopt", "fatrop"):
        nl = NMPCProblem(F, 12, 6, 12, N, Q, R, P, solver=solver, options=TIGHT[solver], **cons)
        sols[solver] = nl.solve(nl.parameters(x0, x_eq, u_eq, u_eq, model_parameters(), **obstacle),
                                nl.initial_guess(x0, u_eq))
        assert sols[solver].ok, sols[solver].status
    assert sols["fatrop"].status == "Success"
    assert_same_solution(sols["ipopt"], sols["fatrop"])
    st = assert_stages_detected(nl)
    assert st["nx"][1] == (12 if case == "free" else 18)  # x_k and, with the rate bound, v_k = u_{k-1}
    assert nl.layout.lifted == (case != "free")
    if case != "free":
        assert sols["fatrop"].slack_max > 0.01  # the soft pitch bound is active: the slacks are in play
    if case == "obstacle":
        assert sols["fatrop"].obstacle_slack_max > 0.01 and st["nu"][1] == 8  # u_k, s_k, o_k


LAUV_TRACKING = {  # LAUV_STEP of test_closed_loop (lauv_nmpc's weights), body wrench and on the actuators
    "wrench": dict(q_diag=(0, 0, 1, 10, 1, 10, 10, 1, 1, 0.1, 0.1, 0.1), r_diag=(0.01,) * 6,
                   input_min=(-20, -5, -5, -1, -5, -5), input_max=(20, 5, 5, 1, 5, 5)),
    "actuators": dict(inputs="actuators", q_diag=(0, 0, 1, 10, 3, 10, 10, 1, 1, 1, 1, 1), r_diag=(0.01, 1, 1, 1, 1),
                      rd_diag=(0.001, 10, 10, 10, 10), terminal="stage"),
}


@pytest.mark.parametrize("inputs", list(LAUV_TRACKING))
def test_fatrop_reproduces_ipopt_on_lauv_tracking(inputs):
    """The LAUV at 1.5 m/s, 5 m, asked for 8 m and 30 deg (course reference, soft pitch bound 45 deg):
    two controller steps (a cold start, then the shifted warm start) with IPOPT and with FATROP
    give the same plan (see TIGHT and AGREE). On the actuators (17 states with the actuator lags;
    fin rate limits and an Rd cost couple u_{k-1} and u_k, so the layout lifts copies of them) the
    detected stages are 22 states + 6 controls; on the wrench 12 + 7 (6 inputs and the slack)."""
    sim = Simulator("lauv", dt=0.01, integrator="RK4")
    context = ControlContext(params=sim.params, dt=0.1, actuator_names=sim.actuators.names, actuators=sim.actuators)
    settings = LAUV_TRACKING[inputs] | dict(
        setpoint=Setpoint(position=(0, 0, 8.0), euler_deg=(0, 0, 30.0), nu=(1.5, 0, 0, 0, 0, 0)),
        reference_kind="course", cruise_speed=1.5, follow_targets=False)
    eta, nu = np.array([0, 0, 5.0, 0, 0, 0]), np.array([1.5, 0, 0, 0, 0, 0])
    plans = {}
    for solver in ("ipopt", "fatrop"):
        ctrl = NMPCController(NMPCSettings(solver=solver, **settings))
        ctrl._solver_options = lambda s=solver: TIGHT[s]  # the tight options of the comparison
        ctrl.reset(context)
        plans[solver] = []
        for step in range(2):
            _, info = ctrl(0.1 * step, eta, nu)
            assert info.status == "ok", info.extra["solver_status"]
            x, u, *_ = ctrl.tracking.unpack(ctrl._w["tracking"])
            plans[solver].append(NMPCSolution(True, "", u, x, None, info.cost, 0, 0.0))
    for a, b in zip(plans["ipopt"], plans["fatrop"]):
        assert_same_solution(a, b)
    assert np.abs(plans["ipopt"][0].u).max() > 0.1  # a real manoeuvre, not a zero plan
    st = assert_stages_detected(ctrl.tracking)
    nx, nu_ = (17, 5) if inputs == "actuators" else (12, 6)
    assert ctrl.tracking.layout.lifted == (inputs == "actuators")
    assert st["nx"][1:-1] == [nx + nu_ if inputs == "actuators" else nx] * 19
    assert st["nu"][1:-1] == [nu_ + 1] * 19 and st["nx"][-1] == nx and st["nu"][-1] == 1



def test_whole_interval_shift_is_the_interpolation(linear_odin):
    """The warm-start shift by whole intervals (one gather of w) gives exactly the interpolating
    shift's values, resample_rows at nodes k + steps (the last node held), in every per-node
    block (states, inputs, soft-bound slacks), and leaves w itself alone."""
    F, Ad, Bd, *_ = linear_odin
    Q, R = np.ones(12), np.full(6, 1e-3)
    nl = NMPCProblem(F, 12, 6, 12, 5, Q, R, dare_terminal_weight(Ad, Bd, Q, R)[0], solver="rti",
                     options=SOLVERS["rti"], u_min=-np.ones(6), u_max=np.ones(6), soft=[(4, -0.01, 0.01)])
    assert nl.ns == 1
    w = np.random.default_rng(3).normal(size=nl.n_w)
    w_before = w.copy()
    for steps in (1, 2):
        want = w.copy()
        X, U, S, _, _ = nl._split(want)
        for block, n, size in ((X, 6, 12), (U, 5, 6), (S, 5, 1)):
            block.reshape(n, size)[:] = resample_rows(block.reshape(n, size), np.arange(n) + float(steps))
        np.testing.assert_array_equal(nl.shift(w, float(steps)), want)
    np.testing.assert_array_equal(w, w_before)

def test_fatrop_refuses_a_hessian_coupling_stages(linear_odin, monkeypatch):
    """CasADi gives FATROP only the stage blocks of the Hessian, so an Rd cost on u_k - u_{k-1} left
    un-lifted (the Jacobian has no coupling, so CasADi's own check passes) must be refused, not
    solved with a truncated Hessian (measured: ~500 iterations instead of 1, at N = 20 not
    converged in 1000); lifted (the default) it builds, and agrees with IPOPT."""
    F, _, _, _, x_eq, u_eq = linear_odin
    args = (F, 12, 6, 12, 5, np.ones(12), np.full(6, 1e-3), np.eye(12))
    monkeypatch.setattr(NMPCProblem, "_couples_inputs", lambda self: False)
    with pytest.raises(ConfigError, match="Hessian"):
        NMPCProblem(*args, Rd=np.full(6, 1.0), solver="fatrop")
    monkeypatch.undo()
    x0 = x_eq + np.r_[0.5, -0.3, 0.2, 0.1, -0.1, 0.3, 0.1, 0, 0, 0, 0.1, 0]
    sols = []
    for solver in ("ipopt", "fatrop"):
        nl = NMPCProblem(*args, Rd=np.full(6, 1.0), solver=solver, options=TIGHT[solver])
        sols.append(nl.solve(nl.parameters(x0, x_eq, u_eq, u_eq, model_parameters()), nl.initial_guess(x0, u_eq)))
    assert nl.layout.lifted and sols[1].ok
    assert_same_solution(*sols)


def test_fatrop_closed_loop_on_lauv():
    """lauv_nmpc_fatrop flying LAUV_STEP (heading 0 -> 30 deg, depth 5 -> 8 m at 1.5 m/s) for 3 s:
    every step solved (status ok, FATROP's Success), and the heading within 2 deg of 30 by then
    (lauv_nmpc, the same weights on the RTI, settles within 2 deg in 1.6 s)."""
    sim = Simulator("lauv", dt=0.01, integrator="RK4")
    sim.reset([0, 0, 5, 0, 0, 0], [1.5, 0, 0, 0, 0, 0])
    ctrl = make_controller("lauv_nmpc_fatrop", {"setpoint": {"position": [0, 0, 8.0], "euler_deg": [0, 0, 30.0],
                                                             "nu": [1.5, 0, 0, 0, 0, 0]}, "follow_targets": False})
    ctrl.reset(ControlContext(params=sim.params, dt=0.1))
    statuses = set()
    for _ in range(30):
        cmd, info = ctrl(sim.time, sim.eta, sim.nu)
        statuses.add((info.status, info.extra["solver_status"]))
        sim.apply_body_wrench(cmd.wrench_b)
        sim.step(10)
    assert statuses == {("ok", "Success")}
    assert abs(np.degrees(sim.eta[5]) - 30.0) < 2.0 and sim.eta[2] > 5.5


def test_fatrop_refuses_minimum_time():
    """The minimum-time problem's free final time T is one variable of every stage: FATROP is refused
    for it with a ConfigError naming the field, in the settings and in NMPCProblem."""
    with pytest.raises(ConfigError) as exc:
        NMPCSettings(solver="fatrop", mode="min_time")
    assert exc.value.field == "mode"
    with pytest.raises(ConfigError) as exc:
        make_controller("lauv_nmpc_fatrop", {"mode": "min_time"})
    assert "mode" in exc.value.field and "FATROP" in str(exc.value)
    x, u, p, h = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 1), ca.SX.sym("h")
    F = ca.Function("F", [x, u, p, h], [x + h * ca.vertcat(x[1], u)])
    with pytest.raises(ConfigError) as exc:
        NMPCProblem(F, 2, 1, 1, 5, np.ones(2), np.ones(1), np.ones(2), solver="fatrop",
                    min_time={"T_min": 1.0, "T_max": 5.0, "weight": 10.0})
    assert exc.value.field == "mode"
    NMPCSettings(solver="fatrop")  # tracking is fine


# ----------------------------------------------------------------- fallback
ODIN_MPC = dict(q_diag=(10,) * 6 + (1,) * 6, r_diag=(1e-3,) * 6, input_min=(-100,) * 6, input_max=(100,) * 6,
                setpoint=Setpoint(position=(2, 1, 6), euler_deg=(0, 0, 30)))


ODIN_RK4 = PredictionModel(load_params("odin")).rk4(0.1, 4)


def odin_step(x, tau):
    return np.asarray(ODIN_RK4(x, tau, np.zeros(12))).ravel()


@pytest.mark.parametrize("kind", ["linear", "nmpc"])
def test_forced_failures_fall_back_to_shifted_plan_then_pid(kind):
    """Failed solves play the shifted plan (status fallback_shift) for max_shift steps, then the PID
    (fallback_safe) until a solve succeeds again (ok). The shifted inputs are the plan's own;
    the PID's wrench is held to the MPC's input bounds (+-100) like every input it sends."""
    fb = FallbackSettings(max_shift=3)
    if kind == "linear":
        ctrl = LinearMPCController(LinearMPCSettings(fallback=fb, **ODIN_MPC))
    else:
        ctrl = NMPCController(NMPCSettings(solver="rti", fallback=fb, **ODIN_MPC))
    context = ControlContext(params=load_params("odin"), dt=0.1)
    ctrl.reset(context)
    pid = OdinPidController()
    pid.reset(context)
    x = state_from([0, 0, 5, 0, 0, 0], np.zeros(6))
    for _ in range(3):
        cmd, info = ctrl(0.0, x[:6], x[6:])
        assert info.status == "ok"
        x = odin_step(x, cmd.wrench_b)
    plan = ctrl.fallback.plan_u.copy()
    ctrl.fail_next = 6
    statuses = []
    for k in range(6):
        cmd, info = ctrl(0.0, x[:6], x[6:])
        statuses.append(info.status)
        if k < 3:
            np.testing.assert_allclose(cmd.wrench_b, np.clip(plan[k + 1], -100, 100), atol=1e-9)
        else:
            ref = info.extra["reference"]
            np.testing.assert_allclose(cmd.wrench_b, np.clip(pid.track(x, ref).wrench_b, -100, 100), atol=1e-9)
        assert np.all(np.isfinite(cmd.wrench_b))
        x = odin_step(x, cmd.wrench_b)
    assert statuses == ["fallback_shift"] * 3 + ["fallback_safe"] * 3
    cmd, info = ctrl(0.0, x[:6], x[6:])
    assert info.status == "ok"


def test_real_solver_failure_and_time_limit_fall_back():
    """OSQP stopped after one iteration (max_iter = 1) or by a 1 ns time limit does not solve:
    with no plan yet the PID takes over; the run never sees an exception or a NaN."""
    context = ControlContext(params=load_params("odin"), dt=0.1)
    for settings in (LinearMPCSettings(max_iter=1, eps_abs=1e-9, eps_rel=1e-9, **ODIN_MPC),
                     LinearMPCSettings(fallback=FallbackSettings(max_solve_time=1e-9), **ODIN_MPC)):
        ctrl = LinearMPCController(settings)
        ctrl.reset(context)
        x = state_from([0, 0, 5, 0, 0, 0], np.zeros(6))
        for _ in range(3):
            cmd, info = ctrl(0.0, x[:6], x[6:])
            assert info.status == "fallback_safe", info.extra["solver_status"]
            assert info.extra["solver_status"] in ("maximum iterations reached", "run time limit reached")
            assert np.all(np.isfinite(cmd.wrench_b))
            x = odin_step(x, cmd.wrench_b)


@pytest.mark.parametrize("solver, status", [("ipopt", "Maximum_Iterations_Exceeded"), ("fatrop", "MaxIterExceeded")])
def test_interior_point_iteration_limit_falls_back(solver, status):
    """IPOPT or FATROP with max_iter = 1 from far away ends infeasible: fallback, not a crash."""
    ctrl = NMPCController(NMPCSettings(solver=solver, ipopt_max_iter=1, **ODIN_MPC))
    ctrl.reset(ControlContext(params=load_params("odin"), dt=0.1))
    cmd, info = ctrl(0.0, np.array([0, 0, 5, 0, 0, 0.0]), np.zeros(6))
    assert info.status == "fallback_safe"
    assert info.extra["solver_status"] == status
    assert np.all(np.isfinite(cmd.wrench_b))


def test_fatrop_exception_and_bad_option_fall_back():
    """FATROP raising (here: an option it does not know, which CasADi only reports at the solve)
    is a failed step through the fallback path, never an exception out of the controller."""
    ctrl = NMPCController(NMPCSettings(solver="fatrop", horizon=5, **ODIN_MPC))
    ctrl._solver_options = lambda: {"fatrop": {"max_wall_time": 1.0}}  # FATROP has no such option
    ctrl.reset(ControlContext(params=load_params("odin"), dt=0.1))
    cmd, info = ctrl(0.0, np.array([0, 0, 5, 0, 0, 0.0]), np.zeros(6))
    assert info.status == "fallback_safe" and info.extra["solver_status"].startswith("solver error")
    assert np.all(np.isfinite(cmd.wrench_b))


def test_solver_exception_and_diverged_iterate_fall_back():
    """A CasADi solver that raises (as sqpmethod does on NaN inside its QP) or returns a diverged
    iterate (shooting gaps beyond max_gap) is a failed step: shifted plan, then PID; never a crash."""
    ctrl = NMPCController(NMPCSettings(solver="sqp", sqp_iterations=1, **ODIN_MPC))
    ctrl.reset(ControlContext(params=load_params("odin"), dt=0.1))
    x = state_from([0, 0, 5, 0, 0, 0], np.zeros(6))
    cmd, info = ctrl(0.0, x[:6], x[6:])
    assert info.status == "ok"
    problem = ctrl.tracking
    real = problem.solver

    def raising(**kwargs):
        raise RuntimeError("Error in Function::call for 'nmpc' [Sqpmethod]\nNaN detected")

    problem.solver = raising
    cmd, info = ctrl(0.1, x[:6], x[6:])
    assert info.status == "fallback_shift" and info.extra["solver_status"].startswith("solver error")
    assert np.all(np.isfinite(cmd.wrench_b))

    def diverging(**kwargs):
        out = real(**kwargs)
        out["g"] = out["g"] * 0 + 1e12
        return out

    problem.solver = diverging
    problem.solver.stats = real.stats
    cmd, info = ctrl(0.2, x[:6], x[6:])
    assert info.status == "fallback_shift" and "diverging" in info.extra["solver_status"]
    problem.solver = real
    cmd, info = ctrl(0.3, x[:6], x[6:])
    assert info.status == "ok"


# ------------------------------------------------------------ compiled RTI
def test_compiled_rti_reproduces_rti_on_a_nonlinear_model():
    """The compiled, condensed RTI (DAQP) takes the same Gauss-Newton step as the RTI on OSQP
    (eps 1e-10, polished) on a nonlinear model with input, rate, soft-state bounds and an obstacle,
    three steps from the same iterates: the QP is the same, so the steps
    agree to OSQP's tolerance (bound 1e-6 of the iterate's scale; measured without the
    obstacle: 1e-10 to 4e-8)."""
    x, u, p = ca.SX.sym("x", 3), ca.SX.sym("u", 2), ca.SX.sym("p", 2)
    f = ca.vertcat(x[1], -ca.sin(x[0]) - 0.3 * x[1] * ca.fabs(x[1]) + u[0] + p[0], -x[2] + u[1] * x[0] + p[1])
    F = ca.Function("F", [x, u, p], [x + 0.1 * f])
    kw = dict(Rd=[0.1, 0.1], u_min=[-2, -1], u_max=[2, 1], du_max=[0.5, 0.5], soft=[(1, -0.4, 0.4)], n_obs=1,
              position_index=(0, 2), velocity_index=(1,), h=None)
    problems = {solver: NMPCProblem(F, 3, 2, 2, 10, [1, 1, 1], [0.1, 0.1], [5, 5, 5], solver=solver,
                                    options=SOLVERS[solver], **kw) for solver in ("rti", "rti_compiled")}
    a, b = problems["rti"], problems["rti_compiled"]
    obstacles = np.tile([0.9, 0.25], (10, 1, 1))
    par = a.parameters(np.array([1.0, 0.5, 0.2]), np.zeros(3), np.zeros(2), np.zeros(2), np.array([0.1, -0.1]),
                       obstacles=obstacles, radii=[0.3])
    w = a.initial_guess(np.array([0.8, 0.0, 0.0]), np.zeros(2))
    for _ in range(3):
        (wa, _, ok_a, _), (wb, _, ok_b, _) = a._solve(par, w), b._solve(par, w)
        assert ok_a and ok_b
        np.testing.assert_allclose(wb, wa, rtol=0, atol=1e-6 * max(1.0, np.abs(wa).max()))
        w = wa
    assert b.rti_compiled.path in ("compiled", "casadi")


def test_compiled_rti_closed_loop_matches_rti_on_lauv():
    """lauv_nmpc (RTI) flying the heading and depth step for 3 s, on OSQP and on the compiled,
    condensed QP: the same trajectory to OSQP's default tolerance (eps 1e-5; bound
    1e-3 m and 1e-3 rad) and the same closed-loop cost to 0.1 %."""
    runs = {}
    for solver in ("rti", "rti_compiled"):
        sim = Simulator("lauv", dt=0.01, integrator="RK4")
        sim.reset([0, 0, 5, 0, 0, 0], [1.5, 0, 0, 0, 0, 0])
        ctrl = make_controller("lauv_nmpc", {"solver": solver, "follow_targets": False, "setpoint": {
            "position": [0, 0, 8.0], "euler_deg": [0, 0, 30.0], "nu": [1.5, 0, 0, 0, 0, 0]}})
        ctrl.reset(ControlContext(params=sim.params, dt=0.1))
        etas, cost = [], 0.0
        for _ in range(30):
            cmd, info = ctrl(sim.time, sim.eta, sim.nu)
            assert info.status == "ok", info.extra["solver_status"]
            cost += info.cost
            sim.apply_body_wrench(cmd.wrench_b)
            sim.step(10)
            etas.append(sim.eta.copy())
        runs[solver] = np.array(etas), cost
    np.testing.assert_allclose(runs["rti_compiled"][0], runs["rti"][0], rtol=0, atol=1e-3)
    assert runs["rti_compiled"][1] == pytest.approx(runs["rti"][1], rel=1e-3)


def test_daqp_zero_bound_guess_gives_daqps_solution():
    """DaqpSolver(zero_bound_guess=True), the compiled RTI's, on random strictly convex QPs
    (30 variables, 10 rows) one after the other on one solver. Where the bounds at zero are the
    optimum's active set (none at zero and the unconstrained minimizer feasible; five upper
    bounds at zero with positive multipliers) the guessed point is taken (0 iterations, DAQP not
    called); where bounds or rows away from zero cut it, or bounds at zero are not active, DAQP
    solves (warm-started from the multipliers the guess left). Each time the solution of plain
    DAQP, to 1e-9 of |z| (DAQP's tolerances)."""
    from uwsim.controllers.dense_qp import DaqpSolver

    rng = np.random.default_rng(3)
    n, m = 30, 10
    fast, plain = DaqpSolver(zero_bound_guess=True), DaqpSolver()
    for case in ("free", "bounds cut", "rows cut", "zero active", "free", "zero inactive", "zero active"):
        X = rng.normal(size=(n, n))
        H, A = X @ X.T + np.eye(n), rng.normal(size=(m, n))
        z_opt = rng.normal(size=n)
        multipliers = np.zeros(n)  # on z_opt[:5] = 0 at its upper bound 0 (zero active)
        if case.startswith("zero"):
            z_opt[:5] = 0.0
            multipliers[:5] = rng.uniform(1.0, 2.0, 5) * (1 if case == "zero active" else -1)
        q = -H @ z_opt - multipliers
        z_lo, z_hi, a_lo, a_hi = z_opt - 1, z_opt + 1, A @ z_opt - 1, A @ z_opt + 1
        if case.startswith("zero"):
            z_hi[:5] = 0.0
        if case == "bounds cut":
            z_hi[:5] = z_opt[:5] - 0.5
        if case == "rows cut":
            a_hi[:3] = (A @ z_opt)[:3] - 0.5
        a, b = fast.solve(H, q, A, z_lo, z_hi, a_lo, a_hi), plain.solve(H, q, A, z_lo, z_hi, a_lo, a_hi)
        assert a.ok and b.ok
        assert (a.iterations == 0) == (case in ("free", "zero active")), case
        np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-9 * np.abs(b.z).max())
        assert a.objective == pytest.approx(b.objective, rel=1e-9)


def test_daqp_zero_bound_guess_with_every_variable_fixed():
    """Every bound at zero (all inputs saturated there): nothing is left to factor. With
    gradients pushing into the bounds the guess is the optimum z = 0 (q = 1 > 0 at lower bounds
    of 0); pulling out of them (q = -1), DAQP solves: z = -H^-1 q = 1 within [0, 2]. Each as plain
    DAQP, to 1e-12."""
    from uwsim.controllers.dense_qp import DaqpSolver

    fast, plain = DaqpSolver(zero_bound_guess=True), DaqpSolver()
    no_rows = (np.zeros((0, 3)), np.zeros(0), np.zeros(0))
    for q, z_hi, z_expected in ((np.ones(3), np.ones(3), np.zeros(3)), (-np.ones(3), 2 * np.ones(3), np.ones(3))):
        z_lo = np.zeros(3)
        a = fast.solve(np.eye(3), q, no_rows[0], z_lo, z_hi, no_rows[1], no_rows[2])
        b = plain.solve(np.eye(3), q, no_rows[0], z_lo, z_hi, no_rows[1], no_rows[2])
        assert a.ok and b.ok
        np.testing.assert_allclose(a.z, z_expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.z, z_expected, rtol=0, atol=1e-12)
    crossed = fast.solve(np.eye(3), np.ones(3), no_rows[0], np.zeros(3), -np.ones(3), no_rows[1], no_rows[2])
    assert not crossed.ok  # z_hi < z_lo: infeasible, not the guessed z = 0


def _double_integrator(h):
    """x = [position, velocity], u = acceleration held over h: exact (x + v h + u h^2/2, v + u h)."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 1)
    return ca.Function("F", [x, u, p], [ca.vertcat(x[0] + x[1] * h + u * h ** 2 / 2, x[1] + u * h)])


@pytest.mark.parametrize("midpoints", [False, True], ids=["nodes", "midpoints"])
def test_soft_bound_at_interval_midpoints(midpoints):
    """A double integrator at 0.9 m moving at 1 m/s towards a soft bound of 1 m on its position,
    nodes 1 s apart, slack weighed 1e6 (IPOPT, converged). At the nodes alone the plan brakes just
    enough to meet the bound at node 1, x_1 = 0.9 + 1 + u/2 <= 1 (u <= -1.8 m/s^2), and between
    nodes the position overshoots: x(t) = 0.9 + t + u t^2/2 is 1.175 m at t = 0.5 s for u = -1.8.
    With ``F_mid`` the bound holds at the midpoints too (exact model: x(0.5) = 1.4 + u/8 <= 1
    needs u <= -3.2): every midpoint of the plan within 1 m plus the reported slack plus IPOPT's
    1e-8 tolerance."""
    h, N = 1.0, 5
    F = _double_integrator(h)
    prob = NMPCProblem(F, 2, 1, 1, N, [1.0, 0.1], [1e-3], [1.0, 0.1], u_min=[-10.0], u_max=[10.0],
                       soft=[(0, -np.inf, 1.0)], slack_l2=1e6, slack_l1=1e6, solver="ipopt",
                       options={"ipopt": {"tol": 1e-10, "constr_viol_tol": 1e-10}},
                       F_mid=_double_integrator(h / 2) if midpoints else None)
    par = prob.parameters(np.array([0.9, 1.0]), np.array([1.0, 0.0]), np.zeros(1), np.zeros(1), np.zeros(1))
    sol = prob.solve(par, prob.initial_guess(np.array([0.9, 1.0]), np.zeros(1)))
    assert sol.ok, sol.status
    x_mid = sol.x[:-1, 0] + sol.x[:-1, 1] * h / 2 + sol.u[:, 0] * (h / 2) ** 2 / 2
    assert np.all(sol.x[1:, 0] <= 1.0 + sol.slack_max + 1e-8)
    if midpoints:
        assert np.all(x_mid <= 1.0 + sol.slack_max + 1e-8), x_mid
        assert sol.u[0, 0] <= -3.2 + 1e-6
    else:
        assert x_mid[0] > 1.1  # the overshoot between nodes the midpoint rows remove


def test_fatrop_refuses_midpoint_soft_bounds():
    """Midpoint rows use the next node's slack (another FATROP stage): refused, naming the field."""
    with pytest.raises(ConfigError) as exc:
        NMPCProblem(_double_integrator(1.0), 2, 1, 1, 5, np.ones(2), np.ones(1), np.ones(2),
                    soft=[(0, -np.inf, 1.0)], solver="fatrop", F_mid=_double_integrator(0.5))
    assert exc.value.field == "solver"


def _pendulum_problem(**options):
    """The nonlinear toy model of the test above on rti_compiled, with its gaps computed apart."""
    x, u, p = ca.SX.sym("x", 3), ca.SX.sym("u", 2), ca.SX.sym("p", 2)
    f = ca.vertcat(x[1], -ca.sin(x[0]) - 0.3 * x[1] * ca.fabs(x[1]) + u[0] + p[0], -x[2] + u[1] * x[0] + p[1])
    F = ca.Function("F", [x, u, p], [x + 0.1 * f])
    pb = NMPCProblem(F, 3, 2, 2, 10, [1, 1, 1], [0.1, 0.1], [5, 5, 5], u_min=[-2, -1], u_max=[2, 1],
                     solver="rti_compiled", options=options, h=None)

    def step(x, u):  # F by CasADi's own evaluation, not the generated C
        return np.asarray(F(x, u, np.zeros(2))).ravel()

    def gap(w, total=False):  # max |F(x_k, u_k) - x_{k+1}|, or the sum of them all (|c|_1)
        X, U, _, _, _ = pb.unpack(w)
        c = np.array([step(X[k], U[k]) - X[k + 1] for k in range(pb.N)])
        return float(np.sum(np.abs(c)) if total else np.max(np.abs(c)))

    return pb, gap, step


def test_compiled_rti_halves_a_step_that_raises_the_merit():
    """From a gap-free guess (the model rolled out at zero input) the first QP's full step lowers
    the cost J and leaves shooting gaps c second order in the step (no other rows here, so the
    merit is phi = J + sigma |c|_1, evaluated apart by CasADi). With sigma between
    (J_0 - J_1) / |c_1|_1, where the full step raises phi, and (J_0 - J_1/2) / |c_1/2|_1, where
    the half step does not, the step taken is exactly the half step w + (w_new - w) / 2, and its
    cost is the OCP's cost there. Without merit_weight (the default) the full step is taken."""
    pb, gap, step = _pendulum_problem()
    x0 = np.array([1.0, 0.5, 0.2])
    par = pb.parameters(x0, np.zeros(3), np.zeros(2), np.zeros(2), np.zeros(2))
    w0 = pb.initial_guess(x0, np.zeros(2))
    X0 = w0[:(pb.N + 1) * 3].reshape(pb.N + 1, 3)
    for k in range(pb.N):
        X0[k + 1] = step(X0[k], np.zeros(2))
    assert gap(w0) < 1e-15
    w_full, _, ok, _ = pb._solve(par, w0)
    assert ok
    half = w0 + 0.5 * (w_full - w0)
    J = {name: float(pb._cost_fn(w, par)) for name, w in (("0", w0), ("1", w_full), ("h", half))}
    c_full, c_half = gap(w_full, total=True), gap(half, total=True)
    low, high = (J["0"] - J["1"]) / c_full, (J["0"] - J["h"]) / c_half
    assert 0 < low < high  # the gaps fall about 4x with the step, the cost gain only 4/3x
    pb2, _, _ = _pendulum_problem(merit_weight=0.5 * (low + high))
    w_taken, _, ok, _ = pb2._solve(par, w0)
    assert ok
    np.testing.assert_allclose(w_taken, half, rtol=0, atol=1e-12)
    assert pb2.rti_compiled.cost == pytest.approx(J["h"], rel=1e-12)


def test_compiled_rti_reports_its_path():
    """The controller names the path its QPs took (generated C or CasADi) and the QP solver, for
    summary.json's compute_paths."""
    sim = Simulator("lauv", dt=0.01, integrator="RK4")
    ctrl = make_controller("lauv_nmpc", {"solver": "rti_compiled", "horizon": 5})
    ctrl.reset(ControlContext(params=sim.params, dt=0.1))
    paths = ctrl.compute_paths
    assert paths["controller"] in ("compiled (daqp)", "casadi (daqp)")
    assert (paths["controller_reason"] is None) == paths["controller"].startswith("compiled")
