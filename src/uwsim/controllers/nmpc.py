"""Nonlinear MPC on CasADi: multiple shooting with RK4, one CasADi call per step.

:class:`NMPCProblem` is the optimal control problem over N intervals,

    min  sum_{k=1}^{N-1} |x_k - r|_Q^2 + |x_N - r|_P^2 + sum_k |u_k - u_ref|_R^2 + |u_k - u_{k-1}|_Rd^2
         + w2 |s|^2 + w1 1's + w2o |o|^2 + w1o 1'o              (+ w_T T in minimum-time mode)
    s.t. x_0 = x_meas,  x_{k+1} = F(x_k, u_k, p, h)  (RK4, h = dt, or T / N),
         u_min <= u_k <= u_max,  |u_k - u_{k-1}| <= du_max,
         lo - s <= x_k[i] <= hi + s                               (soft state bounds; optionally
                                                                   also at each interval's midpoint),
         d_j(p_k - c_jk) + o_jk >= r_j + m_jk                     (obstacles, soft),
         |p_N - goal|^2 <= tol^2 + o_goal,  T_min <= T <= T_max   (minimum time),
         |T - T_prev| <= dT_max,  + w_dT (T - T_prev)^2 in the cost  (minimum time: T's rate),

with the decision vector ``w = [x_0..x_N, u_0..u_{N-1}, s, o, (T / T_ref)]`` and every
per-step quantity (measured state, reference, input target, last input, model
parameters such as the current estimate, obstacle predictions c_jk at the
shooting nodes and their radii, goal) in one parameter vector, so a step is
one CasADi call. d_j is the distance to an axis-aligned rectangle of half sizes
b_j (a parameter; b_j = 0 for ships and round obstacles: the distance to the
centre), d_j(d) = |max(|d| - b_j, 0)|. The obstacle margin m_jk makes the
distance hold between the nodes too (:meth:`NMPCProblem.inter_node_margin`).
Solvers (``solver``):

* ``"ipopt"``: ``nlpsol`` IPOPT with the exact Hessian (the reference);
* ``"sqp"``: ``nlpsol`` sqpmethod with a QP solver (OSQP or qrqp) and a
  Gauss-Newton Hessian (the cost's own Hessian, constant: the constraint
  curvature is left out), a few iterations per step;
* ``"rti"``: the real-time iteration (Diehl et al., 2005): one Gauss-Newton QP
  per step (or ``sqp_iterations`` of them), linearized at the shifted previous
  solution by one CasADi function (constraints, their Jacobian, the cost
  gradient), solved by OSQP set up once and updated in place (``Ax``, q, l, u),
  full steps. One QP suffices for tracking; dodging moving ships (a nonconvex
  constraint whose side can flip) needs two or three;
* ``"rti_compiled"``: the same QPs from generated C, condensed onto the ``dense_qp`` solver
  (DAQP by default, after a guessed active set that often is the optimum)
  (:mod:`uwsim.controllers.nmpc_rti_compiled`);
* ``"fatrop"``: ``nlpsol`` FATROP (Vanroye et al., 2023), an interior point like IPOPT with
  the exact Hessian, whose linear algebra is a Riccati recursion over the stages. It needs the
  NLP posed stage-wise (:class:`StageLayout`): the same problem with the variables and rows
  permuted into stage order, and where the rate bound or Rd couple u_{k-1} and u_k, lifted
  copies v_k = u_{k-1} as extra states; CasADi's structure detection then finds the N + 1
  stages. Not for the minimum-time mode (its T is shared by all stages). No wall-time limit.

Minimum time is posed on a fixed number of nodes in normalized time tau = t / T (h = T / N),
with the decision T / T_ref (``T_scale``; T_ref = T_max makes it order one). The cost is linear in T, so a
Gauss-Newton Hessian (which holds only the cost's curvature) has none in T, and each QP would
throw T to a bound; the proximal term w_dT (T - T_prev)^2 about the warm start's T_prev gives T
curvature (it vanishes as the iterates settle) and dT_max bounds its change per step.

Warm start: the previous solution shifted one interval (minimum time: in normalized time,
:mod:`uwsim.controllers.time_grid`). :class:`NMPCController`
wraps the problem with the prediction model (:mod:`uwsim.dynamics.prediction`), the
reference source, the disturbance estimator, the obstacle predictions of
``ControlContext.ship_positions`` and the fallback (shifted plan, then PID).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Annotated, Literal, NamedTuple

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sp

from ..config import NonNegative, Positive, Vec
from ..errors import ConfigError
from ..dynamics.prediction import (
    NP,
    NX,
    BodyWrenchInput,
    InputMap,
    PredictionModel,
    state_from,
)
from .base import ControlContext, ControllerInfo
from .codegen import compile_function
from .estimator import DisturbanceEstimator
from .fallback import Fallback
from .static_obstacles import detour_waypoint, fill_slots, footprints_at_depth
from .time_grid import min_time_positions, resample_rows, shifted_rows
from .mpc_common import (
    LaggedOutputs,
    MPCSettings,
    actuator_lags,
    relative_velocity,
    ReferenceSource,
    blas_single_thread,
    captured_if,
    check_actuator_names,
    input_command,
    input_setup,
)
from .weights import dare_terminal_weight, setting_entries, state_weight


@dataclass
class NMPCSolution:
    ok: bool
    status: str
    u: np.ndarray  # (N, nu)
    x: np.ndarray  # (N + 1, nx)
    w: np.ndarray
    cost: float
    iterations: int
    solve_time: float
    T: float = math.nan
    slack_max: float = 0.0
    obstacle_slack_max: float = 0.0
    messages: str = ""  # what the solver printed (captured, uwsim.solver_output)


class _Rows(NamedTuple):
    """A block of constraint rows: the stage (node) it belongs to, whether it is a block of
    gap-closing dynamics x_{k+1} - F(x_k, u_k), its expression and bounds."""

    stage: int
    dynamics: bool
    expr: ca.SX
    lb: np.ndarray
    ub: np.ndarray


@dataclass
class StageLayout:
    """The NLP posed stage-wise for FATROP: z = [x_0, u_0, x~_1, u~_1, ..., x~_N, u~_N] with
    x~_k = [x_k, v_k] (v_k a lifted copy of the scaled u_{k-1}, only where the rate bound or Rd
    couple neighbouring inputs, k = 1..N-1) and u~_k = [u_k, s_k, o_k] (node k's soft-bound and
    obstacle slacks, the goal slack at N), the rows per stage: the dynamics of x~_{k+1} first,
    then the stage's own constraints (CasADi's structure detection wants each block of
    gap-closing rows before the path rows of the stage it leaves).

    Gathers: ``z = w[z_from_w]`` (copies take u_{k-1}'s entry), ``w = z[w_in_z]``,
    ``g = g_z[g_rows]`` (the rows in the existing layout's order; the lifted rows
    v_{k+1} - u_k are the others). ``nx``, ``nu``, ``ng``: the stage sizes as posed (N + 1 each);
    the detected ones (``solver.stats()``) are the same except at stage 0, where CasADi counts as
    many of its variables as states as x~_1 has (with the copies: all of x_0, u_0), a different
    split of the same variables.
    """

    z_from_w: np.ndarray
    w_in_z: np.ndarray
    g_rows: np.ndarray
    lbz: np.ndarray
    ubz: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    equality: list
    nx: list
    nu: list
    ng: list
    lifted: bool


#: FATROP's return flags (IpSolverReturnFlag), as stats()["fatrop"]["return_flag"]
FATROP_STATUS = {0: "Success", 1: "MaxIterExceeded", 2: "StopAtAcceptablePoint", 3: "LocalInfeasibility",
                 4: "LineSearchFailed", 5: "ErrorInStepComputation", 6: "Unknown"}


def _merged_options(defaults: dict, options: dict) -> dict:
    """CasADi solver options: the defaults updated by ``options`` (nested dicts merged one level)."""
    out = dict(defaults)
    for key, value in options.items():
        out[key] = {**out[key], **value} if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _mat(w, n):
    w = np.asarray(w, float)
    return np.diag(w) if w.ndim == 1 else w


class NMPCProblem:
    """The multiple-shooting OCP of the module docstring, for any discrete model.

    Args:
        F: CasADi Function ``(x, u, p) -> x_next`` (or ``(x, u, p, h)`` with ``min_time``).
        nx, nu, n_p, N: sizes and horizon.
        Q, R, P, Rd: weights (vectors = diagonals).
        u_min, u_max, du_max: input and per-step rate bounds (du_max None: none).
        soft: (state index, lo, hi) soft bounds; slack weights ``slack_l2``, ``slack_l1``.
        n_obs: obstacle slots (positions given per step); ``obstacle_l2``/``_l1`` their weights.
        position_index: indices of the horizontal position in x for obstacles and the goal.
        min_time: None, or dict(T_min, T_max, weight, and optionally T_ref (s, the decision is
            T / T_ref), rate_weight w_dT (per s^2), dT_max (s per step)): free final time, goal
            constraint.
        solver: "ipopt", "sqp", "rti" or "fatrop"; ``options`` merged into the solver's options.
        h: the node spacing (s) of a fixed-time ``F`` for the obstacles' inter-node margin
            (None: distances imposed at the nodes only); with ``min_time`` it is T / N.
        velocity_index: indices in x of the body-fixed linear velocity over ground (the margin's
            vehicle speed).
        node_parameters: the model parameters and the input target given per interval ((N, n_p)
            and (N, nu), e.g. a current forecast along the horizon and the inputs that hold the
            reference in it) instead of one vector for all.
        speed_bound: a bound (m/s) on the horizontal speed over ground for the margin, for a model
            whose state holds no velocity (None: |x[velocity_index]| at the node).
        F_mid: the discrete model over half an interval (the signature of ``F``; in minimum-time mode
            called with h / 2): the soft state bounds then hold at each interval's midpoint too, with
            the slack of the node that ends it (None: at the nodes only).
    """

    def __init__(self, F, nx, nu, n_p, N, Q, R, P, *, Rd=None, u_min=None, u_max=None, du_max=None,
                 soft=(), slack_l2=1e4, slack_l1=1e2, n_obs=0, obstacle_l2=1e4, obstacle_l1=1e3,
                 position_index=(0, 1), min_time=None, solver="ipopt", options=None, dt=None, h=None,
                 velocity_index=(6, 7, 8), speed_bound=None, node_parameters=False, F_mid=None):
        self.nx, self.nu, self.n_p, self.N = nx, nu, n_p, N
        self.Q, self.R, self.P = _mat(Q, nx), _mat(R, nu), _mat(P, nx)
        self.Rd = np.zeros((nu, nu)) if Rd is None else _mat(Rd, nu)
        self.u_min = np.full(nu, -np.inf) if u_min is None else np.asarray(u_min, float)
        self.u_max = np.full(nu, np.inf) if u_max is None else np.asarray(u_max, float)
        self.du_max = None if du_max is None else np.asarray(du_max, float) * np.ones(nu)
        self.soft = [(int(i), float(lo), float(hi)) for i, lo, hi in soft]
        self.ns, self.n_obs = len(self.soft), int(n_obs)
        self.min_time = min_time
        self.solver_name = solver
        self.position_index = tuple(position_index)
        self.velocity_index = tuple(velocity_index)
        self.speed_bound = speed_bound
        self.node_parameters = bool(node_parameters)
        if F_mid is not None and solver == "fatrop":
            # interval k's midpoint rows use node k + 1's slack, which lies in FATROP's next stage
            raise ConfigError("soft bounds at the interval midpoints couple neighbouring stages, which FATROP "
                              "cannot hold: use ipopt, sqp or rti with soft_bounds_midpoints", field="solver")
        self.F_mid = F_mid
        self.dt, self.h = dt, h
        bound = np.maximum(np.abs(self.u_min), np.abs(self.u_max))
        self.u_scale = np.where(np.isfinite(bound) & (bound > 0), bound, 1.0)
        options = dict(options or {})
        # a truncated SQP / RTI iterate is used although not yet feasible (that is the scheme), but
        # not once its shooting gaps show it diverging
        self.max_gap = float(options.pop("max_gap", 100.0))
        self._build(F, slack_l2, slack_l1, obstacle_l2, obstacle_l1, options)
        self._w = None
        self._shift_gathers = {}  # whole intervals shifted -> gather indices of w (:meth:`_shift_gather`)

    # --------------------------------------------------------------- layout
    @property
    def n_goal_slack(self):
        return 1 if self.min_time else 0

    def _split(self, w):
        nx, nu, N, ns, no = self.nx, self.nu, self.N, self.ns, self.n_obs
        i = 0
        X = w[i:i + (N + 1) * nx]; i += (N + 1) * nx
        U = w[i:i + N * nu]; i += N * nu
        S = w[i:i + N * ns]; i += N * ns
        O = w[i:i + N * no + self.n_goal_slack]; i += N * no + self.n_goal_slack
        T = w[i:i + (1 if self.min_time else 0)]  # T / T_ref
        return X, U, S, O, T

    @property
    def T_ref(self) -> float:
        """The final time's scale (s): the decision is T / T_ref (``min_time["T_ref"]``, default 1 s)."""
        return float(self.min_time.get("T_ref", 1.0))

    def final_time(self, w) -> float:
        """T (s) of a decision vector in minimum-time mode."""
        return float(w[-1]) * self.T_ref

    def _build(self, F, w2, w1, w2o, w1o, options):
        nx, nu, N, ns, no = self.nx, self.nu, self.N, self.ns, self.n_obs
        n_w = (N + 1) * nx + N * nu + N * ns + N * no + self.n_goal_slack + (1 if self.min_time else 0)
        w = ca.SX.sym("w", n_w)
        # parameters
        n_p = self.n_p * (N if self.node_parameters else 1)  # one p per interval, or one for all
        n_uref = nu * (N if self.node_parameters else 1)
        names = [("x0", nx), ("x_ref", nx), ("u_ref", n_uref), ("u_prev", nu), ("p", n_p),
                 ("obs", N * no * 2), ("obs_r", no), ("obs_on", no), ("obs_step", N * no), ("obs_half", no * 2),
                 ("goal", 2), ("goal_tol", 1), ("T_prev", 1)]
        self.p_slices, i = {}, 0
        for name, size in names:
            self.p_slices[name] = slice(i, i + size)
            i += size
        self.n_par = i
        par = ca.SX.sym("par", self.n_par)
        P_ = {k: par[s] for k, s in self.p_slices.items()}
        weights = (w2, w1, w2o, w1o)
        J, rows = self._formulate(F, w, P_, weights)
        g = ca.vertcat(*[r.expr for r in rows])
        self.lbg = np.concatenate([r.lb for r in rows])
        self.ubg = np.concatenate([r.ub for r in rows])
        self.n_g = g.shape[0]
        lbw = np.full(n_w, -np.inf)
        ubw = np.full(n_w, np.inf)
        iu = (N + 1) * nx
        lbw[iu:iu + N * nu] = np.tile(self.u_min / self.u_scale, N)
        ubw[iu:iu + N * nu] = np.tile(self.u_max / self.u_scale, N)
        lbw[iu + N * nu:iu + N * nu + N * ns + N * no + self.n_goal_slack] = 0.0
        if self.min_time:
            lbw[-1], ubw[-1] = self.min_time["T_min"] / self.T_ref, self.min_time["T_max"] / self.T_ref
        self.lbw, self.ubw = lbw, ubw
        self.n_w = n_w
        self._cost_fn = ca.Function("cost", [w, par], [J])
        nlp = {"x": w, "p": par, "f": J, "g": g}
        if self.solver_name == "rti":
            self._build_rti(w, par, J, g, options)
        elif self.solver_name == "rti_compiled":  # compiled sensitivities, condensed QP on dense_qp
            from .nmpc_rti_compiled import CompiledRTI
            self.rti_compiled = CompiledRTI(self, F, w, par, J, g, options)
        elif self.solver_name == "fatrop":
            self._build_fatrop(F, par, P_, weights, rows, options)
        else:
            self._build_nlpsol(nlp, w, par, J, options)

    def _formulate(self, F, w, P_, weights, u_before=None):
        """The cost and the constraint rows of the OCP on the decision vector ``w`` (a symbol, or
        the stage-wise vector's entries gathered into this layout).

        ``u_before[k]``: the input before u_k in the rate bound and the Rd cost (default: u_prev,
        then u_{k-1} itself; FATROP's stage-wise form passes lifted copies of u_{k-1}). Rows come
        in this layout's order: x_0 = x_meas, dynamics, rate bounds, soft bounds, obstacles, goal,
        each tagged with its stage (the node whose x_k, u_k it constrains; dynamics: k for
        x_{k+1} - F(x_k, u_k)).
        """
        w2, w1, w2o, w1o = weights
        nx, nu, N, ns, no = self.nx, self.nu, self.N, self.ns, self.n_obs
        Xf, Uf, Sf, Of, Tf = self._split(w)
        X = ca.reshape(Xf, nx, N + 1)
        Us = ca.reshape(Uf, nu, N)  # scaled inputs (about [-1, 1])
        U = ca.diag(ca.DM(self.u_scale)) @ Us
        S = ca.reshape(Sf, ns, N) if ns else None
        O = ca.reshape(Of[:N * no], no, N) if no else None
        T = Tf[0] * self.T_ref if self.min_time else None
        h = T / N if self.min_time else None
        if u_before is None:
            u_before = [P_["u_prev"]] + [U[:, k - 1] for k in range(1, N)]
        Q, R, P, Rd = (ca.DM(m) for m in (self.Q, self.R, self.P, self.Rd))
        r, u_ref = P_["x_ref"], P_["u_ref"]
        J = 0
        for k in range(1, N):
            e = X[:, k] - r
            J += ca.bilin(Q, e, e)
        e = X[:, N] - r
        J += ca.bilin(P, e, e)
        for k in range(N):
            du = U[:, k] - u_before[k]
            u_ref_k = u_ref[k * nu:(k + 1) * nu] if self.node_parameters else u_ref
            J += ca.bilin(R, U[:, k] - u_ref_k, U[:, k] - u_ref_k) + ca.bilin(Rd, du, du)
        if ns:
            J += w2 * ca.sumsqr(Sf) + w1 * ca.sum1(Sf)
        if no:
            J += w2o * ca.sumsqr(Of[:N * no]) + w1o * ca.sum1(Of[:N * no])
        if self.min_time:  # the goal's slack: its own weights (default: the obstacles')
            o_goal = Of[N * no]
            J += self.min_time.get("goal_l2", w2o) * o_goal ** 2 + self.min_time.get("goal_l1", w1o) * o_goal
        if self.min_time:
            J += self.min_time["weight"] * T + self.min_time.get("rate_weight", 0.0) * (T - P_["T_prev"]) ** 2
        rows = []

        def add(stage, expr, lb, ub, dynamics=False):
            n = expr.shape[0]
            rows.append(_Rows(stage, dynamics, expr, np.broadcast_to(np.asarray(lb, float), (n,)).copy(),
                              np.broadcast_to(np.asarray(ub, float), (n,)).copy()))

        add(0, X[:, 0] - P_["x0"], 0.0, 0.0)
        for k in range(N):
            pk = P_["p"][k * self.n_p:(k + 1) * self.n_p] if self.node_parameters else P_["p"]
            xn = F(X[:, k], U[:, k], pk, h) if self.min_time else F(X[:, k], U[:, k], pk)
            add(k, X[:, k + 1] - xn, 0.0, 0.0, dynamics=True)
        if self.du_max is not None:
            for k in range(N):
                du = U[:, k] - u_before[k]
                add(k, du / ca.DM(self.u_scale), -self.du_max / self.u_scale, self.du_max / self.u_scale)

        def soft_rows(stage, x, s):
            for j, (i, lo, hi) in enumerate(self.soft):
                add(stage, x[i] + s[j], lo, math.inf)
                add(stage, x[i] - s[j], -math.inf, hi)

        for k in range(1, N + 1 if ns else 1):
            soft_rows(k, X[:, k], S[:, k - 1])
        if self.F_mid is not None and ns:  # and at each interval's midpoint, with node k + 1's slack
            for k in range(N):
                pk = P_["p"][k * self.n_p:(k + 1) * self.n_p] if self.node_parameters else P_["p"]
                xm = self.F_mid(X[:, k], U[:, k], pk, h / 2) if self.min_time else self.F_mid(X[:, k], U[:, k], pk)
                soft_rows(k, xm, S[:, k])
        pi = list(self.position_index)
        obs = ca.reshape(P_["obs"], 2, N * no) if no else None
        half = ca.reshape(P_["obs_half"], 2, no) if no else None
        # distances (not squared) keep the constraint Jacobians of order one; obs_on = 0 switches a
        # slot off (no ship, or out of range) so its row is just o >= 0
        for k in range(1, N + 1):
            for j in range(no):
                c = obs[:, (k - 1) * no + j]
                d = ca.fmax(ca.fabs(X[pi, k] - c) - half[:, j], 0.0)  # = X - c for b_j = 0 (outside)
                dist = ca.sqrt(ca.dot(d, d) + 1e-4)
                margin = self.inter_node_margin(X[:, k], P_["obs_step"][(k - 1) * no + j], h)
                add(k, P_["obs_on"][j] * (dist - P_["obs_r"][j] - margin) + O[j, k - 1], 0.0, math.inf)
        if self.min_time:
            d = X[pi, N] - P_["goal"]
            add(N, ca.sqrt(ca.dot(d, d) + 1e-4) - Of[-1] - P_["goal_tol"], -math.inf, 0.0)
            dT = self.min_time.get("dT_max")
            if dT is not None:
                add(N, T - P_["T_prev"], -dT, dT)
        return J, rows

    def inter_node_margin(self, x_k, ship_step, h=None):
        """m_jk: how much closer than at node k the vehicle and ship j can come within half a node
        spacing of it, so that d_j(p - c_j) >= r_j + m_jk at the nodes keeps d_j(p - c_j) >= r_j at
        every time in between.

        Every time between two nodes lies within h/2 of one of them, and the distance d_j(p - c) (to
        a point, or to a rectangle: the distance to a convex set is 1-Lipschitz) changes no faster
        than the relative speed |p' - c'| <= |p'| + |c'| (triangle inequality). |p'|, the
        horizontal speed, is at most |v_b| (the body-fixed linear velocity over ground: R_nb is a
        rotation), taken at node k, or ``speed_bound`` where the model gives one; |c'| h/2 is half
        the ship's travel between its predicted positions at the neighbouring nodes (``ship_step``,
        a parameter; 0 for a static obstacle). Hence
        m_jk = |v_b,k| h/2 + ship_step. What this leaves out is second order: the speed's change
        over h/2 moves the vehicle a_max h^2/8 (ODIN braking from top speed: 100 N of thrust and
        100 N of drag on each horizontal axis over 140 kg mass and 70 kg added mass, 1.35 m/s^2:
        15 mm at h = 0.3 s). Zero without a node spacing (``h`` None and not in
        minimum-time mode): the distance is imposed at the nodes only.
        """
        if h is None:
            h = self.h
        if h is None:
            return 0.0
        if self.speed_bound is not None:
            return 0.5 * h * self.speed_bound + ship_step
        v = x_k[list(self.velocity_index)]
        return 0.5 * h * ca.sqrt(ca.dot(v, v) + 1e-8) + ship_step

    def _stage_layout(self, lifted):
        """The stage-wise order of the variables (see :class:`StageLayout`), as index gathers."""
        nx, nu, N, ns, no = self.nx, self.nu, self.N, self.ns, self.n_obs
        iU0, iS0 = (N + 1) * nx, (N + 1) * nx + N * nu
        iO0 = iS0 + N * ns
        z_from_w, copy, nxs, nus = [], [], [], []
        for k in range(N + 1):
            blocks = [(np.arange(k * nx, (k + 1) * nx), False)]
            if lifted and 1 <= k <= N - 1:
                blocks.append((iU0 + (k - 1) * nu + np.arange(nu), True))  # v_k: a copy of u_{k-1}
            n_state = sum(len(b) for b, _ in blocks)
            if k < N:
                blocks.append((iU0 + k * nu + np.arange(nu), False))
            if k >= 1:
                blocks.append((iS0 + (k - 1) * ns + np.arange(ns), False))
                blocks.append((iO0 + (k - 1) * no + np.arange(no), False))
            if k == N and self.n_goal_slack:
                blocks.append((np.array([iO0 + N * no]), False))
            for b, c in blocks:
                z_from_w.extend(b.tolist())
                copy.extend([c] * len(b))
            nxs.append(n_state)
            nus.append(sum(len(b) for b, _ in blocks) - n_state)
        z_from_w, copy = np.array(z_from_w, dtype=np.int64), np.array(copy, bool)
        w_in_z = np.full(self.n_w, -1, dtype=np.int64)
        w_in_z[z_from_w[~copy]] = np.nonzero(~copy)[0]
        assert np.all(w_in_z >= 0) and np.sum(~copy) == self.n_w  # a permutation of w, plus the copies
        return z_from_w, copy, w_in_z, nxs, nus

    def _couples_inputs(self) -> bool:
        """Whether the rate bound or the Rd cost tie u_k to u_{k-1} (then FATROP's layout lifts
        copies v_k = u_{k-1} into the states)."""
        return self.du_max is not None or bool(np.any(self.Rd != 0.0))

    def _build_fatrop(self, F, par, P_, weights, rows_w, options):
        """FATROP on the same OCP, posed stage-wise (a permutation of w and of the rows, plus
        lifted copies of the previous input where neighbouring inputs are coupled)."""
        if self.min_time:
            # T is one variable shared by every stage: FATROP's stages cannot hold it
            raise ConfigError("solver 'fatrop' cannot solve the minimum-time problem (its final time T "
                              "couples all stages); use ipopt, sqp or rti", field="mode")
        nu, N = self.nu, self.N
        lifted = self._couples_inputs()
        z_from_w, copy, w_in_z, nxs, nus = self._stage_layout(lifted)
        z = ca.SX.sym("z", len(z_from_w))
        w_of_z = z[w_in_z.tolist()]
        pos = np.nonzero(copy)[0].reshape(-1, nu) if lifted else None  # row k - 1: v_k's positions
        D = ca.diag(ca.DM(self.u_scale))
        V = {k: z[pos[k - 1].tolist()] for k in range(1, N)} if lifted else {}
        u_before = [P_["u_prev"]] + [D @ V[k] for k in range(1, N)] if lifted else None
        J, rows = self._formulate(F, w_of_z, P_, weights, u_before)
        assert [r.expr.shape[0] for r in rows] == [r.expr.shape[0] for r in rows_w]
        n_default = len(rows)
        if lifted:  # v_{k+1} = u_k (scaled), gap-closing rows of stage k after x_{k+1}'s
            iU = (N + 1) * self.nx + np.arange(N * nu).reshape(N, nu)  # u_k's entries of w
            rows += [_Rows(k, True, V[k + 1] - z[w_in_z[iU[k]].tolist()], np.zeros(nu), np.zeros(nu))
                     for k in range(N - 1)]
        order = sorted(range(len(rows)), key=lambda b: (rows[b].stage, not rows[b].dynamics, b))
        start = np.cumsum([0] + [r.expr.shape[0] for r in rows])
        g_rows = np.zeros(self.n_g, dtype=np.int64)
        at = 0
        for b in order:
            n = rows[b].expr.shape[0]
            if b < n_default:
                g_rows[start[b]:start[b] + n] = at + np.arange(n)
            at += n
        g = ca.vertcat(*[rows[b].expr for b in order])
        lbg = np.concatenate([rows[b].lb for b in order])
        ubg = np.concatenate([rows[b].ub for b in order])
        dyn = np.concatenate([np.full(rows[b].expr.shape[0], rows[b].dynamics) for b in order])
        ngs = [int(sum(r.expr.shape[0] for r in rows if r.stage == k and not r.dynamics)) for k in range(N + 1)]
        lbz, ubz = self.lbw[z_from_w], self.ubw[z_from_w]
        lbz[copy], ubz[copy] = -np.inf, np.inf  # the copies are tied by their equality rows
        self.layout = StageLayout(z_from_w, w_in_z, g_rows, lbz, ubz, lbg, ubg,
                                  [bool(e) for e in (dyn | (lbg == ubg))], nxs, nus, ngs, lifted)
        opts = {"expand": True, "print_time": False, "show_eval_warnings": False, "error_on_fail": False,
                "structure_detection": "auto", "equality": self.layout.equality,
                "fatrop": {"print_level": 0, "max_iter": 100, "tolerance": 1e-6, "tol_acceptable": 1e-4}}
        opts = _merged_options(opts, options)
        self.nlp_options = opts
        self.solver = ca.nlpsol("nmpc", "fatrop", {"x": z, "p": par, "f": J, "g": g}, opts)
        self._check_stage_structure()

    def _check_stage_structure(self):
        """The Lagrangian's Hessian (FATROP's own, as CasADi built it) must be block diagonal in
        the stages: CasADi hands FATROP only those blocks, dropping entries outside them without
        a word (the Jacobian's structure it checks itself). The gradients stay exact, so FATROP
        still converges to the optimum, but as an inexact Newton method: an un-lifted Rd cost on
        the linear ODIN model of tests/test_nmpc.py took ~500 iterations at N = 5 and hit 1000
        at N = 20, against 1 with the lifted copies."""
        L = self.layout
        stage = np.repeat(np.arange(self.N + 1), np.add(L.nx, L.nu))
        rows, cols = (np.asarray(a) for a in self.solver.get_function("nlp_hess_l").sparsity_out(1).get_triplet())
        bad = stage[rows] != stage[cols]
        if np.any(bad):
            i, j = int(rows[bad][0]), int(cols[bad][0])
            raise ConfigError(f"the OCP couples stages {stage[i]} and {stage[j]} in its Hessian (variables {i}, "
                              f"{j} of the stage-wise layout): FATROP cannot solve it", field="solver")

    def _build_nlpsol(self, nlp, w, par, J, options):
        if self.solver_name == "ipopt":
            opts = {"expand": True, "print_time": False, "show_eval_warnings": False, "error_on_fail": False,
                    "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 100, "tol": 1e-6,
                              "acceptable_tol": 1e-4, "mu_strategy": "adaptive"}}
            plugin = "ipopt"
        elif self.solver_name == "sqp":
            lam_f = ca.SX.sym("lam_f")
            lam_g = ca.SX.sym("lam_g", self.n_g)
            H = ca.hessian(J, w)[0] * lam_f  # Gauss-Newton: the cost's Hessian only
            hess = ca.Function("hess_lag", [w, par, lam_f, lam_g], [H],
                               ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
            qpsol = options.pop("qpsol", "osqp")
            qp_opts = {"error_on_fail": False, "verbose": False, "print_time": False}
            if qpsol == "osqp":
                qp_opts["osqp"] = {"verbose": False, "eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": False,
                                   "max_iter": 4000}
                qp_opts["warm_start_primal"] = True
            elif qpsol == "qrqp":
                qp_opts.update({"print_iter": False, "print_header": False, "print_info": False})
            opts = {"expand": True, "print_time": False, "show_eval_warnings": False, "error_on_fail": False, "qpsol": qpsol,
                    "qpsol_options": qp_opts, "hess_lag": hess, "max_iter": 1,
                    "print_header": False, "print_iteration": False, "print_status": False,
                    "tol_pr": 1e-6, "tol_du": 1e-6}
            plugin = "sqpmethod"
        else:
            raise ConfigError(f"unknown solver {self.solver_name!r}; expected ipopt, sqp, rti or fatrop",
                              field="solver")
        opts = _merged_options(opts, options)
        self.nlp_options = opts
        self.solver = ca.nlpsol("nmpc", plugin, nlp, opts)

    def _build_rti(self, w, par, J, g, options):
        """The real-time iteration's QP data as one compiled function, and OSQP set up once."""
        Jg = ca.jacobian(g, w)
        grad = ca.gradient(J, w)
        H = ca.hessian(J, w)[0]
        if ca.depends_on(H, ca.vertcat(w, par)):
            raise ConfigError("the RTI needs a cost with a constant Hessian (quadratic)", field="solver")
        Hn = sp.csc_matrix(ca.DM(H).sparse())  # CasADi's CCS pattern is CSC
        # SX; the Jacobian goes out as its vector of nonzeros (CCS order), no sparse conversion
        self._qp_data = ca.Function("rti_data", [w, par], [g, Jg.nz[:], grad], ["w", "p"], ["g", "J_nz", "grad"])
        Jsp = Jg.sparsity()
        colind, row = np.array(Jsp.colind()), np.array(Jsp.row())
        nnzJ = len(row)
        Jcsc = sp.csc_matrix((np.arange(1, nnzJ + 1, dtype=float), row, colind), shape=(self.n_g, self.n_w))
        A = sp.vstack([Jcsc, sp.eye(self.n_w, format="csc") * -1.0]).tocsc()
        A.sort_indices()
        code = A.data.copy()
        self._J_pos = np.zeros(nnzJ, dtype=np.int64)
        mask = code > 0
        self._J_pos[(code[mask] - 1).astype(np.int64)] = np.nonzero(mask)[0]
        self._Ax = np.where(code > 0, 0.0, 1.0)  # identity rows: +1 (the -1 was a marker)
        self._Ax[self._J_pos] = 0.0
        self._A_shape = A.shape
        P = sp.triu(Hn, format="csc")
        P.sort_indices()
        self.osqp = osqp.OSQP()
        l = np.full(A.shape[0], -1e30)
        u = np.full(A.shape[0], 1e30)
        A = sp.csc_matrix((self._Ax.copy(), A.indices, A.indptr), shape=A.shape)
        settings = dict(verbose=False, eps_abs=1e-5, eps_rel=1e-5, polishing=False, max_iter=1000,
                        warm_starting=True, check_termination=10)
        settings.update(options.get("osqp", {}))
        self.rti_iterations = int(options.get("iterations", 1))
        self.osqp.setup(P, np.zeros(self.n_w), A, l, u, **settings)
        self.solver = None

    # ------------------------------------------------------------- helpers
    def parameters(self, x0, x_ref, u_ref, u_prev, p, obstacles=None, radii=None, active=None,
                   goal=(0.0, 0.0), goal_tol=1.0, ship_steps=None, half_sizes=None, T_prev=0.0) -> np.ndarray:
        """Pack one step's parameters. obstacles: (N, n_obs, 2) NED [north, east] at the nodes
        k = 1..N; radii (n_obs) the distances to keep; active (n_obs) 1/0 (default: all given);
        ship_steps (N, n_obs): each ship's travel over half a node spacing around node k, for
        :meth:`inter_node_margin` (default 0: ships standing still); half_sizes (n_obs, 2) the
        rectangles' half sizes b_j (default 0: round obstacles); T_prev (s) the warm start's final
        time (minimum time: the centre of T's proximal term and rate bound)."""
        par = np.zeros(self.n_par)
        ps = self.p_slices
        par[ps["x0"]], par[ps["x_ref"]] = x0, x_ref
        par[ps["u_ref"]] = np.broadcast_to(u_ref, (self.N, self.nu)).reshape(-1) if self.node_parameters else u_ref
        par[ps["u_prev"]] = u_prev
        par[ps["p"]] = np.broadcast_to(p, (self.N, self.n_p)).reshape(-1) if self.node_parameters else p
        if self.n_obs and obstacles is not None:
            obs = np.asarray(obstacles, float)
            par[ps["obs"]] = obs.reshape(-1)
            par[ps["obs_r"]] = 0.0 if radii is None else radii
            par[ps["obs_on"]] = 1.0 if active is None else active
            par[ps["obs_step"]] = 0.0 if ship_steps is None else np.asarray(ship_steps, float).reshape(-1)
            par[ps["obs_half"]] = 0.0 if half_sizes is None else np.asarray(half_sizes, float).reshape(-1)
        par[ps["goal"]] = goal
        par[ps["goal_tol"]] = goal_tol
        par[ps["T_prev"]] = T_prev
        return par

    def initial_guess(self, x0, u0, T=None) -> np.ndarray:
        w = np.zeros(self.n_w)
        X, U, _, _, Tv = self._split(w)
        X[:] = np.tile(x0, self.N + 1)
        U[:] = np.tile(np.asarray(u0, float) / self.u_scale, self.N)
        if self.min_time:
            Tv[:] = (T if T is not None else self.min_time["T_max"]) / self.T_ref
        return w

    def shift(self, w: np.ndarray, fraction: float = 1.0) -> np.ndarray:
        """The solution moved forward by ``fraction`` of an interval (the control period over
        the node spacing): nodes and inputs linearly interpolated, the last ones held (a whole
        ``fraction``: one cached gather, :meth:`_shift_gather`). In
        minimum-time mode (with ``dt``) the shift is in normalized time instead: T becomes
        T - dt (within its bounds) and node k the old plan at dt + k (T - dt) / N
        (:func:`uwsim.controllers.time_grid.min_time_positions`)."""
        N = self.N
        timed = self.min_time and self.dt is not None
        if not timed and float(fraction).is_integer():  # whole intervals (control period = node spacing)
            return w[self._shift_gather(int(fraction))]
        w = w.copy()
        *_, T = self._split(w)  # (a view: the time block is set in place)
        if timed:
            T_old = float(np.clip(T[0], self.lbw[-1], self.ubw[-1])) * self.T_ref
            node_pos = min_time_positions(T_old, self.dt, np.arange(N + 1), N)
            T[:] = np.clip(T_old - self.dt, self.min_time["T_min"], self.min_time["T_max"]) / self.T_ref
        else:
            node_pos = np.arange(N + 1) + fraction
        for block, n, size in self._node_blocks(w):
            block.reshape(n, size)[:] = resample_rows(block.reshape(n, size), node_pos[:n])
        return w

    def _node_blocks(self, w):
        """(view, rows, row size) of w's per-node blocks: states, inputs, slacks, obstacle slacks
        (the non-empty ones)."""
        X, U, S, O, _ = self._split(w)
        N = self.N
        blocks = ((X, N + 1, self.nx), (U, N, self.nu), (S, N, self.ns), (O[:N * self.n_obs], N, self.n_obs))
        return [b for b in blocks if b[2]]

    def _shift_gather(self, steps: int) -> np.ndarray:
        """Indices into w giving the plan moved ``steps`` whole intervals on (the per-node blocks'
        rows moved up, the last held; the rest in place): :meth:`shift` at a whole ``fraction``
        as one copy, the same values as the interpolation's (cached)."""
        gather = self._shift_gathers.get(steps)
        if gather is None:
            gather = np.arange(self.n_w)
            for block, n, size in self._node_blocks(gather):
                block.reshape(n, size)[:] = shifted_rows(block.reshape(n, size), steps)
            self._shift_gathers[steps] = gather
        return gather

    def retimed(self, X: np.ndarray, U: np.ndarray, positions: np.ndarray, T: float | None = None) -> np.ndarray:
        """A warm start for this problem from another grid's states X (n + 1, nx) and inputs U
        (n, nu, unscaled) sampled at fractional node ``positions`` (N + 1) of that grid; slacks zero
        but the goal's (minimum time: the distance of the last node beyond the goal tolerance is
        left to the solver), T (s) the final time in minimum-time mode."""
        w = self.initial_guess(X[0], U[0], T)
        Xw, Uw, _, _, _ = self._split(w)
        Xw[:] = resample_rows(X, positions).reshape(-1)
        Uw[:] = (resample_rows(U, positions[:self.N]) / self.u_scale).reshape(-1)
        return w

    def unpack(self, w):
        X, U, S, O, T = self._split(w)
        return (X.reshape(self.N + 1, self.nx), U.reshape(self.N, self.nu) * self.u_scale,
                float(T[0]) * self.T_ref if self.min_time else math.nan,
                float(S.max()) if S.size else 0.0, float(O.max()) if O.size else 0.0)

    # --------------------------------------------------------------- solve
    def solve(self, par: np.ndarray, w0: np.ndarray) -> NMPCSolution:
        t0 = time.perf_counter()
        try:
            with captured_if(self._prints) as printed:
                w, status, ok, iters = self._solve(par, w0)
        except RuntimeError as exc:  # CasADi raises on NaN/inf inside a solver: a failed step, not a crash
            w, status, ok, iters = w0, f"solver error: {str(exc).splitlines()[0][:120]}", False, 0
        elapsed = time.perf_counter() - t0
        if ok:
            self._w = w
            X, U, T, smax, omax = self.unpack(w)
            # the compiled RTI evaluates the cost in its own C call
            cost = self.rti_compiled.cost if self.solver_name == "rti_compiled" else float(self._cost_fn(w, par))
        else:
            X, U = np.full((self.N + 1, self.nx), np.nan), np.full((self.N, self.nu), np.nan)
            T, smax, omax, cost = math.nan, math.nan, math.nan, math.nan
        return NMPCSolution(ok, status, U, X, w, cost, iters, elapsed, T, smax, omax, printed.text)

    @property
    def _prints(self) -> bool:
        """Whether the solve may print (its output captured): all but the compiled RTI on
        generated C (its C functions and DAQP print nothing)."""
        return not (self.solver_name == "rti_compiled" and self.rti_compiled.path == "compiled")

    def _violation(self, g) -> float:
        """The largest violation of the constraints (all rows)."""
        return max(float(np.max(self.lbg - g, initial=0.0)), float(np.max(g - self.ubg, initial=0.0)))

    def _gap(self, g) -> float:
        """The largest multiple-shooting gap |x_{k+1} - F(x_k, u_k)| (m, rad, m/s, rad/s mixed)."""
        n = (self.N + 1) * self.nx
        return float(np.max(np.abs(g[self.nx:n]), initial=0.0))

    def _solve(self, par, w0):
        """(w, status, ok, iterations) of one step of the chosen solver."""
        if self.solver_name == "rti":
            w, iters = w0, 0
            for _ in range(self.rti_iterations):
                w, status, ok, it = self._rti_step(par, w)
                iters += it
                if not ok:
                    break
            return w, status, ok, iters
        if self.solver_name == "fatrop":
            return self._solve_fatrop(par, w0)
        if self.solver_name == "rti_compiled":
            return self.rti_compiled.solve(par, w0)
        res = self.solver(x0=w0, p=par, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        stats = self.solver.stats()
        status = str(stats.get("return_status", "unknown"))
        w = np.asarray(res["x"]).ravel()
        iters = int(stats.get("iter_count", 0))
        gv = np.asarray(res["g"]).ravel()
        finite = bool(np.all(np.isfinite(w)) and np.all(np.isfinite(gv)))
        if self.solver_name == "sqp":
            # a fixed number of Gauss-Newton iterations is the scheme, not a failure, as long as
            # the plan (nearly) satisfies its dynamics: a diverging iterate does not
            ok = status in ("Solve_Succeeded", "Maximum_Iterations_Exceeded", "Solved_To_Acceptable_Level")
            ok = ok and finite and self._gap(gv) < self.max_gap
            if not ok and status == "Maximum_Iterations_Exceeded" and finite:
                status = f"diverging iterate (gap {self._gap(gv):.2g})"
            # qrqp's steps can leave the variable bounds (T above T_max, or below zero); the
            # variables are scaled to order one, so 1e-3 is a violation, not round-off
            outside = float(np.max(np.r_[self.lbw - w, w - self.ubw], initial=0.0)) if finite else 0.0
            if ok and outside > 1e-3:
                ok, status = False, f"iterate outside its bounds by {outside:.2g}"
        else:
            ok = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
            if status == "Maximum_Iterations_Exceeded":
                # an interior-point iterate that meets every constraint is a usable plan
                ok = finite and self._violation(gv) < 1e-6
            ok = ok and finite
        return w, status, ok, iters

    def _solve_fatrop(self, par, w0):
        """FATROP on the stage-wise layout: w0 gathered into it, the solution gathered back."""
        L = self.layout
        res = self.solver(x0=w0[L.z_from_w], p=par, lbx=L.lbz, ubx=L.ubz, lbg=L.lbg, ubg=L.ubg)
        stats = self.solver.stats()
        z = np.asarray(res["x"]).ravel()
        gz = np.asarray(res["g"]).ravel()
        w = z[L.w_in_z]
        flag = int(stats.get("fatrop", {}).get("return_flag", -1))
        status = "exception" if stats.get("return_status") == -1 else FATROP_STATUS.get(flag, f"return flag {flag}")
        finite = bool(np.all(np.isfinite(z)) and np.all(np.isfinite(gz)))
        violation = max(float(np.max(L.lbg - gz, initial=0.0)), float(np.max(gz - L.ubg, initial=0.0)))
        ok = status in ("Success", "StopAtAcceptablePoint")
        if status == "MaxIterExceeded":
            ok = violation < 1e-6  # as for IPOPT: an iterate that meets every constraint is a usable plan
        return w, status, ok and finite, int(stats.get("iter_count", 0))

    def _rti_step(self, par, w_bar):
        g, Jv, grad = self._qp_data(w_bar, par)
        g = np.asarray(g).ravel()
        if not np.all(np.isfinite(g)) or self._gap(g) > self.max_gap:
            # the warm start has drifted off (its dynamics gaps are huge): give up this step;
            # the controller then starts cold
            return w_bar, "diverged warm start", False, 0
        self._Ax[self._J_pos] = np.asarray(Jv).ravel()
        grad = np.asarray(grad).ravel()
        l = np.concatenate([self.lbg - g, self.lbw - w_bar])
        u = np.concatenate([self.ubg - g, self.ubw - w_bar])
        self.osqp.update(q=grad, l=np.maximum(l, -1e30), u=np.minimum(u, 1e30), Ax=self._Ax)
        res = self.osqp.solve(raise_error=False)
        status = str(res.info.status)
        ok = status in ("solved", "solved inaccurate") and res.x is not None and np.all(np.isfinite(res.x))
        w = w_bar + np.asarray(res.x) if ok else w_bar
        return w, status, ok, int(res.info.iter)


# ================================================================ controller
@dataclass(frozen=True)
class ObstacleSettings:
    """Moving ships and the scenario's static obstacles as soft obstacles: the horizontal
    distance to each predicted ship centre must stay above ``radius`` + ``clearance`` (m), that to
    a static obstacle's footprint above ``clearance`` + the vehicle's radius; at most
    ``max_obstacles`` slots (0: none), ships first. ``detour`` (pose references): while a static
    obstacle blocks the straight line to the reference position, the reference is moved to a
    corner of its keep rectangle widened by ``detour_margin`` (m), the first on the shortest way
    round (:func:`uwsim.controllers.static_obstacles.detour_waypoint`)."""

    max_obstacles: Annotated[int, NonNegative()] = 0
    radius: Annotated[float, NonNegative()] = 5.0
    clearance: Annotated[float, NonNegative()] = 2.0
    weight: Annotated[float, Positive()] = 1e5
    weight_l1: Annotated[float, Positive()] = 1e4
    activation_range: Annotated[float, Positive()] = 100.0
    detour: bool = False
    detour_margin: Annotated[float, NonNegative()] = 0.5


@dataclass(frozen=True)
class MinTimeSettings:
    """Go-to-goal in minimum time: free final time T in [T_min, T_max] (s), cost weight on T,
    goal tolerance (m, horizontal); the goal is ``goal`` (NED north, east), else each target in
    turn (with ``follow_targets``: the next once the vehicle is within a target's tolerance),
    else the last target. Within ``hold_radius`` (m) of the last goal the controller switches to
    holding it (at rest: the reference's velocities are zero).
    ``weight`` (cost per second) must dominate the stage costs of a full-thrust plan
    (e.g. ODIN: R = 1e-3 at 100 N on three axes over 20 nodes is ~600), or the
    optimum trades time for thrust and is slower than plain tracking.

    The terminal goal constraint is soft: while the goal is farther than the horizon can
    reach, T sits at T_max and the slack's penalty pulls the vehicle towards the goal; once
    it is within reach, T shrinks. Keep T_max / (N rk4_substeps) well inside RK4's
    stability limit for the vehicle's fastest mode (ODIN's roll: 3.5 rad/s, so < 0.8 s).

    Robustness of the Gauss-Newton solvers ("sqp", "rti"): ``rate_weight`` w_dT (per s^2) gives T
    curvature in the QP (the module docstring), ``dT_max`` (s) bounds T's change per control
    step, and ``T_scale`` (s) scales the decision T / T_scale (T_max: order one; the default 1 s
    leaves T in seconds, as the ODIN settings were tuned). ``reach`` (m): while the goal is farther than this, the controller tracks the reference
    (the course to the goal) on the fixed-spacing problem, and the minimum-time problem starts from
    that tracking plan retimed (a feasible guess whose final node is near the goal once
    ``reach`` is about the tracking horizon's length, cruise speed x N x prediction_dt); None:
    minimum time throughout. ``goal_weight`` (per m^2) and ``goal_weight_l1`` (per m): the goal
    slack's weights (None: the obstacles'); keep them below the soft state bounds' (else the plan
    buys a closer last node with the bounded states: the LAUV rolled to 54 deg to turn faster)
    and the l1 one above what time is worth, ``weight`` / top speed."""

    T_min: Annotated[float, Positive()] = 0.5
    T_max: Annotated[float, Positive()] = 6.0
    weight: Annotated[float, Positive()] = 1000.0
    rk4_substeps: Annotated[int, Positive()] = 2
    goal: Annotated[tuple, Vec(2)] | None = None
    goal_tolerance: Annotated[float, Positive()] = 0.5
    hold_radius: Annotated[float, Positive()] = 1.0
    rate_weight: Annotated[float, NonNegative()] = 0.0
    T_scale: Annotated[float, Positive()] = 1.0
    dT_max: Annotated[float, Positive()] | None = None
    reach: Annotated[float, Positive()] | None = None
    goal_weight: Annotated[float, Positive()] | None = None
    goal_weight_l1: Annotated[float, Positive()] | None = None

    def __post_init__(self):
        if self.T_min > self.T_max:
            raise ConfigError(f"T_min = {self.T_min} s exceeds T_max = {self.T_max} s", field="T_min")


@dataclass(frozen=True)
class NMPCSettings(MPCSettings):
    """Nonlinear MPC (see the module docstring); the fields shared with the linear MPC are
    :class:`uwsim.controllers.mpc_common.MPCSettings`'s.

    ``prediction_dt`` (s): spacing of the shooting nodes, default the control period; a
    longer spacing sees further with the same N (moving ships need a horizon of several
    seconds to be dodged in time); the warm start then moves by a fraction of a node.

    ``soft_bounds_midpoints``: impose the soft state bounds at each shooting interval's midpoint as
    well as at the nodes (one more half-interval RK4 per interval). Between nodes h apart a fast mode
    can overshoot a bound that every node meets (ODIN's roll, 3.5 rad/s, at h = 0.6 s); sampled
    every h/2, the excess left between samples is at most max|x''| (h/4)^2 / 2 (at a peak x' = 0).

    ``forecast``: put the scenario's known current (``ControlContext.current_forecast``) into the
    model along the horizon, each interval's at its time and its warm-start position, and let
    the estimator estimate only the residual the forecast leaves (held over the horizon).

    ``inputs``: "wrench" (the body wrench, 6) or "actuators" (the vehicle's thrusters and
    fins from its actuators.toml: thrusts in N, fin angles in rad; the MPC allocates them and
    returns actuator commands, a rotor's speed for its thrust). With actuators the input
    bounds and rate limits are the actuators' (fin angles within min(angle_limit,
    stall_angle)); ``input_min`` / ``input_max`` / ``input_rate_max`` may tighten them.
    Empty bounds for wrench inputs: +-20 each. ``actuator_dynamics`` (actuator inputs only):
    "states" models the actuators' first-order lags (fin servos, rotors) as states, the inputs
    being their commands, their outputs measured through ``ControlContext.actuator_outputs``
    (else predicted from the commands); "none" takes the inputs as applied at once. The rate
    limits bound the commands' change per step.
    """

    prediction_dt: Annotated[float, Positive()] | None = None
    solver: Literal["ipopt", "sqp", "rti", "rti_compiled", "fatrop"] = "ipopt"
    qpsol: Literal["osqp", "qrqp"] = "osqp"
    sqp_iterations: Annotated[int, Positive()] = 1  # Gauss-Newton QPs per step ("sqp" and "rti")
    osqp_max_iter: Annotated[int, Positive()] = 1000  # the RTI's OSQP iteration limit per QP
    dense_qp: Literal["daqp", "proxsuite", "piqp", "qpoases"] = "daqp"  # rti_compiled's QP solver
    # rti_compiled: sigma of the L1 merit J + sigma (|gaps|_1 + row violations) whose backtracking
    # line search shortens a step that raises it (None: full steps, as the RTI)
    merit_weight: Annotated[float, Positive()] | None = None
    ipopt_max_iter: Annotated[int, Positive()] = 100  # iteration limit of the interior-point solvers ("ipopt" and "fatrop")
    ipopt_tol: Annotated[float, Positive()] = 1e-6  # their convergence tolerance
    rk4_substeps: Annotated[int, Positive()] = 1
    mode: Literal["tracking", "min_time"] = "tracking"
    forecast: bool = False
    soft_bounds_midpoints: bool = False
    min_time: MinTimeSettings = MinTimeSettings()
    obstacles: ObstacleSettings = ObstacleSettings()

    def __post_init__(self):
        super().__post_init__()
        if self.obstacles.detour and self.reference_kind != "pose":
            raise ConfigError(f"obstacles.detour moves a pose reference's position; reference_kind is "
                              f"{self.reference_kind!r}", field="obstacles.detour")
        if self.solver == "fatrop" and self.mode == "min_time":
            raise ConfigError("the minimum-time problem's free final time T couples all stages, which FATROP's "
                              "stage-wise structure cannot hold: use solver ipopt, sqp or rti with it",
                              field="mode")


class NMPCController:
    """Nonlinear MPC on the prediction model.

    Inputs: ``input_map`` if given (as in the linear MPC), else ``settings.inputs`` (the body
    wrench, or the vehicle's actuators, built at reset from ``ControlContext.params.name``).
    Output: the body wrench, or actuator commands for an :class:`uwsim.dynamics.prediction.ActuatorInput`
    (then ``info.extra["wrench_model_b"]`` is the wrench the model expects of them).
    """

    def __init__(self, settings: NMPCSettings = NMPCSettings(), input_map: InputMap | None = None):
        self.settings = settings
        self._given_map = input_map
        self.input_map = input_map or BodyWrenchInput()
        s = settings
        self.reference = ReferenceSource(s.setpoint.state(), follow_targets=s.follow_targets,
                                         kind=s.reference_kind, cruise_speed=s.cruise_speed)
        self.fallback = Fallback(s.fallback)
        self.fail_next = 0  # tests: force this many solver failures
        self._built_for = None

    # -------------------------------------------------------------- set-up
    def _solver_options(self):
        s = self.settings
        if s.solver == "ipopt":
            ip = {"max_iter": s.ipopt_max_iter, "tol": s.ipopt_tol}
            if s.fallback.max_solve_time > 0:
                ip["max_wall_time"] = s.fallback.max_solve_time
            return {"ipopt": ip}
        if s.solver == "sqp":
            return {"qpsol": s.qpsol, "max_iter": s.sqp_iterations}
        if s.solver == "fatrop":
            # FATROP has no wall-time limit: a late solve is caught by the controller's
            # fallback.max_solve_time check after it returns
            return {"fatrop": {"max_iter": s.ipopt_max_iter, "tolerance": s.ipopt_tol}}
        return {"iterations": s.sqp_iterations, "osqp": {"max_iter": s.osqp_max_iter}, "dense_qp": s.dense_qp,
                "merit_weight": s.merit_weight}

    def _problem(self, min_time: bool):
        s, nu = self.settings, self.input_map.n_u
        N = s.horizon
        F = self.model.rk4(None, s.min_time.rk4_substeps) if min_time else self.model.rk4(self.h, s.rk4_substeps)
        mt = None
        if min_time:
            m = s.min_time
            mt = {"T_min": m.T_min, "T_max": m.T_max, "weight": m.weight, "rate_weight": m.rate_weight,
                  "dT_max": m.dT_max, "T_ref": m.T_scale}
            if m.goal_weight is not None:
                mt["goal_l2"] = m.goal_weight
            if m.goal_weight_l1 is not None:
                mt["goal_l1"] = m.goal_weight_l1
        Q = self.Q.copy()
        P = self.P.copy()
        if min_time:  # position is the goal constraint's business, not the tracking cost's
            Q[:2, :] = 0.0
            Q[:, :2] = 0.0
            P = P.copy()
            P[:2, :] = 0.0
            P[:, :2] = 0.0
        return NMPCProblem(
            F, self.model.nx, nu, NP, N, Q, self.R, P, Rd=self.Rd, u_min=self.u_min, u_max=self.u_max,
            du_max=self.du_node,
            soft=self.soft, slack_l2=s.slack_weight, slack_l1=s.slack_weight_l1,
            n_obs=s.obstacles.max_obstacles, obstacle_l2=s.obstacles.weight, obstacle_l1=s.obstacles.weight_l1,
            min_time=mt, solver=s.solver, options=self._solver_options(), dt=self.dt,
            h=None if min_time else self.h, node_parameters=s.forecast, F_mid=self._midpoint_model(min_time))

    def _midpoint_model(self, min_time: bool):
        """The model over half an interval for the soft bounds at the midpoints (``soft_bounds_midpoints``),
        with half the substeps (at least one), else None."""
        s = self.settings
        if not (s.soft_bounds_midpoints and s.soft_bounds):
            return None
        if min_time:
            return self.model.rk4(None, max(1, s.min_time.rk4_substeps // 2), name="F_mid")
        return self.model.rk4(self.h / 2, max(1, s.rk4_substeps // 2), name="F_mid")

    def reset(self, context: ControlContext) -> None:
        s = self.settings
        self.context = context
        key = (id(context.params), float(context.dt))
        self.dt = float(context.dt)
        self.h = float(s.prediction_dt) if s.prediction_dt is not None else self.dt
        if self._built_for != key:
            self.input_map, self.u_min, self.u_max, rate = input_setup(s, context.params, self._given_map,
                                                                       context.actuators)
            nu = self.input_map.n_u
            self.model = PredictionModel(context.params, self.input_map,
                                         actuator_lags(self.input_map, s.actuator_dynamics))
            self._steady = compile_function(self.model.steady)
            self.Q = state_weight(s.q_diag, self.model.nx)
            self.R = np.diag(setting_entries(s.r_diag, nu, "r_diag"))
            self.Rd = np.diag(setting_entries(s.rd_diag, nu, "rd_diag", default=0.0))
            self.du = None if rate is None else rate * self.dt  # per control period (applied inputs)
            self.du_node = None if rate is None else rate * self.h  # per node interval (the OCP)
            self.soft = [b.bounds_si() for b in s.soft_bounds]
            x_ref = s.setpoint.state()
            self.P = self._terminal_weight(x_ref)
            self.tracking = self._problem(min_time=False)
            self.min_time = self._problem(min_time=True) if s.mode == "min_time" else None
            self._built_for = key
        self.estimator = DisturbanceEstimator(context.params, self.dt, s.estimator)
        self.reference.reset(context)
        self.fallback.reset(context)
        check_actuator_names(self.input_map, context)
        self.u_prev = np.zeros(self.input_map.n_u)
        self.outputs = LaggedOutputs(self.model, self.dt, context.actuator_outputs)
        self._w = {"tracking": None, "min_time": None}
        self._mode = None
        self._holding = False
        self._F_rollout = {}

    @property
    def compute_paths(self) -> dict[str, str]:
        """Which code built this controller's QPs (``solver`` rti_compiled: "compiled", generated C,
        or "casadi", CasADi's evaluation where no C compiler is found, with the reason), as
        :attr:`uwsim.Simulator.compute_paths`; empty for the other solvers."""
        rti = getattr(getattr(self, "tracking", None), "rti_compiled", None)
        if rti is None:
            return {}
        return {"controller": f"{rti.path} ({rti.qp_name})", "controller_reason": rti.reason or None}

    def _steady_input(self, x_ref, p) -> np.ndarray:
        """:meth:`PredictionModel.steady_input` on its generated C (the same numbers, bit for bit
        on the shipped vehicles; the CasADi call took 30-90 us a step)."""
        f = self._steady
        f.inputs[0][:] = np.asarray(x_ref, float)[:NX]
        f.inputs[1][:] = p
        return f()[0].copy()

    def _terminal_weight(self, x_ref):
        if self.settings.terminal == "stage":
            return self.Q.copy()
        p = np.zeros(NP)
        u_ss = np.clip(self._steady_input(x_ref, p), self.u_min, self.u_max)
        x_ref = self.model.augment(x_ref, u_ss[self.model.lagged])
        Ad, Bd, _ = self.model.discrete_linearization(x_ref, u_ss, p, self.h)
        try:
            return dare_terminal_weight(Ad, Bd, self.Q, self.R)[0]
        except (np.linalg.LinAlgError, ValueError):
            return self.Q.copy()

    # ----------------------------------------------------------------- step
    def _goal(self):
        """The minimum-time goal (NED north, east) and whether it is the mission's last: the
        settings' ``goal``; else, following the targets, the first not yet reached (the
        reference source takes them in order); else the last target."""
        g = self.settings.min_time.goal
        if g is not None:
            return np.array(g, float), True
        if self.reference.goal is not None:
            last = self.reference.index >= len(self.reference.targets) - 1
            return np.asarray(self.reference.goal.position_n, float)[:2], last
        if self.context.targets:
            return np.asarray(self.context.targets[-1].position_n, float)[:2], True
        return self.settings.setpoint.state()[:2], True

    def _cold_start(self, problem: NMPCProblem, x, x_ref, p, mode):
        """An initial guess without a previous solution: the vehicle's PID rolled out on the
        model over the horizon (a dynamically consistent trajectory; IPOPT then needs a
        fraction of the iterations it needs from a constant guess)."""
        import copy

        w = problem.initial_guess(x, self.u_prev)
        pid = copy.deepcopy(self.fallback.safe)
        h = (self.settings.min_time.T_max / problem.N) if mode == "min_time" else self.h
        F = self._F_rollout.get(h)
        if F is None:
            F = self._F_rollout[h] = self.model.rk4(h, max(1, math.ceil(h / 0.1)))
        nx = problem.nx
        X = w[:(problem.N + 1) * nx].reshape(problem.N + 1, nx)
        U = w[(problem.N + 1) * nx:(problem.N + 1) * nx + problem.N * problem.nu].reshape(problem.N, problem.nu)
        xk = x.copy()
        pid.dt = h
        for k in range(problem.N):
            tau = pid.track(xk[:NX], x_ref[:NX]).wrench_b
            uk = np.clip(self.input_map.steady_input(tau, relative_velocity(xk, p)), self.u_min, self.u_max)
            U[k] = uk / problem.u_scale
            xk = np.asarray(F(xk, uk, p)).ravel()
            if not np.all(np.isfinite(xk)) or np.abs(xk[6:]).max() > 1e3:  # a diverging rollout
                return problem.initial_guess(x, self.u_prev)
            X[k + 1] = xk
        return w

    def _switched_warm_start(self, mode: str):
        """On a switch between the tracking phase and the minimum-time phase: the other phase's last
        plan retimed onto this phase's grid (in the previous step's time; the next shift moves it
        on), or None (a cold start) where there is none or the vehicle now holds the goal. Into minimum time, T is the tracking
        horizon N h within [T_min, T_max]; into tracking, the nodes sit h apart."""
        other = "tracking" if mode == "min_time" else "min_time"
        w = self._w[other]
        if w is None or self._holding:  # a plan to rest at the goal looks nothing like one to reach it
            return None
        src = self.tracking if other == "tracking" else self.min_time
        dst = self.min_time if mode == "min_time" else self.tracking
        X, U, T_src, _, _ = src.unpack(w)
        h_src = self.h if other == "tracking" else T_src / src.N
        if mode == "min_time":
            m = self.settings.min_time
            T = float(np.clip(src.N * h_src, m.T_min, m.T_max))
            return dst.retimed(X, U, np.arange(dst.N + 1) * (T / dst.N) / h_src, T)
        return dst.retimed(X, U, np.arange(dst.N + 1) * self.h / h_src)

    def _obstacles(self, t: float, h: float, problem: NMPCProblem, x):
        """Ship centres predicted at the shooting nodes (N, n_obs, 2), radii, on/off flags,
        each ship's travel within half a node spacing of each node (N, n_obs; the larger half of
        its chords to the neighbouring nodes, for :meth:`NMPCProblem.inter_node_margin`), and the
        slots' rectangle half sizes (n_obs, 2).

        The nearest ships (now) fill the slots; ships beyond ``activation_range`` are off. The
        scenario's static obstacles met at the vehicle's depth take the slots left
        (:mod:`uwsim.controllers.static_obstacles`: the distance kept from their surface is
        ``clearance`` plus the vehicle's radius), nearest first.
        """
        ob = self.settings.obstacles
        if problem.n_obs == 0:
            return None, None, None, None, None
        pos = np.zeros((problem.N, problem.n_obs, 2))
        steps = np.zeros((problem.N, problem.n_obs))
        radii = np.full(problem.n_obs, ob.radius + ob.clearance)
        active = np.zeros(problem.n_obs)
        half = np.zeros((problem.n_obs, 2))
        statics = footprints_at_depth(self.context.static_obstacles, float(x[2]), ob.clearance,
                                      self.context.vehicle_radius)
        fn = self.context.ship_positions
        now = np.zeros((0, 2)) if fn is None else np.asarray(fn(t), float).reshape(-1, 2)
        if now.size == 0:
            fill_slots((pos, radii, active, half), 0, statics, x[:2])
            return pos, radii, active, steps, half
        dist = np.linalg.norm(now - x[:2], axis=1)
        order = [i for i in np.argsort(dist) if dist[i] <= ob.activation_range][:problem.n_obs]
        nodes = np.array([np.asarray(fn(t + k * h), float).reshape(-1, 2)[order]
                          for k in range(problem.N + 2)])  # (N + 2, len(order), 2): nodes 0..N+1
        chords = np.linalg.norm(np.diff(nodes, axis=0), axis=2)  # (N + 1, len(order))
        pos[:, :len(order)] = nodes[1:problem.N + 1]
        steps[:, :len(order)] = 0.5 * np.maximum(chords[:-1], chords[1:])
        active[:len(order)] = 1.0
        fill_slots((pos, radii, active, half), len(order), statics, x[:2])
        return pos, radii, active, steps, half

    def _forecast(self, t: float, p_n: np.ndarray) -> np.ndarray:
        """The scenario's current forecast as model parameters at (t, p_n); zero without ``forecast``."""
        if not self.settings.forecast or self.context.current_forecast is None:
            return np.zeros(NP)
        return self.context.current_forecast.model_parameters(t, p_n)

    def _node_parameters(self, t: float, h: float, w0: np.ndarray, problem: NMPCProblem, p_residual) -> np.ndarray:
        """(N, NP): interval k's parameters, the forecast at its start (time t + k h, position of
        the warm start's node k) plus the estimated residual (held over the horizon)."""
        X = w0[:(problem.N + 1) * problem.nx].reshape(problem.N + 1, problem.nx)
        return np.array([p_residual + self._forecast(t + k * h, X[k, :3]) for k in range(problem.N)])

    def _routed(self, x_v, x_ref_v):
        """The reference with its position moved round a static obstacle in the way (``obstacles.detour``)."""
        ob = self.settings.obstacles
        if not ob.detour or not self.context.static_obstacles:
            return x_ref_v
        statics = footprints_at_depth(self.context.static_obstacles, float(x_v[2]), ob.clearance,
                                      self.context.vehicle_radius)
        x_ref_v = x_ref_v.copy()
        x_ref_v[:2] = detour_waypoint(x_v[:2], x_ref_v[:2], statics, ob.detour_margin)
        return x_ref_v

    def __call__(self, t, eta, nu):
        with blas_single_thread():
            return self._step(t, eta, nu)

    def _step(self, t, eta, nu):
        t0 = time.perf_counter()
        s = self.settings
        x_v = state_from(eta, nu)
        known = self._forecast(t, x_v[:3])
        p_residual = self.estimator.update(x_v, known=known)
        p = p_residual + known
        x_ref_v = self._routed(x_v, self.reference(t, x_v))
        mode = "tracking"
        goal = np.zeros(2)
        if s.mode == "min_time":
            goal, last = self._goal()
            if last and not self._holding and np.linalg.norm(x_v[:2] - goal) <= s.min_time.hold_radius:
                self._holding = True
            if self._holding:  # at rest at the goal on the heading it has (a line-of-sight heading
                x_ref_v[:2] = goal  # to the goal turns about wildly next to it)
                x_ref_v[5] = x_v[5]
                x_ref_v[6:] = 0.0
            elif s.min_time.reach is None or np.linalg.norm(x_v[:2] - goal) <= s.min_time.reach:
                mode = "min_time"
        problem = self.min_time if mode == "min_time" else self.tracking
        u_ss = (np.clip(self._steady_input(x_ref_v, p), self.u_min, self.u_max)
                if s.steady_input_target else np.zeros(self.input_map.n_u))
        a = self.outputs.now()
        x = self.model.augment(x_v, a)
        x_ref = self.model.augment(x_ref_v, u_ss[self.model.lagged])
        if self._mode is not None and self._mode != mode:
            self._w[mode] = self._switched_warm_start(mode)
        self._mode = mode
        w_prev = self._w[mode]
        if w_prev is None:
            w0 = self._cold_start(problem, x, x_ref, p, mode)
        else:
            spacing = problem.final_time(w_prev) / problem.N if mode == "min_time" else self.h
            w0 = problem.shift(w_prev, self.dt / spacing)
            X = w0[:(problem.N + 1) * problem.nx].reshape(problem.N + 1, problem.nx)
            # the measured Euler angles wrap at +-pi: move the plan's by the same turns
            X[:, 3:6] += 2 * np.pi * np.round((x[3:6] - X[0, 3:6]) / (2 * np.pi))
            X[0] = x  # the measured state is the first node (exactly so for the RTI)
        T_guess = problem.final_time(w0) if mode == "min_time" else problem.N * self.h
        obs, radii, active, ship_steps, half = self._obstacles(t, T_guess / problem.N, problem, x)
        p_model, u_target = p, u_ss
        if s.forecast:  # the current along the horizon, and the inputs that hold the reference in it
            p_model = self._node_parameters(t, T_guess / problem.N, w0, problem, p_residual)
            u_target = np.array([np.clip(self._steady_input(x_ref_v, pk), self.u_min, self.u_max)
                                 if s.steady_input_target else u_ss for pk in p_model])
        par = problem.parameters(x, x_ref, u_target, self.u_prev, p_model, obs, radii, active, goal,
                                 s.min_time.goal_tolerance, ship_steps, half, T_prev=T_guess)
        sol = problem.solve(par, w0)
        over_time = s.fallback.max_solve_time > 0 and sol.solve_time > s.fallback.max_solve_time
        if self.fail_next > 0:
            self.fail_next -= 1
            sol.ok, sol.status = False, "forced failure"
        solved = sol.ok and not over_time
        # nu_r only where it is used: the safe fallback's steady input, a flow-dependent input map
        nu_r = relative_velocity(x_v, p) if self.input_map.uses_flow or not solved else None
        self._w[mode] = sol.w if sol.ok else None
        u, status = self.fallback.choose(solved, sol.u, x_v, x_ref_v, nu_r, self.input_map,
                                         self.u_min, self.u_max, self.u_prev, self.du)
        tau = self.input_map.wrench_numpy(self.outputs.sent(a, u), nu_r)
        self.u_prev = u
        self.estimator.applied(tau)
        info = ControllerInfo(
            status=status, solve_time=time.perf_counter() - t0, cost=sol.cost,
            predicted_eta=sol.x[1:, :6] if sol.ok else None,
            extra={"solver_status": sol.status, "iterations": sol.iterations, "nlp_time": sol.solve_time,
                   "mode": mode, "final_time": sol.T, "slack_max": sol.slack_max,
                   "obstacle_slack_max": sol.obstacle_slack_max, "solver_messages": sol.messages, "u": u, "reference": x_ref_v,
                   "current_estimate_n": p[0:3].copy(), "disturbance_estimate_b": p[6:12].copy(),
                   "actuator_outputs": a,
                   "wrench_model_b": np.asarray(tau, float)})
        if s.mode == "min_time":
            info.extra["goal_ne"] = goal  # the waypoint (north, east) the minimum-time goal aims at
        return input_command(self.input_map, u, tau), info




__all__ = ["MinTimeSettings", "NMPCController", "NMPCProblem", "NMPCSettings", "NMPCSolution", "ObstacleSettings",
           "StageLayout"]
