"""Linear MPC on OSQP and seed 003's Delta-u MPC against their closed forms and LQR."""

import numpy as np
import pytest

from uwsim import load_params
from uwsim.controllers.base import ControlContext
from uwsim.controllers.linear_mpc import (
    DeltaUMPC,
    LinearMPCController,
    LinearMPCProblem,
    LinearMPCSettings,
    condensed_solution,
    delta_u_augment,
    delta_u_closed_form,
    delta_u_prediction,
)
from uwsim.controllers.weights import dare_terminal_weight
from uwsim.controllers.mpc_common import Setpoint, SoftBound
from uwsim.dynamics.prediction import PredictionModel, model_parameters, state_from

TIGHT = dict(eps_abs=1e-10, eps_rel=1e-10, polishing=True, max_iter=200000)
"""OSQP at (near) machine tolerance, so comparisons test the QP, not the solver's accuracy."""


def linearized(vehicle, at_equilibrium=True):
    """(model, Ad, Bd, cd, x_eq, u_eq) of the vehicle at 0.1 s, about rest (or a moving state)."""
    model = PredictionModel(load_params(vehicle))
    if at_equilibrium:
        x = state_from([0, 0, 5, 0, 0, 0], np.zeros(6))
    else:
        x = state_from([1, -2, 6, 0.1, -0.05, 0.4], [1.0, 0.1, -0.05, 0.05, 0.02, -0.1])
    p = model_parameters([0.2, -0.1, 0.0])
    u = model.steady_input(x, p)
    Ad, Bd, cd = model.discrete_linearization(x, u, p, 0.1)
    return model, Ad, Bd, cd, x, u


@pytest.mark.parametrize("vehicle", ["lauv", "odin"])
def test_unconstrained_mpc_equals_closed_form(vehicle):
    """Sparse OSQP QP (with rate weight and affine term) = condensed normal-equation solution.

    OSQP at eps 1e-10 with polishing solves the equality-constrained QP to ~1e-9
    of the inputs' scale (tens of newtons): bound 1e-6 relative.
    """
    _, Ad, Bd, cd, x_lin, u_lin = linearized(vehicle, at_equilibrium=False)
    N = 15
    Q = np.array([0, 0, 1, 10, 1, 10, 10, 1, 1, 0.1, 0.1, 0.1]) + 0.5
    R = np.full(6, 1e-2)
    Rd = np.full(6, 5e-3)
    P, _ = dare_terminal_weight(Ad, Bd, Q, R)
    x0 = x_lin + np.r_[0.2, -0.1, 0.3, 0.05, -0.02, 0.2, 0.1, 0.0, 0.05, 0.0, 0.02, 0.0]
    x_ref = x_lin.copy()
    u_prev = u_lin + 0.5
    qp = LinearMPCProblem(12, 6, N, Q, R, P, Rd=Rd, osqp_settings=TIGHT)
    qp.update(Ad, Bd, cd, x0, x_ref, u_lin, u_prev)
    sol = qp.solve()
    U = condensed_solution(Ad, Bd, cd, x0, Q, R, P, x_ref, u_lin, N, Rd=Rd, u_prev=u_prev)
    assert sol.ok
    np.testing.assert_allclose(sol.u, U, atol=1e-6 * np.abs(U).max())
    # the predicted states are the model's own rollout of those inputs
    x = x0.copy()
    for k in range(N):
        x = Ad @ x + Bd @ sol.u[k] + cd
        np.testing.assert_allclose(sol.x[k + 1], x, atol=1e-6)


@pytest.mark.parametrize("N", [1, 5, 40])
def test_dare_terminal_cost_gives_lqr_first_move(N):
    """With P from the DARE the unconstrained MPC's first move is LQR's, u = u_eq - K (x - x_eq), for any N.

    (The DARE solution is the fixed point of the Riccati recursion, so the
    cost-to-go of every horizon is x' P x.) ODIN at rest, all states weighted.
    Bound: OSQP's accuracy, 1e-6 of the move.
    """
    _, Ad, Bd, cd, x_eq, u_eq = linearized("odin")
    Q, R = np.ones(12), np.full(6, 1e-3)
    P, K = dare_terminal_weight(Ad, Bd, Q, R, eps=0.0)
    x0 = x_eq + np.r_[0.5, -0.3, 0.2, 0.1, -0.1, 0.3, 0.1, 0, 0, 0, 0.1, 0]
    qp = LinearMPCProblem(12, 6, N, Q, R, P, osqp_settings=TIGHT)
    qp.update(Ad, Bd, cd, x0, x_eq, u_eq, u_eq)
    u_lqr = u_eq - K @ (x0 - x_eq)
    u0 = qp.solve().u[0]
    np.testing.assert_allclose(u0, u_lqr, atol=1e-6 * np.abs(u_lqr - u_eq).max())


def test_long_horizon_with_stage_terminal_cost_approaches_lqr():
    """With terminal weight Q instead of P, the first move converges to LQR's as N grows.

    The gap shrinks geometrically with the closed loop's slowest mode
    (ODIN's yaw, ~0.99 per step): it must fall by 10x from N = 10 to N = 200
    and be below 1 % of the move at N = 200.
    """
    _, Ad, Bd, cd, x_eq, u_eq = linearized("odin")
    Q, R = np.ones(12), np.full(6, 1e-3)
    _, K = dare_terminal_weight(Ad, Bd, Q, R, eps=0.0)
    x0 = x_eq + np.r_[0.5, -0.3, 0.2, 0.1, -0.1, 0.3, 0.1, 0, 0, 0, 0.1, 0]
    u_lqr = u_eq - K @ (x0 - x_eq)
    gaps = []
    for N in (10, 200):
        U = condensed_solution(Ad, Bd, cd, x0, Q, R, np.diag(Q), x_eq, u_eq, N)
        gaps.append(np.abs(U[0] - u_lqr).max() / np.abs(u_lqr - u_eq).max())
    assert gaps[1] < gaps[0] / 10 and gaps[1] < 1e-2


def test_active_constraints_are_met():
    """Input bounds, input-rate bounds and soft state bounds, all active at once.

    Hard bounds hold to OSQP's tolerance (1e-5 of the scale at eps 1e-7); the soft
    pitch bound holds up to its slack, and the slack vanishes (< 1e-6 rad) when
    the bound can be met.
    """
    _, Ad, Bd, cd, x_eq, u_eq = linearized("odin")
    N = 20
    u_max = np.full(6, 20.0)
    du = np.full(6, 4.0)
    qp = LinearMPCProblem(12, 6, N, np.ones(12), np.full(6, 1e-3), np.ones(12) * 10, u_min=-u_max, u_max=u_max,
                          du_max=du, soft=[(4, -0.01, 0.01)],
                          osqp_settings=dict(eps_abs=1e-7, eps_rel=1e-7, polishing=True, max_iter=100000))
    x0 = x_eq + np.r_[2.0, -1.0, 1.0, 0.1, 0.0, 0.3, 0, 0, 0, 0, 0, 0]
    qp.update(Ad, Bd, cd, x0, x_eq, u_eq, u_eq)
    sol = qp.solve()
    assert sol.ok
    assert np.isclose(np.abs(sol.u).max(), 20.0, atol=1e-3)  # input bound active
    steps = np.abs(np.diff(np.vstack([u_eq, sol.u]), axis=0))
    assert np.isclose(steps.max(), 4.0, atol=1e-3)  # rate bound active
    assert np.abs(sol.u).max() <= 20.0 * (1 + 1e-5)
    assert steps.max() <= 4.0 * (1 + 1e-5)
    theta = sol.x[1:, 4]
    assert np.abs(theta).max() <= 0.01 + 1e-5 + sol.slack_max
    assert sol.slack_max < 1e-6
    # the same problem without the soft bound does pitch beyond it: the bound was active
    free = LinearMPCProblem(12, 6, N, np.ones(12), np.full(6, 1e-3), np.ones(12) * 10, u_min=-u_max, u_max=u_max,
                            du_max=du, osqp_settings=TIGHT)
    free.update(Ad, Bd, cd, x0, x_eq, u_eq, u_eq)
    assert np.abs(free.solve().x[1:, 4]).max() > 0.015


def test_closed_loop_inputs_respect_bounds_exactly():
    """The controller clips into input and rate bounds, so the applied inputs meet them exactly."""
    settings = LinearMPCSettings(q_diag=(10,) * 6 + (1,) * 6, r_diag=(1e-3,) * 6,
                                 input_min=(-30.0,) * 6, input_max=(30.0,) * 6, input_rate_max=(50.0,) * 6,
                                 setpoint=Setpoint(position=(3, -2, 7), euler_deg=(0, 0, 60)),
                                 soft_bounds=(SoftBound("theta", -30, 30),))
    ctrl = LinearMPCController(settings)
    params = load_params("odin")
    ctrl.reset(ControlContext(params=params, dt=0.1))
    model = PredictionModel(params)
    F = model.rk4(0.1, 4)
    x = state_from([0, 0, 5, 0, 0, 0], np.zeros(6))
    u_prev = np.zeros(6)
    for _ in range(30):
        cmd, info = ctrl(0.0, x[:6], x[6:])
        u = cmd.wrench_b
        assert info.status == "ok"
        assert np.abs(u).max() <= 30.0
        assert np.abs(u - u_prev).max() <= 5.0 + 1e-12
        u_prev = u
        x = np.asarray(F(x, u, np.zeros(12))).ravel()



def test_compiled_pipeline_and_daqp_fly_the_python_pipeline_on_osqp():
    """The compiled model with DAQP against the Python pipeline on
    OSQP, both in closed loop on the RK4 model for 30 steps with rate and soft bounds: the same
    inputs to OSQP's accuracy. OSQP stops within ~1e-4 of u_scale of the optimum at its
    default eps 1e-5 (tests/test_condensed_qp.py), DAQP at the optimum; bound 1e-3 of the input
    bound (30), the loop being stable (the differences do not grow)."""
    settings = LinearMPCSettings(q_diag=(10,) * 6 + (1,) * 6, r_diag=(1e-3,) * 6,
                                 input_min=(-30.0,) * 6, input_max=(30.0,) * 6, input_rate_max=(50.0,) * 6,
                                 setpoint=Setpoint(position=(3, -2, 7), euler_deg=(0, 0, 60)),
                                 soft_bounds=(SoftBound("theta", -30, 30),))
    params = load_params("odin")
    fast = LinearMPCController(LinearMPCSettings(**{**settings.__dict__, "qp_solver": "daqp"}))
    slow = LinearMPCController(LinearMPCSettings(**{**settings.__dict__, "qp_solver": "osqp", "codegen": False}))
    for ctrl in (fast, slow):
        ctrl.reset(ControlContext(params=params, dt=0.1))
    F = PredictionModel(params).rk4(0.1, 4)
    x = state_from([0, 0, 5, 0, 0, 0], np.zeros(6))
    for _ in range(30):
        (cmd, info), (cmd_slow, info_slow) = fast(0.0, x[:6], x[6:]), slow(0.0, x[:6], x[6:])
        assert info.extra["pipeline"] in ("model compiled, condensing compiled, qp daqp",
                                          "model casadi, condensing casadi, qp daqp")
        assert info_slow.extra["pipeline"] == "model numpy, condensing numpy, qp osqp"
        np.testing.assert_allclose(cmd.wrench_b, cmd_slow.wrench_b, rtol=0, atol=1e-3 * 30.0)
        x = np.asarray(F(x, cmd.wrench_b, np.zeros(12))).ravel()


# ------------------------------------------------------------------ seed 003
def test_delta_u_prediction_matches_simulation():
    """Y = F x + Phi Delta U (seed 003, eqs. 6-9) equals stepping the augmented model (to round-off)."""
    rng = np.random.default_rng(0)
    Am = np.array([[0.9, 0.1, 0.0], [0.05, 0.8, 0.0], [0.0, 0.1, 1.0]])
    Bm = np.array([[0.0], [0.2], [0.01]])
    Cm = np.array([[0.0, 0.0, 1.0]])
    A, B, C = delta_u_augment(Am, Bm, Cm)
    Np, Nc = 12, 4
    F, Phi = delta_u_prediction(A, B, C, Np, Nc)
    x = rng.normal(size=4)
    dU = rng.normal(size=Nc)
    y, xk = [], x.copy()
    for k in range(Np):
        xk = A @ xk + B @ [dU[k] if k < Nc else 0.0]
        y.append((C @ xk)[0])
    np.testing.assert_allclose(F @ x + Phi @ dU, y, atol=1e-13)
    # and the augmented model's output is the plant's: x_m driven by u = cumulative sum of Delta u
    xm_prev, u = rng.normal(size=3), 0.3
    xm = Am @ xm_prev + Bm[:, 0] * u  # a state the plant reached under the last input
    xa = np.concatenate([xm - xm_prev, Cm @ xm])
    for k in range(Nc):
        xm_next = Am @ xm + Bm[:, 0] * (u + dU[k])
        xa = A @ xa + B[:, 0] * dU[k]
        u, xm = u + dU[k], xm_next
        assert (C @ xa)[0] == pytest.approx((Cm @ xm)[0], abs=1e-12)


def test_delta_u_mpc_equals_seed_closed_form():
    """DeltaUMPC (OSQP, bounds inactive) = (Phi^T Phi + R_bar)^-1 Phi^T (R_s r - F x), seed 003 eq. 12.

    LAUV's sway/yaw-rate/yaw model linearized at 1.5 m/s, Np = 37, Nc = 4,
    R_bar = 20 (the seed's values). OSQP at eps 1e-8: agreement 1e-6 relative.
    """
    from uwsim.controllers.linear_mpc import LauvSeed003Controller, Seed003Settings

    ctrl = LauvSeed003Controller(Seed003Settings())
    ctrl.reset(ControlContext(params=load_params("lauv"), dt=0.1))
    mpc = ctrl.mpc
    free = DeltaUMPC(ctrl.Am, ctrl.Bm, ctrl.Cm, 37, 4, 20.0)
    rng = np.random.default_rng(2)
    for _ in range(3):
        x = np.concatenate([rng.normal(size=3) * 0.01, [rng.normal() * 0.3]])
        r = 0.5
        dU_closed = delta_u_closed_form(free.Phi, free.F, 20.0, r, x)
        dU, status = free.solve(x, r, 0.0)
        assert status == "solved"
        np.testing.assert_allclose(dU, dU_closed, atol=1e-6 * np.abs(dU_closed).max())
    # with the controller's rudder bounds active the moves stay inside them
    dU, status = mpc.solve(np.array([0, 0, 0, 0.0]), 1.5, 0.0)
    assert np.abs(dU).max() <= mpc.du_hi[0] * (1 + 1e-6)
    assert np.abs(np.cumsum(dU)).max() <= mpc.u_hi[0] * (1 + 1e-6)


@pytest.mark.parametrize("kind", ["linear", "nmpc"])
def test_actuator_mpc_takes_the_plants_actuators_from_the_context(kind, monkeypatch):
    """Given ControlContext.actuators (as the runner passes them) the MPCs on actuators build
    their input map from it and compile no vehicle model of their own; the map equals the
    one built from the vehicle's files (to 1e-15) and does not share the plant's state."""
    from uwsim import Simulator
    from uwsim.plant import actuators as actuators_module
    from uwsim.controllers.mpc_common import actuator_input_map
    from uwsim.controllers.nmpc import NMPCController, NMPCSettings

    sim = Simulator("lauv")
    from_files = actuator_input_map(sim.params)

    def no_compile(*args, **kwargs):
        raise AssertionError("the controller compiled the vehicle model")

    monkeypatch.setattr(actuators_module, "actuator_set_for", no_compile)
    settings = dict(inputs="actuators", r_diag=(0.01, 1, 1, 1, 1), soft_bounds=())
    ctrl = (LinearMPCController(LinearMPCSettings(**settings)) if kind == "linear"
            else NMPCController(NMPCSettings(solver="rti", terminal="stage", **settings)))
    ctrl.reset(ControlContext(params=sim.params, dt=0.1, actuator_names=sim.actuators.names,
                              actuators=sim.actuators))
    amap = ctrl.input_map
    assert amap.names == from_files.names and amap.actuators is not sim.actuators
    for name in ("B_thrusters", "Bx", "Bn", "k_lift", "k_drag", "u_min", "u_max"):
        np.testing.assert_allclose(getattr(amap, name), getattr(from_files, name), rtol=0, atol=1e-15)


@pytest.mark.parametrize("kind", ["linear", "nmpc"])
def test_actuator_mpc_refuses_another_vehicles_actuators(kind):
    """An MPC on the LAUV's actuators reset with ODIN's actuator names says so (ConfigError)."""
    from uwsim import Simulator
    from uwsim.controllers.nmpc import NMPCController, NMPCSettings
    from uwsim.errors import ConfigError

    settings = dict(inputs="actuators", r_diag=(0.01, 1, 1, 1, 1), soft_bounds=())
    ctrl = (LinearMPCController(LinearMPCSettings(**settings)) if kind == "linear"
            else NMPCController(NMPCSettings(solver="rti", terminal="stage", **settings)))
    with pytest.raises(ConfigError, match="are not the vehicle's"):
        ctrl.reset(ControlContext(params=load_params("lauv"), dt=0.1,
                                  actuator_names=Simulator("odin").actuators.names))


def test_controller_reports_its_paths():
    """compute_paths (summary.json) names the model step's, the condensing's and the QP's code;
    a reason only where something is not compiled (codegen off: numpy, with that reason)."""
    params = load_params("lauv")
    compiled = LinearMPCController(LinearMPCSettings())
    python = LinearMPCController(LinearMPCSettings(codegen=False))
    for ctrl in (compiled, python):
        ctrl.reset(ControlContext(params=params, dt=0.1))
    paths = compiled.compute_paths
    assert paths["controller"] in ("model compiled, condensing compiled, qp osqp",
                                   "model casadi, condensing casadi, qp osqp")  # rate bounds: OSQP
    assert (paths["controller_reason"] is None) == paths["controller"].startswith("model compiled")
    assert python.compute_paths == {"controller": "model numpy, condensing numpy, qp osqp",
                                    "controller_reason": "codegen off"}
