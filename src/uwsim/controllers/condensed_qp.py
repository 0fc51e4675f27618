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

With one model for the horizon (the linear MPC controller's case) the condensing runs as
generated C by default (:func:`condensing_function`: the backward condensing, H's block
(i, j) = Phi_{j-i}' S_{j+1} B from a Riccati-like sweep S); numpy (below) is the fallback
and the path for model sequences.

P (the upper triangle of 2 H, slacks' diagonal) and A are set up once on OSQP
with fixed sparsity patterns (the structural nonzeros of Su and H given the
masks of Ad and Bd) and their values updated in place; H's state part is
assembled as Y' Y with Y = blkdiag(F_k) Su and F_k' F_k = 2 Qb_k.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sp

from .codegen import CompiledFunction, built, from_build
from .dense_qp import SOLVERS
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


def _kernels(nx: int, nu: int):
    """SX kernels of the condensing, each generated once as straight-line C and called per stage:
    Ad P (the next Phi) and W + Ad' S Ad (symmetric, computed from its lower triangle)."""
    Ad, P = ca.SX.sym("Ad", nx, nx), ca.SX.sym("P", nx, nu)
    S, W = ca.SX.sym("S", nx, nx), ca.SX.sym("W", nx, nx)
    riccati = ca.tril(W + Ad.T @ (S @ Ad))
    return (ca.Function(f"cond_phi_{nx}_{nu}", [Ad, P], [Ad @ P]),
            ca.Function(f"cond_riccati_{nx}", [Ad, S, W], [ca.tril2symm(riccati)]))


def condensing_function(nx: int, nu: int, N: int, hessian: bool = True) -> ca.Function:
    """The LTI condensing for code generation: (Ad, B, cd, x0, X_ref, Q, P_N) ->
    (T_t, q_x, e_cost, W, Phi) with B = Bd (masked, scaled), X_ref (nx x N) the references
    of x_1..x_N, and

        Phi = [Phi_0 .. Phi_{N-1}], Phi_m = Ad^m B (Su's block (k, j) is Phi_{k-j}, j <= k),
        W = [w_1 .. w_N], the free response (w_{k+1} = Ad w_k + cd, w_0 = x0),
        H_x = Su' 2 Qb Su, q_x = Su' 2 Qb e, e_cost = e' Qb e,  e = w - X_ref,

    Qb = blkdiag(Q, .., Q, P_N). The backward condensing for one model: with the Riccati-like
    sweep S_N = 2 P_N, S_k = 2 Q + Ad' S_{k+1} Ad and T_j = S_{j+1} B, H_x's block (i, j),
    i <= j, is Phi_{j-i}' T_j: this function returns T_t = [T_0 .. T_{N-1}]' (N products of
    nx^3 in the sweep), the caller the blocks, all at once as Phi' T (one BLAS product of
    N nu x nx by nx x N nu: 2.5x the N^2 / 2 block products' flops, but ~4x their speed in
    the generated scalar code; see :func:`_hessian_from_products`). q_x by the adjoint
    recursion lambda_N = 2 P_N e_N, lambda_k = 2 Q e_k + Ad' lambda_{k+1}, q_j = B' lambda_{j+1}.
    ``hessian = False``: the same without T_t (and without the sweep).
    """
    phi_step, riccati = _kernels(nx, nu)
    Ad, B, cd, x0 = ca.MX.sym("Ad", nx, nx), ca.MX.sym("B", nx, nu), ca.MX.sym("cd", nx), ca.MX.sym("x0", nx)
    X_ref, Q, P_N = ca.MX.sym("X_ref", nx, N), ca.MX.sym("Q", nx, nx), ca.MX.sym("P_N", nx, nx)
    Phi = [B]
    for _ in range(N - 1):
        Phi.append(phi_step(Ad, Phi[-1]))
    w, x = [], x0
    for _ in range(N):
        x = Ad @ x + cd
        w.append(x)
    Q2, P2 = 2 * Q, 2 * P_N
    e = [w[k] - X_ref[:, k] for k in range(N)]
    weighted = [Q2 @ e[k] for k in range(N - 1)] + [P2 @ e[N - 1]]
    lam, q = weighted[N - 1], [None] * N
    q[N - 1] = B.T @ lam
    for k in range(N - 2, -1, -1):
        lam = weighted[k] + Ad.T @ lam
        q[k] = B.T @ lam
    e_cost = 0.5 * sum(ca.dot(e[k], weighted[k]) for k in range(N))
    names_out = ["q_x", "e_cost", "W", "Phi"]
    outputs = [ca.vertcat(*q), e_cost, ca.horzcat(*w), ca.horzcat(*Phi)]
    if hessian:
        S, BT = P2, B.T  # S_{j+1}, j from N - 1 down
        T_rows = [None] * N  # T_j' = B' S_{j+1} (S symmetric)
        for j in range(N - 1, -1, -1):
            T_rows[j] = BT @ S
            if j > 0:
                S = riccati(Ad, S, Q2)
        names_out.insert(0, "T_t")
        outputs.insert(0, ca.vertcat(*T_rows))
    name = f"condensing_{nx}_{nu}_{N}" + ("" if hessian else "_vectors")
    return ca.Function(name, [Ad, B, cd, x0, X_ref, Q, P_N], outputs,
                       ["Ad", "B", "cd", "x0", "X_ref", "Q", "P_N"], names_out)


def _hessian_from_products(nu: int, N: int) -> np.ndarray:
    """(N nu, N nu) indices into G = Phi' T (row-major; :func:`condensing_function`) of each entry
    of H_x: H's block (i, j), i <= j, is G's block (j - i, j); below the diagonal, the transpose."""
    I, J = np.indices((N * nu, N * nu))
    I, J = np.minimum(I, J), np.maximum(I, J)  # (the upper triangle's entry, by symmetry)
    i, r, j, c = I // nu, I % nu, J // nu, J % nu
    return ((j - i) * nu + r) * (N * nu) + j * nu + c


def prediction_function(nx: int, nu: int, N: int) -> ca.Function:
    """(Ad, B, cd, x0, U) -> X = [x_1 .. x_N] (nx x N), x_{k+1} = Ad x_k + B u_k + cd, U (nu x N)."""
    Ad, B, cd, x0 = ca.MX.sym("Ad", nx, nx), ca.MX.sym("B", nx, nu), ca.MX.sym("cd", nx), ca.MX.sym("x0", nx)
    U = ca.MX.sym("U", nu, N)
    X, x = [], x0
    for k in range(N):
        x = Ad @ x + B @ U[:, k] + cd
        X.append(x)
    return ca.Function(f"condensed_prediction_{nx}_{nu}_{N}", [Ad, B, cd, x0, U], [ca.horzcat(*X)],
                       ["Ad", "B", "cd", "x0", "U"], ["X"])


@functools.lru_cache(maxsize=None)
def _condensing_builds(nx: int, nu: int, N: int):
    return tuple(built(fn) for fn in (condensing_function(nx, nu, N), condensing_function(nx, nu, N, hessian=False),
                                      prediction_function(nx, nu, N)))


def compiled_condensing(nx: int, nu: int, N: int) -> tuple[CompiledFunction, CompiledFunction, CompiledFunction]:
    """(the condensing with H, without H, the prediction): :func:`condensing_function` and
    :func:`prediction_function` compiled (:mod:`uwsim.controllers.codegen`; generated and built
    once per size and machine, loaded once per process), each with its own buffers."""
    return tuple(from_build(*build) for build in _condensing_builds(nx, nu, N))


def _share_condensing_inputs(condense: CompiledFunction, condense_vectors: CompiledFunction,
                             expand: CompiledFunction) -> None:
    """Make the three compiled functions of :func:`compiled_condensing` read ``condense``'s
    input buffers: the condensing without H all seven (Ad, B, cd, x0, X_ref, Q, P_N), the
    prediction the first four (Ad, B, cd, x0), so that each input is written once."""
    for i, buffer in enumerate(condense.inputs):
        condense_vectors.share_input(i, buffer)
        if i < 4:
            expand.share_input(i, buffer)


class CondensedMPCProblem:
    """The condensed linear MPC QP (see the module docstring), set up once on OSQP.

    A drop-in replacement for :class:`~uwsim.controllers.linear_mpc.LinearMPCProblem`,
    same arguments and methods; ``QPSolution.x`` is the prediction x0, w + Su U.
    Default OSQP settings: those of LinearMPCProblem, but no OSQP scaling and a
    termination check every 4 iterations (``osqp_settings`` override them).

    ``qp_solver``: "osqp" (the sparse KKT form above, updated in place) or a dense solver
    of :data:`uwsim.controllers.dense_qp.SOLVERS` ("daqp", "proxsuite", "piqp", "qpoases")
    on the same problem written densely (bounds on U and the slacks as simple bounds).
    ``codegen`` (off here; on in :class:`~uwsim.controllers.linear_mpc.LinearMPCController`'s
    default): with one model for the whole horizon, the condensing (w, Phi, the sweep's T, q)
    runs as C generated by CasADi (:func:`condensing_function`, the backward condensing, its
    stage kernels straight-line C; without the sweep where the model is kept; the prediction
    by :func:`prediction_function`), built on first use and cached (:mod:`uwsim.controllers.codegen`;
    the three build in ~4 s), and H's blocks Phi_{j-i}' T_j come from one BLAS product;
    :attr:`condensing_path` says "compiled", or "casadi" where no C compiler is found (CasADi
    evaluates the same functions; :attr:`codegen_path` and :attr:`codegen_reason` say which
    one model will take); a sequence of models takes the numpy path ("numpy"). Same QP to
    rounding (tests/test_condensed_qp.py). On the LAUV (12 states, 6 inputs, N = 20) the
    generated function takes ~36 us a call (warm), the compiled condensing ~0.1 ms inside a
    control step against ~0.25 ms for numpy's, the whole QP update 0.44x
    (benchmarks/bench_linear_mpc.py).

    With one model for the horizon the numpy path assembles H from Su's block Toeplitz
    structure (:meth:`_hessian_lti`, N^2 instead of N^3 block products; ``structured_hessian
    = False`` takes the general Y' Y of a model sequence instead, for comparison).
    """

    def __init__(self, nx, nu, N, Q, R, P, *, Rd=None, u_min=None, u_max=None, du_max=None, soft=(),
                 slack_l2: float = 1e4, slack_l1: float = 1e2, Ad_mask=None, Bd_mask=None,
                 u_scale=None, osqp_settings: dict | None = None, qp_solver: str = "osqp", codegen: bool = False):
        set_problem_data(self, nx, nu, N, Q, R, P, Rd, u_min, u_max, du_max, soft, slack_l2, slack_l1,
                          Ad_mask, Bd_mask, u_scale)
        if qp_solver != "osqp" and qp_solver not in SOLVERS:
            raise ValueError(f"unknown qp_solver {qp_solver!r}: osqp or one of {sorted(SOLVERS)}")
        self._slack_scale = 1.0 / math.sqrt(2 * self.slack_l2) if self.slack_l2 > 0 else 1.0
        self.nU = N * nu
        self.n = self.nU + 2 * N * self.ns
        self._condense = None
        self.structured_hessian = True  # one model: H from Su's Toeplitz blocks; False: Y' Y always
        self._build(osqp_settings or {})
        self.qp_solver = qp_solver
        self._dense = None if qp_solver == "osqp" else SOLVERS[qp_solver]()
        if self._dense is not None:
            self._build_dense()
        if codegen:
            self._condense, self._condense_vectors, self._expand = compiled_condensing(nx, nu, N)
            _share_condensing_inputs(self._condense, self._condense_vectors, self._expand)
            self._condense.inputs[5][...] = self.Q
            self._condense.inputs[6][...] = self.P_N
            self._H_from_products = _hessian_from_products(nu, N).ravel()
            self._G = np.empty((self.nU, self.nU))  # Phi' T
        self._Ad_outside, self._Bd_outside = ~self.Ad_mask, ~self.Bd_mask
        # the condensing of one model: "compiled", "casadi" (no C compiler) or "numpy" (codegen off)
        self.codegen_path = self._condense.path if codegen else "numpy"
        self.codegen_reason = self._condense.reason if codegen else "codegen off"
        self._model_compiled = False  # whether the compiled condensing took the last new model
        self.condensing_path = "numpy"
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
        self._H_const = H_const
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
        self._soft_w_from_W = stage * nx + state  # w_k[i] in W (nx x N, column-major)
        # Su_k[i] in Phi (nx x N nu, column-major): Su's block (k, j) is Phi_{k-j}
        self._soft_su_from_Phi = ((stage[bi] - bj // nu) * nu + bj % nu) * nx + state[bi]
        self._soft_entries = ((bound_row[bi] - self.r_soft.start) // 3, bj)  # (soft bound, column) of Su's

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
        if self._condense is not None:
            self._condense.inputs[6][...] = self.P_N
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
        self._write_hessian()

    def _hessian_lti(self):
        """:meth:`_hessian` for one model over the horizon, from Su's block Toeplitz structure:
        Su's block (k, j) is Phi_{k-j} = Ad^{k-j} B, so H's block (i, j) is

            sum_{t = 0}^{min(a, b)} G[a - t, b - t]  +  G_N[N-1-i, N-1-j],   a = N-2-i, b = N-2-j,

        G[a, b] = Phi_a' 2Q Phi_b (a, b < N - 1), G_N[a, b] = Phi_a' 2P_N Phi_b (the first sum
        absent in row or column N - 1): :func:`condensing_function`'s prefix sums along the block
        diagonals, here by log2(N) doubling steps (each adds the sums shifted one block further
        down the diagonal). About N^2 nu^2 (nx + log2 N) operations, against N^3 nu^2 nx for Y' Y."""
        N, nu, nU = self.N, self.nu, self.nU
        Phi_T = self._pred[:, 1:1 + nu, :-1].reshape(nU, self.nx)  # row block m: Phi_m'
        Z, Z_N = Phi_T @ self._stage_factor.T, Phi_T @ self._terminal_factor.T
        H = self._H
        np.matmul(Z_N, Z_N.T, out=H)  # block (a, b): G_N[a, b]
        n = nU - nu  # the stage weight's blocks a, b < N - 1
        S = Z[:n] @ Z[:n].T
        shift = nu
        while shift < n:  # S[a, b] = sum of G[a - t, b - t] over t < 2 shift / nu
            S[shift:, shift:] += S[:-shift, :-shift].copy()
            shift *= 2
        H[nu:, nu:] += S  # at blocks (a + 1, b + 1)
        H4 = H.reshape(N, nu, N, nu)
        H4[...] = H4[::-1, :, ::-1, :].copy()  # blocks (a, b) -> (N-1-a, N-1-b)
        self._write_hessian()

    def _write_hessian(self):
        """P's input block (OSQP's data) from H = Su' 2 Qb Su and the constant part (a dense
        solver takes H itself)."""
        if self._dense is None:
            P_u = self._Px[:self._nPu]
            np.take(self._H, self._P_from_H, out=P_u)
            P_u += self._P_const
        self._hessian_stale = False

    def _condense_numpy(self, Ad, Bd, cd, X_ref, new_model: bool):
        """The condensing in numpy (any model sequence): w, Su into _pred, H into _H; returns
        (q_x = 2 Su' Qb e, e' Qb e) with e = w - X_ref."""
        nx, N = self.nx, self.N
        if new_model:
            self._M[:, :nx, :nx] = np.swapaxes(np.where(self.Ad_mask, Ad, 0.0), -1, -2)
            self._pred_B[:] = np.swapaxes(np.where(self.Bd_mask, Bd, 0.0) * self.u_scale, -1, -2)
        self._M[:, nx, :nx] = cd
        self._predict(new_model)
        if new_model or self._hessian_stale:
            self._hessian_lti() if self.structured_hessian and np.ndim(Ad) == np.ndim(Bd) == 2 else self._hessian()
        e = self._pred[:, 0, :nx] - X_ref[1:]
        F, F_N, Fe = self._stage_factor, self._terminal_factor, self._Fe
        r = (N - 1) * F.shape[0]
        np.matmul(e[:N - 1], F.T, out=Fe[:r].reshape(N - 1, F.shape[0]))
        np.dot(F_N, e[N - 1], out=Fe[r:])
        self._soft_w = self._pred.ravel()[self._soft_w_from_pred]
        self._soft_su = self._pred.ravel()[self._A_from_pred]
        We = np.empty((N, nx))  # the stages' F_k' F_k e_k = 2 W_k e_k
        np.matmul(Fe[:r].reshape(N - 1, F.shape[0]), F, out=We[:N - 1])
        np.dot(F_N.T, Fe[r:], out=We[N - 1])
        q_x = np.tensordot(self._pred[:, 1:, :nx], We, axes=([0, 2], [0, 1]))  # sum_k Su_k' 2 W_k e_k
        return q_x, 0.5 * float(Fe @ Fe)

    def _set_compiled_model(self, Ad, Bd):
        """Ad and B = Bd u_scale, masked, into the compiled functions' (shared) inputs."""
        Ad_in, B_in = self._condense.inputs[:2]
        np.copyto(Ad_in, Ad)
        np.copyto(Ad_in, 0.0, where=self._Ad_outside)
        np.multiply(Bd, self.u_scale, out=B_in)
        np.copyto(B_in, 0.0, where=self._Bd_outside)

    def _condense_compiled(self, Ad, Bd, x0, cd, x_ref, new_model: bool):
        """:meth:`_condense_numpy` for one model, by the compiled :func:`condensing_function`
        (with H where the model or the terminal weight changed, else the one without)."""
        full = new_model or self._hessian_stale
        f = self._condense if full else self._condense_vectors
        if new_model:
            self._set_compiled_model(Ad, Bd)
        f.inputs[2][:] = cd  # (shared with the prediction: see _share_condensing_inputs)
        f.inputs[3][:] = x0
        f.inputs[4].T[...] = x_ref if np.ndim(x_ref) == 1 else np.asarray(x_ref)[1:]  # x_1..x_N's
        outputs = f()
        q_x, e_cost, W, Phi = outputs[-4:]
        if full:
            np.matmul(Phi.T, outputs[0].T, out=self._G)  # (both row-major: BLAS's fastest case)
            # (every index in range by construction: "clip" skips numpy's check, half the time)
            np.take(self._G.reshape(-1), self._H_from_products, out=self._H.reshape(-1), mode="clip")
            self._write_hessian()
        self._soft_w = W.ravel(order="F")[self._soft_w_from_W]
        if new_model:
            self._soft_su = Phi.ravel(order="F")[self._soft_su_from_Phi]
        return q_x, float(e_cost[0])

    def update(self, Ad, Bd, cd, x0, x_ref, u_ref, u_prev, update_matrices: bool = True):
        """Write one step's data into the QP (in place).

        Ad, Bd, cd: one discrete model for the whole horizon, or sequences of N.
        x_ref: (nx,) or (N + 1, nx); u_ref: (nu,) or (N, nu); u_prev: the applied input.
        update_matrices=False keeps Ad and Bd (so Su, H and A) as they are: only q, l, u
        change (through w, with the new x0 and cd).
        """
        nu, N, nU = self.nu, self.N, self.nU
        S = self.u_scale
        x0 = np.array(x0, float)
        new_hessian = update_matrices or self._hessian_stale
        one_model = np.ndim(Ad) == 2 and np.ndim(Bd) == 2 and np.ndim(cd) == 1
        if update_matrices:  # the kept model stays with the path that condensed it
            self._model_compiled = self._condense is not None and one_model
        if self._model_compiled:
            if np.ndim(cd) != 1:
                raise ValueError("update_matrices=False on a model condensed in C takes one cd (nx,), "
                                 "not one per stage")
            self.condensing_path = self._condense.path
            q_x, e_cost = self._condense_compiled(Ad, Bd, x0, cd, x_ref, update_matrices)
        else:
            self.condensing_path = "numpy"
            self._x0_h[:self.nx] = x0
            X_ref = np.broadcast_to(np.asarray(x_ref, float), (N + 1, self.nx))
            q_x, e_cost = self._condense_numpy(Ad, Bd, cd, X_ref, update_matrices)
        U_ref = np.broadcast_to(np.asarray(u_ref, float) / S, (N, nu))
        u_prev = np.asarray(u_prev, float) / S
        q = self._q
        q[:nU] = q_x
        q_u = q[:nU].reshape(N, nu)
        RU = U_ref @ self._R
        q_u -= 2 * RU
        q_u[0] -= 2 * self._Rd @ u_prev
        # the terms without z: |w - X_ref|_Qb^2 + |U_ref|_Rb^2 + |u_prev|_Rd^2
        self._cost_constant = e_cost + float(np.vdot(U_ref, RU)) + float(u_prev @ self._Rd @ u_prev)
        l, u = self._l, self._u
        if self.r_du is not None:
            s = self.r_du.start
            l[s:s + nu] = u_prev - self.du_max / S
            u[s:s + nu] = u_prev + self.du_max / S
        if self.ns:
            soft = self.r_soft
            l[soft.start:soft.stop:3] = self._soft_lo - self._soft_w
            u[soft.start:soft.stop:3] = self._soft_hi - self._soft_w
        self._x0 = x0
        if update_matrices and self.ns:  # the soft bounds' rows of Su
            self._Ax[self._A_su_pos] = self._soft_su
            if self._dense is not None:
                self._dense_A[self._dense_soft] = self._soft_su
        if self._dense is None:  # OSQP: the matrices that changed
            matrices = {"Px": self._Px, "Ax": self._Ax} if update_matrices else {"Px": self._Px} if new_hessian else {}
            self.solver.update(q=q, l=l, u=u, **matrices)

    # ------------------------------------------------------------ dense form
    def _build_dense(self):
        """The dense form for :mod:`uwsim.controllers.dense_qp`: H (n x n), the general rows
        (input rate, soft bounds: their Su part set by :meth:`update`) and the simple bounds."""
        nU, n, N, ns = self.nU, self.n, self.N, self.ns
        self._H_dense = np.eye(n) * (2 * self.slack_l2 * self._slack_scale**2)
        rows = []
        if self.r_du is not None:
            rows.append(np.eye(nU, n) - np.eye(nU, n, k=-self.nu))
        soft = np.zeros((N * ns, n))
        a_col = nU + 2 * np.arange(N * ns)
        soft[np.arange(N * ns), a_col] = self._slack_scale
        soft[np.arange(N * ns), a_col + 1] = -self._slack_scale
        rows.append(soft)
        self._dense_A = np.ascontiguousarray(np.vstack(rows))
        bound, column = self._soft_entries
        self._dense_soft = (bound + (nU if self.r_du is not None else 0), column)
        self._z_lo = np.r_[self._l[self.r_u], np.zeros(n - nU)]
        self._z_hi = np.r_[self._u[self.r_u], np.full(n - nU, np.inf)]
        general = np.r_[np.arange(self.r_du.start, self.r_du.stop) if self.r_du is not None else [],
                        np.arange(self.r_soft.start, self.r_soft.stop, 3)].astype(np.int64)
        self._general_rows = general

    def _solve_dense(self):
        """(ok, status, z, iterations, objective, seconds) of the dense solver on this step's data."""
        H = self._H_dense
        np.add(self._H, self._H_const, out=H[:self.nU, :self.nU])
        rows = self._general_rows
        r = self._dense.solve(H, self._q, self._dense_A, self._z_lo, self._z_hi, self._l[rows], self._u[rows])
        return r.ok, r.status, r.z, r.iterations, r.objective, r.solve_time

    def _solve_osqp(self, shift_warm_start: bool):
        if shift_warm_start:
            self.warm_start_shifted()
        res, elapsed, status, ok = osqp_solve(self.solver)
        if ok:
            self._y = np.array(res.y)
        return ok, status, res.x, int(res.info.iter), float(res.info.obj_val), elapsed

    def warm_start_shifted(self):
        """Warm start from the previous solution moved one step forward (primal and dual)."""
        if self._z is not None:
            self.solver.warm_start(x=self._z[self._z_shift], y=self._y[self._y_shift])

    def _prediction(self) -> np.ndarray:
        """X (N + 1, nx) = [x0; w + Su U] for the solution self._z."""
        nx, N, nU = self.nx, self.N, self.nU
        X = np.empty((N + 1, nx))
        X[0] = self._x0
        if self.condensing_path == "numpy":
            self._v[1:] = self._z[:nU]
            X[1:] = self._v @ self._pred[:, :, :nx]
        else:
            e = self._expand  # (Ad, B, cd, x0 of this step written by the condensing)
            e.inputs[4].T[...] = self._z[:nU].reshape(N, self.nu)
            X[1:] = e()[0].T
        return X

    def solve(self, shift_warm_start: bool = True) -> QPSolution:
        """Solve this step's QP (OSQP warm-started from the shifted solution with
        ``shift_warm_start``; a dense solver warm-starts itself)."""
        if self._dense is not None:
            ok, status, z, iterations, objective, elapsed = self._solve_dense()
        else:
            ok, status, z, iterations, objective, elapsed = self._solve_osqp(shift_warm_start)
        nx, nu, N, nU = self.nx, self.nu, self.N, self.nU
        if ok:
            self._z = np.array(z)
            X = self._prediction()
            slack = self._slack_scale * float(self._z[nU:].max()) if self.ns else 0.0
            U = self._z[:nU].reshape(N, nu) * self.u_scale
            cost = objective + self._cost_constant
        else:
            X, U, slack, cost = np.full((N + 1, nx), np.nan), np.full((N, nu), np.nan), math.nan, math.nan
        return QPSolution(ok, status, U, X, cost, iterations, elapsed, slack)


__all__ = ["CondensedMPCProblem"]
