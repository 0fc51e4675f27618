"""The linear MPC QP of :class:`~uwsim.controllers.linear_mpc.LinearMPCProblem`, condensed.

Same problem and objective value (``QPSolution.cost``), the states eliminated.
With x_{k+1} = A_k x_k + B_k u_k + c_k, the stacked states x_1..x_N are

    X = Sx x0 + Su U + Sc = w + Su U      (w = Sx x0 + Sc: the free response),

Su block lower triangular, block (k, j) = A_k .. A_{j+1} B_j. In the inputs U
(scaled by u_scale) the cost is U' H U + 2 g' U + constant with

    H = Su' Qb Su + Rb + D' Rdb D,    g = Su' Qb (w - X_ref) - Rb U_ref - D' Rdb d0,

Qb = blkdiag(Q, .., Q, P_N), Rb = blkdiag(R), Rdb = blkdiag(Rd), D the block
difference matrix (u_k - u_{k-1}) and d0 = [u_prev; 0; ..]. Constraints:
u_min <= U <= u_max, -du_max <= D U - d0 <= du_max, and per soft bound
(state i, stage k = 1..N) one row

    lo - w_k[i] <= Su_k[i] U + a_k - b_k <= hi - w_k[i],   a_k, b_k >= 0,

with the penalty w2 (a^2 + b^2) + w1 (a + b): at the optimum one of a, b is zero
and the other is the sparse problem's slack s (lo - s <= x <= hi + s), so the
problem is the same; it has one row dense in U per bound instead of two (a
cheaper KKT factorization). The slacks are scaled by 1/sqrt(2 w2) inside (their
Hessian entry is 1, like the scaled inputs'), which lets OSQP run without its
own rescaling of the matrices at every update: on the LAUV sequence of
benchmarks/bench_linear_qp.py that rescaling cost ~0.3 ms per update and
raised the median iterations from 4 to 16.

P (the upper triangle of 2 H, slacks' diagonal) and A are set up once on OSQP
with fixed sparsity patterns (the structural nonzeros of Su and H given the
masks of Ad and Bd) and their values updated in place; H's state part is
assembled as Y' Y with Y = blkdiag(F_k) Su and F_k' F_k = 2 Qb_k.
"""

from __future__ import annotations

import math

import numpy as np
import osqp
import scipy.sparse as sp

from .qp import QPSolution, osqp_solve, set_problem_data
from .weights import weight_matrix


def _csc(rows, cols, vals, shape):
    """(matrix, position): the CSC matrix of the triplets and where each triplet is in its data."""
    order = np.lexsort((rows, cols))
    indptr = np.zeros(shape[1] + 1, dtype=np.int64)
    np.add.at(indptr, cols + 1, 1)
    position = np.empty_like(order)
    position[order] = np.arange(order.size)
    return sp.csc_matrix((vals[order], rows[order], np.cumsum(indptr)), shape=shape), position


def _shifted(start: int, N: int, size: int) -> np.ndarray:
    """Indices moving N stages of size entries (from start) one stage forward, the last kept."""
    stage = np.minimum(np.arange(N) + 1, N - 1)
    return (start + stage[:, None] * size + np.arange(size)).ravel()


def _weight_factor(W: np.ndarray) -> np.ndarray:
    """F (rank x nx) with F' F = 2 W, W symmetric positive semidefinite (from its eigenvalues)."""
    lam, V = np.linalg.eigh(0.5 * (W + W.T))
    top = max(float(lam.max()), 0.0)
    if lam.min() < -1e-9 * top:
        raise ValueError("state weights must be positive semidefinite")
    keep = lam > 1e-12 * top
    return np.sqrt(2 * lam[keep])[:, None] * V[:, keep].T


class CondensedMPCProblem:
    """The condensed linear MPC QP (see the module docstring), set up once on OSQP.

    A drop-in replacement for :class:`~uwsim.controllers.linear_mpc.LinearMPCProblem`,
    same arguments and methods; ``QPSolution.x`` is the prediction x0, w + Su U.
    Default OSQP settings: those of LinearMPCProblem, but no OSQP scaling and a
    termination check every 4 iterations (``osqp_settings`` override them).
    """

    def __init__(self, nx, nu, N, Q, R, P, *, Rd=None, u_min=None, u_max=None, du_max=None, soft=(),
                 slack_l2: float = 1e4, slack_l1: float = 1e2, Ad_mask=None, Bd_mask=None,
                 u_scale=None, osqp_settings: dict | None = None):
        set_problem_data(self, nx, nu, N, Q, R, P, Rd, u_min, u_max, du_max, soft, slack_l2, slack_l1,
                          Ad_mask, Bd_mask, u_scale)
        self._slack_scale = 1.0 / math.sqrt(2 * self.slack_l2) if self.slack_l2 > 0 else 1.0
        self.nU = N * nu
        self.n = self.nU + 2 * N * self.ns
        self._build(osqp_settings or {})
        self._z = None

    # ------------------------------------------------------------------ build
    def _su_pattern(self) -> np.ndarray:
        """Structural nonzeros of Su (N nx, N nu): block (k, j) ~ mask(Ad)^(k-j) mask(Bd), j <= k."""
        nx, nu, N = self.nx, self.nu, self.N
        power = np.eye(nx, dtype=bool)
        pattern = np.zeros((N, nx, N, nu), bool)
        for d in range(N):  # power = the pattern of Ad^d
            pattern[np.arange(d, N), :, np.arange(N - d), :] = (power.astype(float) @ self.Bd_mask) > 0
            power = (power.astype(float) @ self.Ad_mask) > 0
        return pattern.reshape(N * nx, N * nu)

    def _build(self, settings):
        nx, nu, N, ns, nU, n = self.nx, self.nu, self.N, self.ns, self.nU, self.n
        # _pred[k] = [[w_k, 1], [Su_k', 0]] (1 + nU, nx + 1): the free response and input columns
        # of x_{k+1} in homogeneous coordinates, so that one product per stage advances both;
        # _pred_B views the diagonal blocks B_k' of Su'; the blocks right of them stay zero
        self._pred = np.zeros((N, 1 + nU, nx + 1))
        self._pred[:, 0, nx] = 1.0
        st = self._pred.strides
        self._pred_B = np.lib.stride_tricks.as_strided(
            self._pred[:, 1:], shape=(N, nu, nx), strides=(st[0] + nu * st[1], st[1], st[2]))
        self._M = np.zeros((N, nx + 1, nx + 1))  # the stages' [[Ad', 0], [cd', 1]] (Ad masked)
        self._M[:, nx, nx] = 1.0
        self._x0_h = np.ones(nx + 1)  # [x0, 1]
        self._stage_factor = _weight_factor(self.Q)
        self.set_terminal_weight(self.P_N)

        # P: 2 (Rb + D' Rdb D) + Y' Y on the pattern of H's upper triangle, then the slacks
        R_, Rd_ = self._R, self._Rd
        H_const = np.zeros((N, nu, N, nu))
        for k in range(N):
            H_const[k, :, k, :] = 2 * (R_ + (2.0 if k < N - 1 else 1.0) * Rd_)
            if k < N - 1:
                H_const[k, :, k + 1, :] = -2 * Rd_
                H_const[k + 1, :, k, :] = -2 * Rd_.T
        H_const = H_const.reshape(nU, nU)
        su = self._su_pattern()
        Q_pattern = np.zeros((N, nx, nx))
        Q_pattern[:] = self.Q != 0
        Q_pattern[-1] = 1.0  # P_N may change (set_terminal_weight): all of it
        QSu = np.matmul(Q_pattern, su.reshape(N, nx, nU).astype(float)).reshape(N * nx, nU)
        H_pattern = (su.astype(float).T @ QSu > 0) | (H_const != 0) | np.eye(nU, dtype=bool)
        hi, hj = np.nonzero(np.triu(H_pattern))
        n_slack = n - nU
        sigma = self._slack_scale
        P, position = _csc(np.r_[hi, nU:n], np.r_[hj, nU:n],
                           np.r_[H_const[hi, hj], np.full(n_slack, 2 * self.slack_l2 * sigma**2)], (n, n))
        self._Px = P.data.copy()
        self._nPu = hi.size  # H's entries come first in P's data (the slack columns are last)
        self._P_const = self._Px[:hi.size].copy()
        self._P_from_H = np.empty(hi.size, dtype=np.int64)
        self._P_from_H[position[:hi.size]] = hi * nU + hj
        self._H = np.zeros((nU, nU))

        # A: input box (identity), input rate (D); per soft bound the row [Su_k[i], sigma, -sigma]
        # (sigma the slack scale), and a >= 0, b >= 0
        rows, cols, vals = [np.arange(nU)], [np.arange(nU)], [np.ones(nU)]
        m = nU
        self.r_u = slice(0, nU)
        self.r_du = None
        if self.du_max is not None:
            self.r_du = slice(m, m + nU)
            rows += [m + np.arange(nU), m + np.arange(nu, nU)]
            cols += [np.arange(nU), np.arange(nU - nu)]
            vals += [np.ones(nU), -np.ones(nU - nu)]
            m += nU
        self.r_soft = slice(m, m + 3 * N * ns)
        stage = np.repeat(np.arange(N), ns)
        state = np.tile(np.array([i for i, _, _ in self.soft], dtype=np.int64), N)
        bi, bj = np.nonzero(su[stage * nx + state])  # (soft bound, column) of its Su entries
        first_su = sum(r.size for r in rows)
        bound_row = m + 3 * np.arange(N * ns)
        a_col = nU + 2 * np.arange(N * ns)
        ones = np.ones(N * ns)
        rows += [bound_row[bi], bound_row, bound_row, bound_row + 1, bound_row + 2]
        cols += [bj, a_col, a_col + 1, a_col, a_col + 1]
        vals += [np.zeros(bi.size), sigma * ones, -sigma * ones, ones, ones]
        m += 3 * N * ns
        self.m = m
        A, position = _csc(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), (m, n))
        self._Ax = A.data.copy()
        self._A_su_pos = position[first_su:first_su + bi.size]
        self._A_from_pred = (stage[bi] * (1 + nU) + 1 + bj) * (nx + 1) + state[bi]  # Su_k[i] in _pred
        self._soft_w_from_pred = stage * (1 + nU) * (nx + 1) + state  # w_k[i] in _pred

        l = np.full(m, -np.inf)
        u = np.full(m, np.inf)
        l[self.r_u] = np.tile(self.u_min / self.u_scale, N)
        u[self.r_u] = np.tile(self.u_max / self.u_scale, N)
        if self.r_du is not None:
            l[self.r_du] = np.tile(-self.du_max / self.u_scale, N)
            u[self.r_du] = np.tile(self.du_max / self.u_scale, N)
        l[bound_row + 1] = l[bound_row + 2] = 0.0
        self._soft_lo = np.tile([lo for _, lo, _ in self.soft], N)
        self._soft_hi = np.tile([hi for _, _, hi in self.soft], N)
        self._l, self._u = l, u  # (OSQP's interface clips the infinities)
        self._z_shift = np.r_[_shifted(0, N, nu), _shifted(nU, N, 2 * ns)].astype(np.int64)
        self._y_shift = np.r_[_shifted(0, N, nu), _shifted(m - 3 * N * ns, N, 3 * ns)].astype(np.int64)
        if self.r_du is not None:
            self._y_shift = np.r_[self._y_shift[:nU], _shifted(nU, N, nu), self._y_shift[nU:]]
        self._v = np.ones(1 + nU)  # [1, U], X = v' _pred
        self._q = np.zeros(n)
        self._q[nU:] = self.slack_l1 * sigma
        defaults = dict(verbose=False, eps_abs=1e-5, eps_rel=1e-5, max_iter=4000, polishing=False,
                        warm_starting=True, scaling=0, check_termination=4, adaptive_rho_interval=25)
        defaults.update(settings)
        self.solver = osqp.OSQP()
        self.solver.setup(P, self._q, A, self._l, self._u, **defaults)
        self.setup_count = 1

    # ----------------------------------------------------------------- update
    def set_terminal_weight(self, P_N: np.ndarray):
        """Change the terminal weight; it enters H and g at the next :meth:`update`."""
        self.P_N = weight_matrix(P_N, self.nx)
        self._terminal_factor = _weight_factor(self.P_N)
        rows = (self.N - 1) * self._stage_factor.shape[0] + self._terminal_factor.shape[0]
        self._Y = np.zeros((rows, self.nU))  # blkdiag(F_k) Su
        self._Fe = np.zeros(rows)  # blkdiag(F_k) (w - X_ref)
        self._hessian_stale = True

    def _predict(self, new_model: bool):
        """Stage by stage [w_k, Su_k] = A_k [w_{k-1}, Su_{k-1}] + [c_k, B_k] (only w if not new_model)."""
        pred, M = self._pred, self._M
        np.dot(self._x0_h, M[0], out=pred[0, 0])
        for k in range(1, self.N):
            rows = 1 + k * self.nu if new_model else 1
            np.dot(pred[k - 1, :rows], M[k], out=pred[k, :rows])

    def _hessian(self):
        """P's input block 2 H = Y' Y + 2 (Rb + D' Rdb D), Y = blkdiag(F_k) Su, into Px."""
        N, nU = self.N, self.nU
        F, F_N, Y = self._stage_factor, self._terminal_factor, self._Y
        SuT = self._pred[:, 1:, :-1]
        r = (N - 1) * F.shape[0]
        np.matmul(F, SuT[:N - 1].transpose(0, 2, 1), out=Y[:r].reshape(N - 1, F.shape[0], nU))
        np.dot(F_N, SuT[N - 1].T, out=Y[r:])
        np.matmul(Y.T, Y, out=self._H)
        P_u = self._Px[:self._nPu]
        np.take(self._H, self._P_from_H, out=P_u)
        P_u += self._P_const
        self._hessian_stale = False

    def update(self, Ad, Bd, cd, x0, x_ref, u_ref, u_prev, update_matrices: bool = True):
        """Write one step's data into the QP (in place).

        Ad, Bd, cd: one discrete model for the whole horizon, or sequences of N.
        x_ref: (nx,) or (N + 1, nx); u_ref: (nu,) or (N, nu); u_prev: the applied input.
        update_matrices=False keeps Ad and Bd (so Su, H and A) as they are: only q, l, u
        change (through w, with the new x0 and cd).
        """
        nx, nu, N, nU = self.nx, self.nu, self.N, self.nU
        S = self.u_scale
        if update_matrices:
            self._M[:, :nx, :nx] = np.swapaxes(np.where(self.Ad_mask, Ad, 0.0), -1, -2)
            self._pred_B[:] = np.swapaxes(np.where(self.Bd_mask, Bd, 0.0) * S, -1, -2)
        self._M[:, nx, :nx] = cd
        x0 = np.array(x0, float)
        self._x0_h[:nx] = x0
        self._predict(update_matrices)
        new_hessian = update_matrices or self._hessian_stale
        if new_hessian:
            self._hessian()
        X_ref = np.broadcast_to(np.asarray(x_ref, float), (N + 1, nx))
        U_ref = np.broadcast_to(np.asarray(u_ref, float) / S, (N, nu))
        u_prev = np.asarray(u_prev, float) / S
        e = self._pred[:, 0, :nx] - X_ref[1:]
        F, F_N, Fe = self._stage_factor, self._terminal_factor, self._Fe
        r = (N - 1) * F.shape[0]
        np.matmul(e[:N - 1], F.T, out=Fe[:r].reshape(N - 1, F.shape[0]))
        np.dot(F_N, e[N - 1], out=Fe[r:])
        q = self._q
        np.dot(self._Y.T, Fe, out=q[:nU])  # 2 Su' Qb (w - X_ref)
        q_u = q[:nU].reshape(N, nu)
        RU = U_ref @ self._R
        q_u -= 2 * RU
        q_u[0] -= 2 * self._Rd @ u_prev
        # the terms without z: |w - X_ref|_Qb^2 + |U_ref|_Rb^2 + |u_prev|_Rd^2
        self._cost_constant = 0.5 * float(Fe @ Fe) + float(np.vdot(U_ref, RU)) + float(u_prev @ self._Rd @ u_prev)
        l, u = self._l, self._u
        if self.r_du is not None:
            s = self.r_du.start
            l[s:s + nu] = u_prev - self.du_max / S
            u[s:s + nu] = u_prev + self.du_max / S
        if self.ns:
            w = self._pred.ravel()[self._soft_w_from_pred]
            soft = self.r_soft
            l[soft.start:soft.stop:3] = self._soft_lo - w
            u[soft.start:soft.stop:3] = self._soft_hi - w
        self._x0 = x0
        if update_matrices:
            self._Ax[self._A_su_pos] = self._pred.ravel()[self._A_from_pred]
            self.solver.update(q=q, l=l, u=u, Px=self._Px, Ax=self._Ax)
        elif new_hessian:
            self.solver.update(q=q, l=l, u=u, Px=self._Px)
        else:
            self.solver.update(q=q, l=l, u=u)

    def warm_start_shifted(self):
        """Warm start from the previous solution moved one step forward (primal and dual)."""
        if self._z is not None:
            self.solver.warm_start(x=self._z[self._z_shift], y=self._y[self._y_shift])

    def solve(self, shift_warm_start: bool = True) -> QPSolution:
        if shift_warm_start:
            self.warm_start_shifted()
        res, elapsed, status, ok = osqp_solve(self.solver)
        nx, nu, N, nU = self.nx, self.nu, self.N, self.nU
        if ok:
            self._z, self._y = np.array(res.x), np.array(res.y)
            X = np.empty((N + 1, nx))
            X[0] = self._x0
            self._v[1:] = self._z[:nU]
            X[1:] = self._v @ self._pred[:, :, :nx]
            slack = self._slack_scale * float(self._z[nU:].max()) if self.ns else 0.0
            U = self._z[:nU].reshape(N, nu) * self.u_scale
            cost = float(res.info.obj_val) + self._cost_constant
        else:
            X, U, slack, cost = np.full((N + 1, nx), np.nan), np.full((N, nu), np.nan), math.nan, math.nan
        return QPSolution(ok, status, U, X, cost, int(res.info.iter), elapsed, slack)


__all__ = ["CondensedMPCProblem"]
