"""Linear MPC on OSQP, and the Delta-u MPC of seed 003.

:class:`LinearMPCProblem` is the sparse QP of a linear(ised) MPC over N steps,
built once and updated in place every step (``osqp.update`` of q, l, u and of
the matrix values Ax, Px; warm start from the shifted previous solution),
never set up again. Decision variables ``z = [x_0..x_N, u_0..u_{N-1}, s_1..s_N]``:

    min  sum_{k=1}^{N-1} |x_k - r_k|_Q^2 + |x_N - r_N|_P^2 + sum_k |u_k - u_ref|_R^2
         + sum_k |u_k - u_{k-1}|_Rd^2 + sum_k (w2 |s_k|^2 + w1 1's_k)
    s.t. x_0 = x_meas,  x_{k+1} = Ad x_k + Bd u_k + cd,
         u_min <= u_k <= u_max,  |u_k - u_{k-1}| <= du_max   (u_{-1} = the applied input),
         lo - s_k <= x_k[i] <= hi + s_k,  s_k >= 0           (soft state bounds),

with P from the discrete algebraic Riccati equation, so that the first move
of the unconstrained problem is the LQR's for any N. :func:`condensed_solution`
is the same problem's closed form (for the tests).

:class:`LinearMPCController` linearizes the prediction model
(:mod:`uwsim.dynamics.prediction`) about the measured state and the last input every
step, discretizes it exactly (zero-order hold, matrix exponential), and
tracks a reference with the steady input that holds it as input target (so
with a correct current estimate there is no offset).

Seed 003 (Wang, *Model Predictive Control System Design and Implementation
Using MATLAB*, 2009, ch. 1): :func:`delta_u_augment`, :func:`delta_u_prediction`
and :func:`delta_u_closed_form` give the augmented model in Delta u, the
prediction Y = F x + Phi Delta U and the unconstrained optimum
Delta U = (Phi^T Phi + R_bar)^-1 Phi^T (R_s r - F x); :class:`DeltaUMPC` is the
same problem with input and rate bounds on OSQP; :class:`LauvSeed003Controller`
is the seed's control system (PID for speed, roll and depth; Delta-u MPC on
the sway / yaw-rate / yaw states for heading).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from ..dynamics import frames
from ..config import NonNegative, Positive
from ..errors import ConfigError
from ..solver_output import captured
from ..dynamics.prediction import (
    NX,
    ZOH_SQUARINGS,
    BodyWrenchInput,
    InputMap,
    PredictionModel,
    discretize_zoh,
    state_from,
)
from .base import ControlContext, ControllerInfo
from .codegen import compile_function
from .condensed_qp import CondensedMPCProblem
from .estimator import DisturbanceEstimator
from .fallback import Fallback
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
from .pid import LauvPidController, LauvPidSettings
from .qp import QPSolution, osqp_solve, set_problem_data
from .weights import dare_terminal_weight, setting_entries, state_weight, weight_matrix


# ====================================================================== QP
class _Assembly:
    """COO triplets with named blocks whose positions in the final CSC data are remembered."""

    def __init__(self, shape):
        self.shape = shape
        self.rows, self.cols, self.vals = [], [], []
        self.blocks: dict = {}
        self._n = 0

    def add(self, r0: int, c0: int, block: np.ndarray, mask: np.ndarray | None = None, name=None,
            upper_only: bool = False):
        block = np.atleast_2d(np.asarray(block, float))
        if mask is None:
            mask = np.ones(block.shape, bool)
        if upper_only:
            mask = mask & np.triu(np.ones(block.shape, bool))
        ii, jj = np.nonzero(mask)
        start = self._n
        self.rows.append(r0 + ii)
        self.cols.append(c0 + jj)
        self.vals.append(block[ii, jj])
        self._n += ii.size
        if name is not None:
            self.blocks[name] = (start, self._n, ii, jj)

    def build(self):
        rows = np.concatenate(self.rows) if self.rows else np.zeros(0, int)
        cols = np.concatenate(self.cols) if self.cols else np.zeros(0, int)
        vals = np.concatenate(self.vals) if self.vals else np.zeros(0)
        order = np.lexsort((rows, cols))
        r, c = rows[order], cols[order]
        if r.size > 1 and np.any((np.diff(c) == 0) & (np.diff(r) == 0)):
            raise ValueError("duplicate entries in the QP matrix assembly")
        indptr = np.zeros(self.shape[1] + 1, dtype=np.int64)
        np.add.at(indptr, c + 1, 1)
        indptr = np.cumsum(indptr)
        M = sp.csc_matrix((vals[order], r, indptr), shape=self.shape)
        inverse = np.empty_like(order)
        inverse[order] = np.arange(order.size)
        positions = {name: (inverse[a:b], ii, jj) for name, (a, b, ii, jj) in self.blocks.items()}
        return M, positions


class LinearMPCProblem:
    """The sparse linear MPC QP (see the module docstring), set up once on OSQP.

    Args:
        nx, nu, N: state and input sizes, horizon.
        Q, R, P: stage, input and terminal weights (vectors = diagonals, or matrices).
        Rd: input-rate weight (on u_k - u_{k-1}); None = 0.
        u_min, u_max: input bounds (None or +-inf entries: unbounded).
        du_max: bound on |u_k - u_{k-1}| per step (None: no rate bound).
        soft: (state index, lo, hi) soft bounds, slack weights ``slack_l2`` and ``slack_l1``.
        Ad_mask, Bd_mask: structural nonzeros of Ad and Bd (default dense); values
            outside them are taken as zero.
        osqp_settings: passed to ``osqp.OSQP.setup``.
    """

    def __init__(self, nx, nu, N, Q, R, P, *, Rd=None, u_min=None, u_max=None, du_max=None, soft=(),
                 slack_l2: float = 1e4, slack_l1: float = 1e2, Ad_mask=None, Bd_mask=None,
                 u_scale=None, osqp_settings: dict | None = None):
        set_problem_data(self, nx, nu, N, Q, R, P, Rd, u_min, u_max, du_max, soft, slack_l2, slack_l1,
                          Ad_mask, Bd_mask, u_scale)
        self.n = (N + 1) * nx + N * nu + N * self.ns
        self._build(osqp_settings or {})
        self._z = None

    # ---------------------------------------------------------------- indices
    def ix(self, k):
        return k * self.nx

    def iu(self, k):
        return (self.N + 1) * self.nx + k * self.nu

    def i_s(self, k):  # slacks of stage k = 1..N
        return (self.N + 1) * self.nx + self.N * self.nu + (k - 1) * self.ns

    # ------------------------------------------------------------------ build
    def _build(self, settings):
        nx, nu, N, ns = self.nx, self.nu, self.N, self.ns
        Pa = _Assembly((self.n, self.n))
        Qm = self.Q != 0
        for k in range(1, N):
            Pa.add(self.ix(k), self.ix(k), 2 * self.Q, Qm, upper_only=True)
        Pa.add(self.ix(N), self.ix(N), 2 * self.P_N, name="P_N", upper_only=True)
        R_, Rd_ = self._R, self._Rd
        Rm, Rdm = (R_ != 0) | np.eye(nu, dtype=bool), Rd_ != 0
        for k in range(N):
            c = 2.0 if k < N - 1 else 1.0
            Pa.add(self.iu(k), self.iu(k), 2 * (R_ + c * Rd_), Rm | Rdm, upper_only=True)
            if k < N - 1 and Rdm.any():
                Pa.add(self.iu(k), self.iu(k + 1), -2 * Rd_, Rdm)
        if ns:
            Pa.add(self.i_s(1), self.i_s(1), np.eye(N * ns) * 2 * self.slack_l2, np.eye(N * ns, dtype=bool))
        P, self._P_pos = Pa.build()
        self._Px = P.data.copy()
        self._P_changed = False

        Aa = _Assembly((0, 0))  # shape fixed below
        # initial state
        Aa.add(0, self.ix(0), np.eye(nx), np.eye(nx, dtype=bool))
        self.r_x0 = slice(0, nx)
        rows = nx
        # dynamics: x_{k+1} - Ad x_k - Bd u_k = cd
        self.r_dyn = slice(rows, rows + N * nx)
        for k in range(N):
            r0 = rows + k * nx
            Aa.add(r0, self.ix(k + 1), np.eye(nx), np.eye(nx, dtype=bool))
            Aa.add(r0, self.ix(k), -np.eye(nx), self.Ad_mask, name=("Ad", k))
            Aa.add(r0, self.iu(k), np.zeros((nx, nu)), self.Bd_mask, name=("Bd", k))
        rows += N * nx
        # input bounds
        self.r_u = slice(rows, rows + N * nu)
        for k in range(N):
            Aa.add(rows + k * nu, self.iu(k), np.eye(nu), np.eye(nu, dtype=bool))
        rows += N * nu
        # input-rate bounds
        self.r_du = None
        if self.du_max is not None:
            self.r_du = slice(rows, rows + N * nu)
            for k in range(N):
                Aa.add(rows + k * nu, self.iu(k), np.eye(nu), np.eye(nu, dtype=bool))
                if k > 0:
                    Aa.add(rows + k * nu, self.iu(k - 1), -np.eye(nu), np.eye(nu, dtype=bool))
            rows += N * nu
        # soft state bounds: x_i + s >= lo, x_i - s <= hi, s >= 0
        self.r_soft = slice(rows, rows + 3 * N * ns)
        for k in range(1, N + 1):
            for j, (i, _, _) in enumerate(self.soft):
                base = rows + 3 * ((k - 1) * ns + j)
                Aa.add(base, self.ix(k) + i, [[1.0]])
                Aa.add(base, self.i_s(k) + j, [[1.0]])
                Aa.add(base + 1, self.ix(k) + i, [[1.0]])
                Aa.add(base + 1, self.i_s(k) + j, [[-1.0]])
                Aa.add(base + 2, self.i_s(k) + j, [[1.0]])
        rows += 3 * N * ns
        self.m = rows
        Aa.shape = (rows, self.n)
        A, self._A_pos = Aa.build()
        self._Ax = A.data.copy()
        # all stages' Ad and Bd entries at once (vectorized updates)
        self._Ad_pos = np.concatenate([self._A_pos[("Ad", k)][0] for k in range(N)])
        self._Bd_pos = np.concatenate([self._A_pos[("Bd", k)][0] for k in range(N)])
        _, self._Ad_ii, self._Ad_jj = self._A_pos[("Ad", 0)]
        _, self._Bd_ii, self._Bd_jj = self._A_pos[("Bd", 0)]

        l = np.full(self.m, -np.inf)
        u = np.full(self.m, np.inf)
        l[self.r_u] = np.tile(self.u_min / self.u_scale, N)
        u[self.r_u] = np.tile(self.u_max / self.u_scale, N)
        if self.r_du is not None:
            l[self.r_du] = np.tile(-self.du_max / self.u_scale, N)
            u[self.r_du] = np.tile(self.du_max / self.u_scale, N)
        for k in range(1, N + 1):
            for j, (_, lo, hi) in enumerate(self.soft):
                base = self.r_soft.start + 3 * ((k - 1) * ns + j)
                l[base], u[base + 1], l[base + 2] = lo, hi, 0.0
        l[self.r_x0] = u[self.r_x0] = 0.0
        l[self.r_dyn] = u[self.r_dyn] = 0.0
        self._l, self._u = l, u
        self._q = np.zeros(self.n)
        defaults = dict(verbose=False, eps_abs=1e-5, eps_rel=1e-5, max_iter=4000, polishing=False,
                        warm_starting=True, check_termination=10, adaptive_rho_interval=25)
        defaults.update(settings)
        self.solver = osqp.OSQP()
        self.solver.setup(P, self._q, A, np.maximum(l, -1e30), np.minimum(u, 1e30), **defaults)
        self.setup_count = 1

    # ----------------------------------------------------------------- update
    def set_terminal_weight(self, P_N: np.ndarray):
        """Change the terminal weight; it goes to OSQP (Px) with the next :meth:`update`, so that
        a step changing both the weight and the model refactors once."""
        self.P_N = weight_matrix(P_N, self.nx)
        pos, ii, jj = self._P_pos["P_N"]
        self._Px[pos] = 2 * self.P_N[ii, jj]
        self._P_changed = True

    def update(self, Ad, Bd, cd, x0, x_ref, u_ref, u_prev, update_matrices: bool = True):
        """Write one step's data into the QP (in place).

        Ad, Bd, cd: one discrete model for the whole horizon, or sequences of N.
        x_ref: (nx,) or (N + 1, nx); u_ref: (nu,) or (N, nu); u_prev: the applied input.
        update_matrices=False keeps Ad and Bd as they are (no KKT refactorization in OSQP):
        only q, l, u change (the affine term cd is in l and u).
        """
        nx, nu, N = self.nx, self.nu, self.N
        S = self.u_scale
        ai, aj, bi, bj = self._Ad_ii, self._Ad_jj, self._Bd_ii, self._Bd_jj
        if update_matrices:
            Ad, Bd = np.asarray(Ad, float), np.asarray(Bd, float)
            self._Ax[self._Ad_pos] = (np.tile(-Ad[ai, aj], N) if Ad.ndim == 2
                                      else -Ad[:, ai, aj].ravel())
            self._Ax[self._Bd_pos] = (np.tile(-Bd[bi, bj] * S[bj], N) if Bd.ndim == 2
                                      else -(Bd[:, bi, bj] * S[bj]).ravel())
        cd = np.asarray(cd, float)
        cd = np.tile(cd, N) if cd.ndim == 1 else cd.ravel()
        l, u = self._l, self._u
        l[self.r_x0] = u[self.r_x0] = x0
        l[self.r_dyn] = u[self.r_dyn] = cd
        u_prev = np.asarray(u_prev, float) / S
        if self.r_du is not None:
            s = self.r_du.start
            l[s:s + nu] = u_prev - self.du_max / S
            u[s:s + nu] = u_prev + self.du_max / S
        X_ref = np.broadcast_to(np.asarray(x_ref, float), (N + 1, nx))
        U_ref = np.broadcast_to(np.asarray(u_ref, float) / S, (N, nu))
        q = self._q
        qx = q[:(N + 1) * nx].reshape(N + 1, nx)
        qx[0] = 0.0
        qx[1:N] = -2 * X_ref[1:N] @ self.Q  # Q symmetric
        qx[N] = -2 * self.P_N @ X_ref[N]
        qu = q[self.iu(0):self.iu(0) + N * nu].reshape(N, nu)
        qu[:] = -2 * U_ref @ self._R
        qu[0] += -2 * self._Rd @ u_prev
        if self.ns:
            q[self.i_s(1):] = self.slack_l1
        self._x_ref, self._u_ref, self._u_prev = X_ref, U_ref, u_prev
        matrices = {"Ax": self._Ax} if update_matrices else {}
        if self._P_changed:
            matrices["Px"] = self._Px
            self._P_changed = False
        self.solver.update(q=q, l=np.maximum(l, -1e30), u=np.minimum(u, 1e30), **matrices)

    def warm_start_shifted(self):
        """Warm start from the previous solution moved one step forward (primal and dual)."""
        if self._z is None:
            return
        nx, nu, N, ns = self.nx, self.nu, self.N, self.ns
        z = self._z
        X = z[:(N + 1) * nx].reshape(N + 1, nx)
        U = z[self.iu(0):self.iu(0) + N * nu].reshape(N, nu)
        Xs = np.vstack([X[1:], X[-1:]])
        Us = np.vstack([U[1:], U[-1:]])
        parts = [Xs.ravel(), Us.ravel()]
        if ns:
            S = z[self.i_s(1):].reshape(N, ns)
            parts.append(np.vstack([S[1:], S[-1:]]).ravel())
        y = self._y.copy()
        for rows, size in ((self.r_dyn, nx), (self.r_u, nu), (self.r_du, nu), (self.r_soft, 3 * ns)):
            if rows is not None and size and rows.stop > rows.start:
                Y = y[rows].reshape(N, size)
                Y[:-1] = Y[1:].copy()
        self.solver.warm_start(x=np.concatenate(parts), y=y)

    def solve(self, shift_warm_start: bool = True) -> QPSolution:
        if shift_warm_start:
            self.warm_start_shifted()
        res, elapsed, status, ok = osqp_solve(self.solver)
        nx, nu, N = self.nx, self.nu, self.N
        if ok:
            z = np.asarray(res.x).copy()
            self._z = z
            self._y = np.asarray(res.y).copy()
            X = z[:(N + 1) * nx].reshape(N + 1, nx)
            U = z[self.iu(0):self.iu(0) + N * nu].reshape(N, nu) * self.u_scale
            slack = float(z[self.i_s(1):].max()) if self.ns else 0.0
            cost = float(res.info.obj_val) + self._constant()
        else:
            X, U, slack, cost = np.full((N + 1, nx), np.nan), np.full((N, nu), np.nan), math.nan, math.nan
        return QPSolution(ok, status, U, X, cost, int(res.info.iter), elapsed, slack)

    def _constant(self) -> float:
        """The cost terms that do not depend on z (so cost is the MPC objective itself)."""
        X, U = self._x_ref, self._u_ref
        c = float(np.einsum("ki,ij,kj->", X[1:self.N], self.Q, X[1:self.N])) + float(X[-1] @ self.P_N @ X[-1])
        c += float(np.einsum("ki,ij,kj->", U, self._R, U)) + float(self._u_prev @ self._Rd @ self._u_prev)
        return c


def condensed_solution(Ad, Bd, cd, x0, Q, R, P, x_ref, u_ref, N, Rd=None, u_prev=None) -> np.ndarray:
    """The unconstrained optimum U (N, nu) of :class:`LinearMPCProblem`'s cost, in closed form.

    Condensing: X = Sx x0 + Su U + Sc (stacked x_1..x_N), so the cost is a
    quadratic in U with Hessian H = Su^T Qb Su + Rb + Db^T Rdb Db and the
    minimiser solves H U = -g (normal equations, one dense solve).
    """
    nx, nu = Bd.shape
    Q, R, P = weight_matrix(Q, nx), weight_matrix(R, nu), weight_matrix(P, nx)
    Rd = np.zeros((nu, nu)) if Rd is None else weight_matrix(Rd, nu)
    u_prev = np.zeros(nu) if u_prev is None else np.asarray(u_prev, float)
    Sx = np.zeros((N * nx, nx))
    Su = np.zeros((N * nx, N * nu))
    Sc = np.zeros(N * nx)
    Ak = np.eye(nx)
    for k in range(N):
        Ak = Ad @ Ak
        Sx[k * nx:(k + 1) * nx] = Ak
    for k in range(N):  # x_{k+1} = sum_j Ad^{k-j} (Bd u_j + cd)
        for j in range(k + 1):
            Apow = np.linalg.matrix_power(Ad, k - j)
            Su[k * nx:(k + 1) * nx, j * nu:(j + 1) * nu] = Apow @ Bd
            Sc[k * nx:(k + 1) * nx] += Apow @ cd
    Qb = scipy.linalg.block_diag(*([Q] * (N - 1) + [P]))
    Rb = scipy.linalg.block_diag(*([R] * N))
    D = np.eye(N * nu) - np.eye(N * nu, k=-nu)
    Rdb = scipy.linalg.block_diag(*([Rd] * N))
    X_ref = np.broadcast_to(np.asarray(x_ref, float), (N + 1, nx))[1:].ravel()
    U_ref = np.broadcast_to(np.asarray(u_ref, float), (N, nu)).ravel()
    d0 = np.zeros(N * nu)
    d0[:nu] = u_prev
    H = Su.T @ Qb @ Su + Rb + D.T @ Rdb @ D
    g = Su.T @ Qb @ (Sx @ x0 + Sc - X_ref) - Rb @ U_ref - D.T @ Rdb @ d0
    return np.linalg.solve(H, -g).reshape(N, nu)


# ============================================================ Delta-u (seed 003)
def delta_u_augment(Am, Bm, Cm):
    """Wang's augmented model in Delta u (seed 003, eqs. 4-5):

    [Dx_m(k+1); y(k+1)] = [[Am, 0], [Cm Am, I]] [Dx_m(k); y(k)] + [[Bm], [Cm Bm]] Du(k),
    y(k) = [0, I] [Dx_m(k); y(k)].
    """
    Am, Bm, Cm = np.atleast_2d(Am), np.atleast_2d(Bm), np.atleast_2d(Cm)
    n, q = Am.shape[0], Cm.shape[0]
    A = np.block([[Am, np.zeros((n, q))], [Cm @ Am, np.eye(q)]])
    B = np.vstack([Bm, Cm @ Bm])
    C = np.hstack([np.zeros((q, n)), np.eye(q)])
    return A, B, C


def delta_u_prediction(A, B, C, Np: int, Nc: int):
    """(F, Phi) with Y = F x(k) + Phi Delta U over Np outputs and Nc moves (seed 003, eqs. 6-9)."""
    q, m = C.shape[0], B.shape[1]
    n = A.shape[0]
    F = np.zeros((Np * q, n))
    Phi = np.zeros((Np * q, Nc * m))
    CAi = [C]
    for _ in range(Np):
        CAi.append(CAi[-1] @ A)
    for i in range(Np):
        F[i * q:(i + 1) * q] = CAi[i + 1]
        for j in range(min(i + 1, Nc)):
            Phi[i * q:(i + 1) * q, j * m:(j + 1) * m] = CAi[i - j] @ B
    return F, Phi


def delta_u_closed_form(Phi, F, R_bar, r, x):
    """Delta U = (Phi^T Phi + R_bar)^-1 Phi^T (R_s r - F x) (seed 003, eq. 12).

    R_bar: a scalar (times the identity, as in the seed) or a matrix; r: the set-point
    (per output); R_s r stacks r over the prediction horizon.
    """
    nU = Phi.shape[1]
    Rb = R_bar * np.eye(nU) if np.ndim(R_bar) == 0 else np.asarray(R_bar, float)
    r = np.atleast_1d(np.asarray(r, float))
    Np = F.shape[0] // r.size
    Rs_r = np.tile(r, Np)
    return np.linalg.solve(Phi.T @ Phi + Rb, Phi.T @ (Rs_r - F @ x))


class DeltaUMPC:
    """Seed 003's Delta-u MPC with input and rate bounds, condensed QP on OSQP (set up once).

    Cost |R_s r - Y|^2 + Delta U^T R_bar Delta U with Y = F x + Phi Delta U;
    bounds du_min <= Delta u <= du_max and u_min <= u_prev + cumulative Delta u <= u_max.
    Unconstrained (inactive bounds) it equals :func:`delta_u_closed_form`.
    """

    def __init__(self, Am, Bm, Cm, Np: int, Nc: int, R_bar, *, u_min=-np.inf, u_max=np.inf,
                 du_min=-np.inf, du_max=np.inf, osqp_settings: dict | None = None):
        self.A, self.B, self.C = delta_u_augment(Am, Bm, Cm)
        self.Np, self.Nc = Np, Nc
        self.m = self.B.shape[1]
        self.F, self.Phi = delta_u_prediction(self.A, self.B, self.C, Np, Nc)
        nU = Nc * self.m
        self.R_bar = R_bar * np.eye(nU) if np.ndim(R_bar) == 0 else np.asarray(R_bar, float)
        H = 2 * (self.Phi.T @ self.Phi + self.R_bar)
        Csum = np.kron(np.tril(np.ones((Nc, Nc))), np.eye(self.m))
        Amat = sp.csc_matrix(np.vstack([np.eye(nU), Csum]))
        self.du_lo = np.tile(np.broadcast_to(du_min, (self.m,)), Nc)
        self.du_hi = np.tile(np.broadcast_to(du_max, (self.m,)), Nc)
        self.u_lo = np.tile(np.broadcast_to(u_min, (self.m,)), Nc)
        self.u_hi = np.tile(np.broadcast_to(u_max, (self.m,)), Nc)
        settings = dict(verbose=False, eps_abs=1e-8, eps_rel=1e-8, polishing=False, max_iter=20000)
        settings.update(osqp_settings or {})
        self.solver = osqp.OSQP()
        l0, u0 = self._bounds(np.zeros(self.m))
        self.solver.setup(sp.triu(sp.csc_matrix(H), format="csc"), np.zeros(nU), Amat, l0, u0, **settings)

    def _bounds(self, u_prev):
        up = np.tile(u_prev, self.Nc)
        lo = np.concatenate([self.du_lo, self.u_lo - up])
        hi = np.concatenate([self.du_hi, self.u_hi - up])
        return np.maximum(lo, -1e30), np.minimum(hi, 1e30)

    def solve(self, x_aug, r, u_prev):
        """(Delta U, status) for the augmented state x_aug = [Delta x_m(k); y(k)]."""
        r = np.atleast_1d(np.asarray(r, float))
        Rs_r = np.tile(r, self.Np)
        q = -2 * self.Phi.T @ (Rs_r - self.F @ np.asarray(x_aug, float))
        l, u = self._bounds(np.atleast_1d(np.asarray(u_prev, float)))
        self.solver.update(q=q, l=l, u=u)
        res = self.solver.solve(raise_error=False)
        return np.asarray(res.x), str(res.info.status)


# ======================================================== the MPC controller
@dataclass(frozen=True)
class LinearMPCSettings(MPCSettings):
    """A linear MPC on the prediction model, linearized about the measured state each step.

    The fields shared with the NMPC are :class:`uwsim.controllers.mpc_common.MPCSettings`'s.
    The DARE terminal weight (``terminal = "dare"``) is recomputed at reset, or every step
    with ``terminal_update``.
    ``relinearize_every``: 1 = new Jacobians every step; n: every n-th step; 0: once (then
    only q, l, u change and OSQP never refactors). ``formulation``: "condensed" (the states
    eliminated, :class:`uwsim.controllers.condensed_qp.CondensedMPCProblem`: a dense QP in
    the inputs; on the LAUV its update and solve take 1.7-2.1x less time, the whole step
    1.0-1.45x less, benchmarks/bench_linear_qp.py and bench_mpc.py) or "sparse"
    (:class:`LinearMPCProblem`, states and inputs as variables); the same problem and
    solution either way. ``warm_start``: "shift" (the previous
    primal and dual solution moved one step) or "previous" (OSQP's own).
    ``qp_solver`` (condensed formulation): "auto" (the default: DAQP, the dense dual active
    set, exact, when the only constraints are the input bounds, where it is the fastest;
    OSQP with rate or soft bounds, where DAQP's active set takes many more iterations;
    benchmarks/bench_mpc.py), "daqp", "osqp", "proxsuite", "piqp" or "qpoases"
    (:mod:`uwsim.controllers.dense_qp`). ``codegen`` (default on):
    the model step (linearization, steady input, exact ZOH discretization) and the condensing
    (CondensedMPCProblem(codegen=True): free response, H, q in one call, the prediction in
    another) as C generated by CasADi, built on first use and cached
    (:mod:`uwsim.controllers.codegen`; CasADi's own evaluation where no C compiler is found);
    off: both in numpy. The controller's info says which path ran (``extra["pipeline"]``), and
    :attr:`LinearMPCController.compute_paths` (summary.json) which will. Measured on the LAUV
    body wrench (benchmarks/bench_linear_mpc.py, against the numpy condensing): see the README's
    Benchmarks table.
    """

    terminal_update: Literal["reset", "every_step"] = "reset"
    relinearize_every: Annotated[int, NonNegative()] = 1
    formulation: Literal["condensed", "sparse"] = "condensed"
    warm_start: Literal["shift", "previous"] = "shift"
    eps_abs: Annotated[float, Positive()] = 1e-5
    eps_rel: Annotated[float, Positive()] = 1e-5
    max_iter: Annotated[int, Positive()] = 4000
    polish: bool = False
    qp_solver: Literal["auto", "daqp", "osqp", "proxsuite", "piqp", "qpoases"] = "auto"
    codegen: bool = True


def discrete_masks(model: PredictionModel):
    """Structural nonzeros of Ad = e^{A dt} and Bd from the CasADi Jacobian sparsity.

    Ad's pattern is the reachability closure of A's; e.g. no state depends on
    the position, so Ad's position columns are the identity's.
    """
    A_s = np.array(model.jac.sparsity_out(1))
    B_s = np.array(model.jac.sparsity_out(2))
    A_b = (np.asarray(A_s, float) != 0) | np.eye(model.nx, dtype=bool)
    reach = A_b.copy()
    for _ in range(model.nx):
        new = (reach.astype(float) @ A_b.astype(float)) > 0
        if np.array_equal(new, reach):
            break
        reach = new
    Bd = (reach.astype(float) @ (np.asarray(B_s, float) != 0).astype(float)) > 0
    return reach, Bd


class LinearMPCController:
    """Linearized MPC on OSQP (see the module docstring); body-wrench output.

    ``input_map`` (default: the body wrench) decides what the MPC's inputs are;
    e.g. :class:`uwsim.dynamics.prediction.LinearThrustInput` makes it allocate ODIN's
    eight thrusters itself.
    """

    def __init__(self, settings: LinearMPCSettings = LinearMPCSettings(), input_map: InputMap | None = None):
        self.settings = settings
        self._given_map = input_map
        self.input_map = input_map or BodyWrenchInput()
        s = settings
        self.reference = ReferenceSource(s.setpoint.state(), follow_targets=s.follow_targets,
                                         kind=s.reference_kind, cruise_speed=s.cruise_speed)
        self.fallback = Fallback(s.fallback)
        self.model = None
        self.problem = None
        self.fail_next = 0  # tests: force this many solver failures

    def reset(self, context: ControlContext) -> None:
        s = self.settings
        self.context = context
        self.dt = float(context.dt)
        self.input_map, self.u_min, self.u_max, rate = input_setup(s, context.params, self._given_map,
                                                                   context.actuators)
        nu = self.input_map.n_u
        self.model = PredictionModel(context.params, self.input_map,
                                     actuator_lags(self.input_map, s.actuator_dynamics))
        nx = self.model.nx
        self.Q = state_weight(s.q_diag, nx)
        self.R = np.diag(setting_entries(s.r_diag, nu, "r_diag"))
        self.Rd = np.diag(setting_entries(s.rd_diag, nu, "rd_diag", default=0.0))
        du = None if rate is None else rate * self.dt
        soft = [b.bounds_si() for b in s.soft_bounds]
        Ad_mask, Bd_mask = discrete_masks(self.model)
        condensed = s.formulation == "condensed"
        problem_class = CondensedMPCProblem if condensed else LinearMPCProblem
        box_only = du is None and not soft
        qp_solver = ("daqp" if box_only else "osqp") if s.qp_solver == "auto" else s.qp_solver
        options = dict(qp_solver=qp_solver, codegen=s.codegen) if condensed else {}
        self.problem = problem_class(
            nx, nu, s.horizon, self.Q, self.R, self.Q, Rd=self.Rd, u_min=self.u_min, u_max=self.u_max,
            du_max=du, soft=soft, slack_l2=s.slack_weight, slack_l1=s.slack_weight_l1,
            Ad_mask=Ad_mask, Bd_mask=Bd_mask,
            osqp_settings=dict(eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter, polishing=s.polish,
                               **({"time_limit": s.fallback.max_solve_time} if s.fallback.max_solve_time > 0
                                  else {})), **options)
        self._model_fn = (compile_function(self.model.discrete_linearization_function(self.dt))
                          if s.codegen and s.relinearize_every == 1 else None)
        self.estimator = DisturbanceEstimator(context.params, self.dt, s.estimator)
        self.reference.reset(context)
        self.fallback.reset(context)
        check_actuator_names(self.input_map, context)
        self.u_prev = np.zeros(nu)
        self.outputs = LaggedOutputs(self.model, self.dt, context.actuator_outputs)
        self._terminal_ready = False
        self._k = 0
        self._frozen = None
        self.du_step = du

    def _linearization_due(self) -> bool:
        n = self.settings.relinearize_every
        return self._frozen is None or (n > 0 and self._k % n == 0)

    def _discrete_model(self, x, p, lin):
        """(Ad, Bd, cd, fresh) about (x, u_prev): the exact ZOH discretization of the
        linearization ``lin`` (None: keep the previous Jacobians).

        With ``relinearize_every = n > 1`` the Jacobians (and so Ad, Bd, the QP matrix) are
        kept for n steps (n = 0: for ever, linearized once at the first step) and only the
        affine term is renewed: cd = Gamma (f(x, u) - A x - B u) with
        Gamma = int_0^dt e^{A s} ds, so the model stays exact at the current point.
        fresh is True when Ad and Bd were just recomputed.
        """
        if self.settings.relinearize_every == 1:
            return (*discretize_zoh(lin.A, lin.B, lin.c, self.dt), True)
        if lin is not None:
            nx, nu = lin.B.shape
            n = 2 * nx + nu
            Maug = np.zeros((n, n))
            Maug[:nx, :nx] = lin.A
            Maug[:nx, nx:nx + nu] = lin.B
            Maug[:nx, nx + nu:] = np.eye(nx)
            E = scipy.linalg.expm(Maug * self.dt)
            self._frozen = (lin.A, lin.B, E[:nx, :nx], E[:nx, nx:nx + nu], E[:nx, nx + nu:])
            A, B, Ad, Bd, G = self._frozen
            return Ad, Bd, G @ lin.c, True
        A, B, Ad, Bd, G = self._frozen
        u = self.u_prev
        f0 = self.model.f_numpy(x, u, p)
        return Ad, Bd, G @ (f0 - A @ x - B @ u), False

    def _compiled_model(self, x, p, x_ref_v):
        """(Ad, Bd, cd, u_ss) from the compiled model function, or None where |A dt|_1 is
        beyond its exact range (then the step takes the numpy path)."""
        f = self._model_fn
        for buffer, value in zip(f.inputs, (x, self.u_prev, p, x_ref_v[:NX])):
            buffer[:] = value
        Ad, Bd, cd, u_ss, norm = f()
        if norm[0] > 2.0 ** (ZOH_SQUARINGS - 1):
            return None
        return Ad.copy(), Bd.copy(), cd.copy(), u_ss.copy()

    @property
    def compute_paths(self) -> dict[str, str]:
        """Which code runs this controller's model step and condensing (generated C "compiled",
        "casadi" where no C compiler is found, or "numpy"; "sparse": no condensing) and its QP
        solver, with the reasons where not compiled, as :attr:`uwsim.Simulator.compute_paths`
        (for summary.json)."""
        if self.problem is None:
            return {}
        f = self._model_fn
        reasons = [f.reason if f is not None else "codegen off" if not self.settings.codegen
                   else "relinearize_every != 1: the model step in numpy",
                   getattr(self.problem, "codegen_reason", "sparse formulation")]
        model = f.path if f is not None else "numpy"
        return {"controller": self._paths_text(model, getattr(self.problem, "codegen_path", "sparse")),
                "controller_reason": "; ".join(dict.fromkeys(r for r in reasons if r)) or None}

    @property
    def _qp_solver(self) -> str:
        return getattr(self.problem, "qp_solver", "osqp")

    @property
    def _prints(self) -> bool:
        return self._qp_solver == "osqp"

    def _paths_text(self, model_path: str, condensing_path: str) -> str:
        """The compute paths as one line: "model <path>, condensing <path>, qp <solver>"."""
        return f"model {model_path}, condensing {condensing_path}, qp {self._qp_solver}"

    def _pipeline(self, model) -> str:
        """Which path this step's model and condensing took: "compiled", "casadi" (no C
        compiler: CasADi evaluated the same functions) or "numpy"."""
        model_path = self._model_fn.path if model is not None else "numpy"
        return self._paths_text(model_path, getattr(self.problem, "condensing_path", "sparse"))

    def _terminal(self, x_ref, u_ss, p):
        if self.settings.terminal == "stage":
            return self.Q
        Ad, Bd, _ = self.model.discrete_linearization(x_ref, u_ss, p, self.dt)
        try:
            P, _ = dare_terminal_weight(Ad, Bd, self.Q, self.R)
            return P
        except (np.linalg.LinAlgError, ValueError):
            return self.Q

    def __call__(self, t, eta, nu):
        with blas_single_thread():
            return self._step(t, eta, nu)

    def _step(self, t, eta, nu):
        t0 = time.perf_counter()
        s = self.settings
        x_v = state_from(eta, nu)
        p = self.estimator.update(x_v)
        x_ref_v = self.reference(t, x_v)
        a = self.outputs.now()
        x = self.model.augment(x_v, a)
        lin = model = None
        if self._model_fn is not None:
            model = self._compiled_model(x, p, x_ref_v)
        if model is not None:
            u_ss = model[3]
        elif self._linearization_due():
            lin, u_ss = self.model.linearize_with_steady_input(x, self.u_prev, p, x_ref_v)
        else:
            u_ss = self.model.steady_input(x_ref_v, p)
        u_ss = np.clip(u_ss, self.u_min, self.u_max) if s.steady_input_target else np.zeros(self.input_map.n_u)
        x_ref = self.model.augment(x_ref_v, u_ss[self.model.lagged])
        if not self._terminal_ready or s.terminal_update == "every_step":
            self.problem.set_terminal_weight(self._terminal(x_ref, u_ss, p))
            self._terminal_ready = True
        Ad, Bd, cd, fresh = (*model[:3], True) if model is not None else self._discrete_model(x, p, lin)
        # OSQP prints some errors whatever its verbose setting; the dense solvers print nothing
        with captured_if(self._prints) as printed:
            t_update = time.perf_counter()
            self.problem.update(Ad, Bd, cd, x, x_ref, u_ss, self.u_prev, update_matrices=fresh)
            t_update = time.perf_counter() - t_update
            sol = self.problem.solve(shift_warm_start=s.warm_start == "shift")
        over_time = s.fallback.max_solve_time > 0 and sol.solve_time > s.fallback.max_solve_time
        if self.fail_next > 0:
            self.fail_next -= 1
            sol.ok, sol.status = False, "forced failure"
        nu_r = relative_velocity(x_v, p)
        u, status = self.fallback.choose(sol.ok and not over_time, sol.u, x_v, x_ref_v, nu_r, self.input_map,
                                         self.u_min, self.u_max, self.u_prev, self.du_step)
        tau = self.input_map.wrench_numpy(self.outputs.sent(a, u), nu_r)
        self.u_prev = u
        self.estimator.applied(tau)
        self._k += 1
        info = ControllerInfo(
            status=status, solve_time=time.perf_counter() - t0, cost=sol.cost,
            predicted_eta=sol.x[1:, :6] if sol.ok else None,
            extra={"solver_status": sol.status, "iterations": sol.iterations, "qp_time": sol.solve_time,
                   "qp_update_time": t_update, "solver_messages": printed.text, "pipeline": self._pipeline(model),
                   "slack_max": sol.slack_max, "u": u, "reference": x_ref_v,
                   "current_estimate_n": p[0:3].copy(), "disturbance_estimate_b": p[6:12].copy(),
                   "actuator_outputs": a,
                   "wrench_model_b": np.asarray(tau, float)})
        return input_command(self.input_map, u, tau), info


# ==================================================== seed 003's controller
@dataclass(frozen=True)
class Seed003Settings:
    """Seed 003's control system: PID for speed, roll and depth; Delta-u MPC for heading.

    The MPC acts on the states (v, r, psi) linearized at the cruise speed, output psi,
    input an equivalent rudder angle delta (rad) making the yaw moment
    N = ``yaw_moment_per_rad`` delta (default: two fins of lift constant 9.87 N/(rad (m/s)^2)
    at 1.5 m/s and 0.4 m aft, 2 x 9.87 x 1.5^2 x 0.4 = 17.8 N m/rad), so that R_bar has the
    seed's units. Np, Nc: prediction and control horizons (steps of the control period).

    ``prediction_model``: "hull_fins" adds to the hull's linearization the plant's
    actuators linearized at the trim (:mod:`uwsim.controllers.fin_linearization`): the
    fins' lift from the sway and yaw rate at zero fin angle, and the wrench that the
    scenario's ``allocator`` makes of the commanded yaw moment; "hull_fins_servo" (default)
    also makes the rudder angle a state through the fins' servo lag (the largest fin time
    constant), predicted from the controller's own commands; "hull" is the bare hull (the
    fins as an ideal yaw moment), whose discrete model is unstable (eigenvalue 1.048).
    """

    pid: LauvPidSettings = LauvPidSettings(speed=1.5, depth=11.0)
    prediction_horizon: Annotated[int, Positive()] = 37
    control_horizon: Annotated[int, Positive()] = 4
    r_bar: Annotated[float, Positive()] = 20.0
    yaw_moment_per_rad: Annotated[float, Positive()] = 17.8
    rudder_max_deg: Annotated[float, Positive()] = 25.0
    rudder_rate_max_deg: Annotated[float, Positive()] = 60.0
    follow_targets: bool = False
    heading_deg: float = 0.0
    prediction_model: Literal["hull", "hull_fins", "hull_fins_servo"] = "hull_fins_servo"
    allocator: Literal["qp", "pinv"] = "qp"

    def __post_init__(self):
        if self.control_horizon > self.prediction_horizon:
            raise ConfigError(f"control_horizon = {self.control_horizon} exceeds prediction_horizon = "
                              f"{self.prediction_horizon} (Nc <= Np)", field="control_horizon")


class LauvSeed003Controller:
    """PID loops of :class:`LauvPidController` except heading, which a :class:`DeltaUMPC` steers."""

    def __init__(self, settings: Seed003Settings = Seed003Settings()):
        self.settings = settings
        pid = settings.pid
        self.pid = LauvPidController(LauvPidSettings(**{**pid.__dict__, "follow_targets": settings.follow_targets,
                                                        "heading_deg": settings.heading_deg}))

    def reset(self, context: ControlContext) -> None:
        s = self.settings
        self.pid.reset(context)
        self.dt = float(context.dt)
        model = PredictionModel(context.params)
        x_trim = np.zeros(NX)
        x_trim[2], x_trim[6] = s.pid.depth, s.pid.speed
        u_trim = model.steady_input(x_trim, np.zeros(12))
        lin = model.linearize(x_trim, u_trim, np.zeros(12))
        idx = [7, 11, 5]  # v, r, psi
        A = lin.A[np.ix_(idx, idx)]
        B = lin.B[idx, 5:6] * s.yaw_moment_per_rad
        fins = getattr(context.actuators, "fins", ())
        if s.prediction_model != "hull" and fins:
            A, B = self._with_actuators(lin, idx, x_trim, u_trim, context.actuators)
        self.servo_tau = max(f.time_constant for f in fins) if s.prediction_model == "hull_fins_servo" and fins else 0.0
        if self.servo_tau > 0:  # delta' = (delta_c - delta) / tau: the rudder angle becomes a state
            A = np.block([[A, B], [np.zeros((1, 3)), -np.ones((1, 1)) / self.servo_tau]])
            B = np.vstack([np.zeros((3, 1)), [[1.0 / self.servo_tau]]])
        Am, Bm, _ = discretize_zoh(A, B, None, self.dt)
        self.Am, self.Bm = Am, Bm
        self.Cm = np.eye(1, A.shape[0], 2)  # psi
        self.servo_a = math.exp(-self.dt / self.servo_tau) if self.servo_tau > 0 else 0.0
        self.delta_servo = 0.0  # the lagged rudder angle the model predicts (rad)
        dmax = math.radians(s.rudder_rate_max_deg) * self.dt
        self.mpc = DeltaUMPC(Am, Bm, self.Cm, s.prediction_horizon, s.control_horizon, s.r_bar,
                             u_min=-math.radians(s.rudder_max_deg), u_max=math.radians(s.rudder_max_deg),
                             du_min=-dmax, du_max=dmax)
        self.delta = 0.0
        self.x_m_prev = None

    def _with_actuators(self, lin, idx, x_trim, u_trim, actuators):
        """(A, B) of (v, r, psi) with the actuators' wrench linearized at the trim:
        x' = A_h x + B_h tau, tau = tau0 + J_nu nu_r + J_tau (N e_6) gives A = A_h + B_h J_nu
        (on the v, r columns) and B = B_h J_tau e_6 yaw_moment_per_rad."""
        from ..plant.allocation import ActuatorAllocator
        from .fin_linearization import actuator_jacobians

        nu_r0, tau0 = x_trim[6:12], u_trim[:6]
        J_nu, J_tau = actuator_jacobians(actuators, ActuatorAllocator(actuators, self.settings.allocator),
                                         nu_r0, tau0)
        B_h = lin.B[idx, :6]
        A = lin.A[np.ix_(idx, idx)].copy()
        A[:, :2] += B_h @ J_nu[:, [1, 5]]
        B = B_h @ J_tau[:, 5:6] * self.settings.yaw_moment_per_rad
        return A, B

    def __call__(self, t, eta, nu):
        t0 = time.perf_counter()
        x = state_from(eta, nu)
        x_ref = self.pid.reference(t, x)
        cmd = self.pid.track(x, x_ref)
        x_m = np.array([nu[1], nu[5], eta[5]] + ([self.delta_servo] if self.servo_tau > 0 else []))
        y = eta[5]
        if self.x_m_prev is None:
            self.x_m_prev = x_m.copy()
        dx = x_m - self.x_m_prev
        dx[2] = frames.wrap_angle(dx[2])
        x_aug = np.concatenate([dx, [y]])
        r = y + frames.wrap_angle(x_ref[5] - y)
        with captured() as printed:
            dU, status = self.mpc.solve(x_aug, [r], [self.delta])
        ok = status in ("solved", "solved inaccurate") and np.all(np.isfinite(dU))
        if ok:
            self.delta = float(np.clip(self.delta + dU[0], self.mpc.u_lo[0], self.mpc.u_hi[0]))
        self.x_m_prev = x_m
        self.delta_servo = self.servo_a * self.delta_servo + (1.0 - self.servo_a) * self.delta  # exact ZOH lag
        cmd.wrench_b[5] = self.settings.yaw_moment_per_rad * self.delta
        info = ControllerInfo(status="ok" if ok else "fallback_shift", solve_time=time.perf_counter() - t0,
                              extra={"rudder": self.delta, "delta_u": dU, "reference": x_ref,
                                     "solver_status": status, "solver_messages": printed.text})
        return cmd, info


__all__ = [
    "DeltaUMPC",
    "LauvSeed003Controller",
    "LinearMPCController",
    "LinearMPCProblem",
    "LinearMPCSettings",
    "Seed003Settings",
    "condensed_solution",
    "delta_u_augment",
    "delta_u_closed_form",
    "delta_u_prediction",
    "discrete_masks",
]
