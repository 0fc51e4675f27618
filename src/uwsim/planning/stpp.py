"""Time-efficient open-loop thrust strategies by switching-time parametrization (seed 002 §3, Fig. 2).

Seed 002's experiments (Chyba et al. 2007a, b; Fig. 2: the "(STPP)^2" strategy to
eta_T = (6, 4, 1, 0, 0, 0) in about 25 s) run a thrust plan computed before the dive, with
no feedback: a few constant thrust arcs joined by 0.9 s linear junctions, the arcs' levels
and switching times optimized for time. Here the same parametrization is solved with
CasADi and IPOPT on the real-fluid model (added mass, quadratic and linear drag, CG below
CB: uwsim.dynamics.prediction, the same model as the plant):

    thrust(t): 0 -> T_1 (0.9 s ramp), T_1 held d_1, ramp to T_2, ..., T_K held d_K, ramp to 0
    minimize  sum_k d_k + eps |T|^2   over T_k in R^8 (all eight thrusters), d_k >= 0
    subject to x(t_f) = (eta_T, 0) (at rest at the target), RK4 dynamics (multiple shooting at
    the arc boundaries), and commands that cancel the thrusters' lag, c = T + tau_thr T',
    within [thrust_min, thrust_max] (on a ramp from a to b: a + k (b - a) and b + k (b - a),
    k = tau_thr / 0.9 s, both inside the limits).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics.frames import rotation_from_euler
from ..dynamics.params import VehicleParams
from ..dynamics.prediction import NP, LinearThrustInput, PredictionModel
from ..solver_output import captured
from .segments import PlanInfeasible
from .time_law import JUNCTION_S


@dataclass(frozen=True)
class StppSettings:
    arcs: int = 3
    steps_per_ramp: int = 4  # RK4 steps per 0.9 s junction
    steps_per_arc: int = 20  # RK4 steps per held arc (the end pose then agrees with a 0.01 s RK4 to about 1 mm)
    effort_weight: float = 1e-5  # s/N^2: picks among equally fast strategies
    max_iter: int = 400


def _rk4_linear_input(f, x, u0, u1, p, h):
    """One RK4 step of x' = f(x, u(t), p) with u linear from u0 to u1 over the step."""
    um = 0.5 * (u0 + u1)
    k1 = f(x, u0, p)
    k2 = f(x + 0.5 * h * k1, um, p)
    k3 = f(x + 0.5 * h * k2, um, p)
    k4 = f(x + h * k3, u1, p)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@dataclass
class StppPlan:
    """An optimized thrust strategy: arc levels (K x n, N), hold durations (K, s), and the motion the
    model predicts for it on a fine grid (``t``, ``eta``, ``nu``)."""

    levels: np.ndarray
    holds: np.ndarray
    time_constant: np.ndarray
    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    junction: float = JUNCTION_S
    solver_status: str = ""

    @property
    def knots(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, thrust levels) of the piecewise-linear thrust: ramps of ``junction`` between holds."""
        times, values = [0.0], [np.zeros(self.levels.shape[1])]
        for level, hold in zip(self.levels, self.holds):
            times += [times[-1] + self.junction, times[-1] + self.junction + hold]
            values += [level, level]
        times.append(times[-1] + self.junction)
        values.append(np.zeros(self.levels.shape[1]))
        return np.array(times), np.array(values)

    @property
    def duration(self) -> float:
        return float(self.knots[0][-1])

    def inputs(self, t: float) -> np.ndarray:
        times, values = self.knots
        return np.array([np.interp(t, times, values[:, j]) for j in range(values.shape[1])])

    def input_rates(self, t: float) -> np.ndarray:
        times, values = self.knots
        i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        h = times[i + 1] - times[i]
        return (values[i + 1] - values[i]) / h if h > 0 else np.zeros(values.shape[1])

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        eta = np.array([np.interp(t, self.t, self.eta[:, j]) for j in range(6)])
        nu = np.array([np.interp(t, self.t, self.nu[:, j]) for j in range(6)])
        return eta, nu

    def segment_table(self) -> list[dict]:
        times, _ = self.knots
        return [{"name": f"arc {k + 1}", "kind": "thrust arc", "start_s": float(times[2 * k + 1]),
                 "duration_s": float(h), "thrust_N": lv.round(2).tolist()}
                for k, (lv, h) in enumerate(zip(self.levels, self.holds))]


def plan_stpp(p: VehicleParams, actuators, eta0_n, eta_T_n, settings: StppSettings = StppSettings(),
              grid_dt: float = 0.01) -> StppPlan:
    """The time-efficient thrust strategy from eta0 at rest to eta_T at rest (seed 002 Fig. 2's problem)."""
    th = actuators.thrusters
    B = np.array(actuators.B_thrusters[:, :len(th)], float)
    lo = np.array([t.thrust_min for t in th])
    hi = np.array([t.thrust_max for t in th])
    tau = np.array([t.time_constant for t in th])
    k_lag = tau / JUNCTION_S
    model = PredictionModel(p, LinearThrustInput(B))
    f = model.f
    K, n = settings.arcs, len(th)
    par = ca.DM.zeros(NP)
    x0 = np.concatenate([eta0_n, np.zeros(6)])
    xT = np.concatenate([eta_T_n, np.zeros(6)])

    opti = ca.Opti()
    T = opti.variable(n, K)
    d = opti.variable(K)
    X = opti.variable(12, 2 * K + 2)  # states at the start of each ramp / hold, and the end
    opti.subject_to(X[:, 0] == x0)
    levels = [ca.DM.zeros(n)] + [T[:, k] for k in range(K)] + [ca.DM.zeros(n)]
    col = 0
    for k in range(K + 1):  # ramp k: levels[k] -> levels[k + 1], then hold k (none after the last ramp)
        a, b = levels[k], levels[k + 1]
        x = X[:, col]
        h = JUNCTION_S / settings.steps_per_ramp
        for i in range(settings.steps_per_ramp):
            u0 = a + (b - a) * (i / settings.steps_per_ramp)
            u1 = a + (b - a) * ((i + 1) / settings.steps_per_ramp)
            x = _rk4_linear_input(f, x, u0, u1, par, h)
        col += 1
        opti.subject_to(X[:, col] == x)
        for end in (a, b):  # the lag-cancelling command on this ramp stays within the limits
            opti.subject_to(opti.bounded(lo, end + ca.DM(k_lag) * (b - a), hi))
        if k < K:
            x = X[:, col]
            h = d[k] / settings.steps_per_arc
            for _ in range(settings.steps_per_arc):
                x = _rk4_linear_input(f, x, b, b, par, h)
            col += 1
            opti.subject_to(X[:, col] == x)
    opti.subject_to(X[:, -1] == xT)
    opti.subject_to(opti.bounded(0.0, d, 60.0))
    opti.subject_to(opti.bounded(np.tile(lo[:, None], (1, K)), T, np.tile(hi[:, None], (1, K))))
    opti.minimize(ca.sum1(d) + settings.effort_weight * ca.sumsqr(T))

    # initial guess: push along the displacement with the least-norm thrusts, coast, brake
    R0 = rotation_from_euler(*eta0_n[3:])
    dir_b = R0.T @ (np.asarray(eta_T_n[:3]) - eta0_n[:3])
    push = np.clip(np.linalg.pinv(B) @ np.r_[60 * dir_b / max(np.linalg.norm(dir_b), 1e-9), 0, 0, 0], 0.6 * lo, 0.6 * hi)
    guess = [push] + [np.zeros(n)] * (K - 2) + [-push] if K >= 2 else [push]
    opti.set_initial(T, np.column_stack(guess))
    opti.set_initial(d, np.full(K, 3.0))
    opti.set_initial(X, np.linspace(x0, xT, 2 * K + 2).T)
    # L-BFGS instead of the exact Hessian: the Hessian of the nested RK4 steps took most of the solve
    # (its construction, then 33 ms an iteration: 10.5 s in all); L-BFGS reaches the same optimum (10.153 s,
    # the same arcs to 1e-3 s) in 2.9 s on this 2-core machine.
    opti.solver("ipopt", {"expand": True, "print_time": False},
                {"max_iter": settings.max_iter, "print_level": 0, "tol": 1e-8, "acceptable_tol": 1e-6,
                 "hessian_approximation": "limited-memory"})
    with captured():
        try:
            sol = opti.solve()
            status = "Solve_Succeeded"
        except RuntimeError as exc:
            raise PlanInfeasible(f"STPP to {np.round(eta_T_n, 3).tolist()}: IPOPT found no strategy with "
                                 f"{K} arcs ({opti.return_status()}): {exc}") from exc
    levels_v = np.array(sol.value(T)).reshape(n, K).T
    holds_v = np.maximum(np.array(sol.value(d)).reshape(K), 0.0)
    plan = StppPlan(levels_v, holds_v, tau, np.zeros(1), np.zeros((1, 6)), np.zeros((1, 6)), solver_status=status)
    t, eta, nu = predict(model, plan, x0, grid_dt)
    plan.t, plan.eta, plan.nu = t, eta, nu
    return plan


def predict(model: PredictionModel, plan: StppPlan, x0: np.ndarray, dt: float):
    """The model's motion under the plan's thrust, RK4 with the thrust linear over each step (t, eta, nu)."""
    n_steps = int(np.ceil(plan.duration / dt))
    t = np.linspace(0.0, plan.duration, n_steps + 1)
    h = t[1] - t[0]
    x, u0, u1 = ca.SX.sym("x", 12), ca.SX.sym("u0", model.nu), ca.SX.sym("u1", model.nu)
    step = ca.Function("step", [x, u0, u1], [_rk4_linear_input(model.f, x, u0, u1, ca.DM.zeros(NP), h)])
    U = np.array([plan.inputs(tk) for tk in t])
    traj = step.mapaccum("traj", n_steps)(x0, U[:-1].T, U[1:].T)
    X = np.column_stack([x0, np.array(traj)]).T
    return t, X[:, :6], X[:, 6:]
