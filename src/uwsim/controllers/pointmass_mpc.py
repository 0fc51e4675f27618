"""The MPC of seed 001 on its point-mass AUV, built on the NMPC's optimal control problem.

Model (seed 001, after Aguiar et al. 2018), state X = [x, y, tau] (NED north, east in m;
tau the flow's time in s), input U = [u1, u2] (m/s through the water):

    x' = u1 + f_N(tau, y) + r_N,   y' = u2 + f_E(tau, y) + r_E,   tau' = 1

with f the scenario's known current as a forecast along the horizon
(:class:`uwsim.dynamics.flow_forecast.FlowForecast`; the seed's f_N = 1.1 exp(-(y/0.3)^2) cos(2 pi tau))
and r the residual the estimator measures (below). With ``forecast = false`` f = 0 and r is the
whole measured current, held constant over the horizon: the MPC the other vehicles have.

Cost (seed 001): J = integral over [t, t + tau_h] of u1^2 + u2^2 + (x - x_d)^2 + (y - y_d)^2,
on N intervals of h = tau_h / N with u held on each: the input term is exact, the state term
is the trapezoidal rule h sum_{k=1}^{N-1} |p_k - p_d|^2 + h/2 |p_N - p_d|^2 (its k = 0 term, a
constant, left out). That is :class:`~uwsim.controllers.nmpc.NMPCProblem` with
Q = h diag(1, 1, 0), P = Q / 2, R = h I, RK4 dynamics,
input bounds U- <= u <= U+, and the scenario's static obstacles as soft constraints kept between
the nodes (:mod:`uwsim.controllers.static_obstacles`; the margin's speed bound is
|U|max + the flow's speed bound).

Estimator: the point mass moves at u + v_c, so the current at the vehicle is measured as the
velocity over ground minus the input held since the last step; r follows its difference from the
forecast through a first-order filter of time constant ``residual_time_constant``.

Waypoints are taken in order: the goal (x_d, y_d) moves to the next one once the vehicle is within
the current one's tolerance.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Annotated, Literal

import casadi as ca
import numpy as np

from ..config import NonNegative, Positive
from ..errors import ConfigError
from ..dynamics.flow_forecast import FlowForecast
from ..dynamics.frames import rotation_from_euler
from .base import Command, ControlContext, ControllerInfo
from .nmpc import NMPCProblem
from .static_obstacles import fill_slots, footprints_at_depth

NX, NU, NP = 3, 2, 3  # [x, y, tau]; [u1, u2]; [r_N, r_E, forecast on (1) or off (0)]


@dataclass(frozen=True)
class PointMassMPCSettings:
    """Settings of :class:`PointMassMPC` (seed 001 leaves U-, U+, the goal and tau_h open).

    horizon N and prediction_dt h: tau_h = N h (s). input_min / input_max: U-, U+ (m/s).
    forecast: the known current along the horizon (else a constant estimate).
    flow_speed_bound: a bound (m/s) on the current's speed for the inter-node obstacle margin
    (None: the forecast's own bound). clearance: distance (m) kept from obstacle surfaces beyond
    the vehicle's radius (``ControlContext.vehicle_radius``). max_obstacles: static obstacle slots.
    """

    horizon: Annotated[int, Positive()] = 40
    prediction_dt: Annotated[float, Positive()] = 0.05
    input_min: tuple[float, float] = (-1.0, -1.0)
    input_max: tuple[float, float] = (1.0, 1.0)
    rk4_substeps: Annotated[int, Positive()] = 2
    solver: Literal["ipopt", "sqp"] = "ipopt"
    ipopt_tol: Annotated[float, Positive()] = 1e-8
    forecast: bool = True
    residual_time_constant: Annotated[float, Positive()] = 0.5
    flow_speed_bound: Annotated[float, NonNegative()] | None = None
    clearance: Annotated[float, NonNegative()] = 0.05
    max_obstacles: Annotated[int, NonNegative()] = 2
    obstacle_weight: Annotated[float, Positive()] = 1e4
    obstacle_weight_l1: Annotated[float, Positive()] = 1e3

    def __post_init__(self):
        if len(self.input_min) != NU or len(self.input_max) != NU:
            raise ConfigError(f"expected {NU} bounds (u1, u2), found {len(self.input_min)} and {len(self.input_max)}",
                              field="input_min")
        if not all(lo < hi for lo, hi in zip(self.input_min, self.input_max)):
            raise ConfigError(f"need input_min < input_max, found {list(self.input_min)} and {list(self.input_max)}",
                              field="input_max")


def point_mass_rhs(x, u, p, forecast: FlowForecast):
    """X' of the module docstring (CasADi): [u1 + p2 f_N + r_N, u2 + p2 f_E + r_E, 1]."""
    f = forecast.velocity_n(x[2], x[1])
    return ca.vertcat(u[0] + p[2] * f[0] + p[0], u[1] + p[2] * f[1] + p[1], 1.0)


def point_mass_rk4(forecast: FlowForecast, h: float, substeps: int) -> ca.Function:
    """F(x, u, p) -> x after h (s): ``substeps`` classic RK4 steps, u held."""
    x, u, p = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("p", NP)
    dt, xk = h / substeps, x
    for _ in range(substeps):
        k1 = point_mass_rhs(xk, u, p, forecast)
        k2 = point_mass_rhs(xk + dt / 2 * k1, u, p, forecast)
        k3 = point_mass_rhs(xk + dt / 2 * k2, u, p, forecast)
        k4 = point_mass_rhs(xk + dt * k3, u, p, forecast)
        xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("F_pointmass", [x, u, p], [xk])


class PointMassMPC:
    """Receding-horizon solution of seed 001's problem (module docstring); returns
    ``Command(actuators=[u1, u2])`` for :class:`uwsim.plant.pointmass.PointMassSimulator`."""

    Settings = PointMassMPCSettings

    def __init__(self, settings: PointMassMPCSettings = PointMassMPCSettings()):
        self.settings = settings

    def reset(self, context: ControlContext) -> None:
        s = self.settings
        self.context, self.dt = context, float(context.dt)
        self.flow = context.current_forecast or FlowForecast("constant", (0.0, 0.0, 0.0))
        h = s.prediction_dt
        u_bound = float(np.linalg.norm(np.maximum(np.abs(s.input_min), np.abs(s.input_max))))
        flow_bound = self.flow.max_speed_m_s if s.flow_speed_bound is None else s.flow_speed_bound
        W = h * np.diag([1.0, 1.0, 0.0])
        opts = {"ipopt": {"tol": s.ipopt_tol, "acceptable_tol": 1e-6}} if s.solver == "ipopt" else {"max_iter": 3}
        self.F = point_mass_rk4(self.flow, h, s.rk4_substeps)
        self.problem = NMPCProblem(
            self.F, NX, NU, NP, s.horizon, W, h * np.eye(NU), W / 2,
            u_min=s.input_min, u_max=s.input_max, soft=(), n_obs=s.max_obstacles,
            obstacle_l2=s.obstacle_weight, obstacle_l1=s.obstacle_weight_l1, position_index=(0, 1),
            solver=s.solver, options=opts, dt=self.dt, h=h, speed_bound=u_bound + flow_bound)
        self.goal_index = 0
        self.u_prev = np.zeros(NU)
        self.residual_n = np.zeros(2)
        self._w = None
        self._t_last = None

    # -------------------------------------------------------------- pieces
    def _goal(self, p_ne: np.ndarray) -> np.ndarray:
        """(x_d, y_d): the first waypoint not yet reached (the last one is held)."""
        targets = self.context.targets
        if not targets:
            return p_ne.copy()
        while (self.goal_index < len(targets) - 1
               and np.linalg.norm(p_ne - targets[self.goal_index].position_n[:2])
               <= targets[self.goal_index].tolerance):
            self.goal_index += 1
        return np.asarray(targets[self.goal_index].position_n[:2], float)

    def _update_residual(self, t: float, p_n: np.ndarray, v_n: np.ndarray) -> np.ndarray:
        """r: the measured current (velocity over ground minus the input held) less the forecast
        (when used), filtered; returned as the model parameter [r_N, r_E, forecast flag]."""
        s = self.settings
        measured = v_n[:2] - self.u_prev
        forecast = self.flow.velocity_n(t, p_n[1])[:2] if s.forecast else np.zeros(2)
        if self._t_last is None:
            self.residual_n = measured - forecast
        else:
            a = (t - self._t_last) / (s.residual_time_constant + (t - self._t_last))
            self.residual_n = self.residual_n + a * (measured - forecast - self.residual_n)
        self._t_last = t
        return np.array([self.residual_n[0], self.residual_n[1], 1.0 if s.forecast else 0.0])

    def _obstacles(self, depth: float):
        """Slots of the static obstacles met at this depth: centres at every node, radii, flags, half sizes."""
        pb, s = self.problem, self.settings
        found = footprints_at_depth(self.context.static_obstacles, depth, s.clearance, self.context.vehicle_radius)
        if len(found) > pb.n_obs:
            raise ConfigError(f"the scenario has {len(found)} obstacles at this depth, the controller "
                              f"{pb.n_obs} slots", field="control.settings.max_obstacles")
        slots = (np.zeros((pb.N, pb.n_obs, 2)), np.zeros(pb.n_obs), np.zeros(pb.n_obs), np.zeros((pb.n_obs, 2)))
        fill_slots(slots, 0, found, np.zeros(2))
        return slots

    def _cold_start(self, x0: np.ndarray, goal: np.ndarray, par_p: np.ndarray) -> np.ndarray:
        """A feasible guess: the input pointing at the goal, clipped to the bounds, rolled out."""
        pb = self.problem
        w = pb.initial_guess(x0, np.zeros(NU))
        X = w[:(pb.N + 1) * NX].reshape(pb.N + 1, NX)
        U = w[(pb.N + 1) * NX:(pb.N + 1) * NX + pb.N * NU].reshape(pb.N, NU)
        F = self.F
        for k in range(pb.N):
            d = goal - X[k, :2]
            u = np.clip(d / max(np.linalg.norm(d), 1e-9) * 0.5, self.settings.input_min, self.settings.input_max)
            U[k] = u / pb.u_scale
            X[k + 1] = np.asarray(F(X[k], u, par_p)).ravel()
        return w

    # ---------------------------------------------------------------- step
    def plan(self, t: float, p_ne: np.ndarray, depth: float, par_p: np.ndarray, goal: np.ndarray):
        """Solve the OCP from [p_ne, t] with model parameters ``par_p`` and goal; the solution."""
        pb = self.problem
        x0 = np.array([p_ne[0], p_ne[1], t])
        obs, radii, active, half = self._obstacles(depth)
        par = pb.parameters(x0, np.array([goal[0], goal[1], 0.0]), np.zeros(NU), self.u_prev, par_p, obs, radii,
                            active, half_sizes=half)
        if self._w is None:
            w0 = self._cold_start(x0, goal, par_p)
        else:
            w0 = pb.shift(self._w, self.dt / self.settings.prediction_dt)
            w0[:NX] = x0
        return pb.solve(par, w0)

    def __call__(self, t, eta, nu):
        t0 = time.perf_counter()
        v_n = rotation_from_euler(*eta[3:]) @ np.asarray(nu[:3], float)
        p_ne = np.asarray(eta[:2], float)
        par_p = self._update_residual(t, eta[:3], v_n)
        goal = self._goal(p_ne)
        sol = self.plan(t, p_ne, float(eta[2]), par_p, goal)
        if sol.ok:
            self._w, u, status = sol.w, sol.u[0].copy(), "ok"
        else:  # the previous plan, one step on
            u = self._shifted_input()
            status = "fallback_shifted_plan"
        self.u_prev = u
        predicted = None
        if sol.ok:
            predicted = np.zeros((self.problem.N, 6))
            predicted[:, :2] = sol.x[1:, :2]
            predicted[:, 2] = eta[2]
        info = ControllerInfo(status=status, solve_time=time.perf_counter() - t0, cost=sol.cost,
                              predicted_eta=predicted,
                              extra={"solver_status": sol.status, "iterations": sol.iterations, "u": u,
                                     "goal_ne": goal, "residual_current_n": self.residual_n.copy(),
                                     "obstacle_slack_max": sol.obstacle_slack_max,
                                     "solver_messages": sol.messages})
        return Command(actuators=u), info

    def _shifted_input(self) -> np.ndarray:
        """The input the last good plan had for now (zero without one)."""
        if self._w is None:
            return np.zeros(NU)
        self._w = self.problem.shift(self._w, self.dt / self.settings.prediction_dt)
        return self.problem.unpack(self._w)[1][0].copy()


__all__ = ["PointMassMPC", "PointMassMPCSettings", "point_mass_rhs", "point_mass_rk4"]
