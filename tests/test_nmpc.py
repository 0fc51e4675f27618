"""Nonlinear MPC: against the linear MPC on a linear model; fallback on forced and real failures."""

import casadi as ca
import numpy as np
import pytest

from uwsim import load_params
from uwsim.controllers.base import ControlContext
from uwsim.controllers.linear_mpc import (
    LinearMPCController,
    LinearMPCProblem,
    LinearMPCSettings,
    dare_terminal_weight,
)
from uwsim.controllers.mpc_common import FallbackSettings, Setpoint
from uwsim.controllers.nmpc import NMPCController, NMPCProblem, NMPCSettings
from uwsim.controllers.pid import OdinPidController
from uwsim.prediction import PredictionModel, model_parameters, state_from

SOLVERS = {
    "ipopt": {"ipopt": {"tol": 1e-12, "constr_viol_tol": 1e-12, "compl_inf_tol": 1e-12, "max_iter": 500}},
    "rti": {"osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True, "max_iter": 200000}},
    "sqp": {"max_iter": 1, "qpsol_options": {"osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10,
                                                      "polishing": True, "max_iter": 200000}}},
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
@pytest.mark.parametrize("solver", ["ipopt", "rti", "sqp"])
def test_nmpc_on_linear_model_reproduces_linear_mpc(linear_odin, solver, constrained):
    """The NMPC's OCP with F(x, u) = Ad x + Bd u + cd is the linear MPC's QP: same inputs.

    With input, rate and soft pitch bounds active or not. The linear MPC is
    solved by OSQP at eps 1e-10 (with polishing); IPOPT at tol 1e-12 (an
    interior point: ~1e-6 of the scale near active bounds); the RTI and one
    sqpmethod iteration are one QP from any guess, so exact up to OSQP.
    Bound: 1e-4 of the input scale for IPOPT, 1e-6 for the QP-based ones.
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
    tol = 1e-4 if solver == "ipopt" else 1e-6
    np.testing.assert_allclose(sol.u, ref.u, atol=tol * scale)
    np.testing.assert_allclose(sol.x, ref.x, atol=tol * max(1.0, np.abs(ref.x).max()))
    assert sol.cost == pytest.approx(ref.cost, rel=1e-5)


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


def test_ipopt_iteration_limit_falls_back():
    """IPOPT with max_iter = 1 from far away ends infeasible: fallback, not a crash."""
    ctrl = NMPCController(NMPCSettings(solver="ipopt", ipopt_max_iter=1, **ODIN_MPC))
    ctrl.reset(ControlContext(params=load_params("odin"), dt=0.1))
    cmd, info = ctrl(0.0, np.array([0, 0, 5, 0, 0, 0.0]), np.zeros(6))
    assert info.status == "fallback_safe"
    assert info.extra["solver_status"] == "Maximum_Iterations_Exceeded"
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
