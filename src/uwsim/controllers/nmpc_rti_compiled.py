"""The NMPC's real-time iteration on one generated C function per QP and a dense QP solver.

``NMPCSettings.solver = "rti_compiled"``: the same Gauss-Newton QP as ``"rti"``
(:class:`uwsim.controllers.nmpc.NMPCProblem`, linearized at the shifted previous solution,
full steps unless ``merit_weight`` asks for a line search, ``sqp_iterations`` QPs a step),
assembled and solved differently. Three generated C functions (:mod:`uwsim.controllers.codegen`,
built on first use and cached) and the QP solver are the only calls a QP makes out of Python:

* ``rti_qp(w, par)``: the shooting nodes' successors F_k and Jacobians A_k, B_k (one stage
  function mapped over the N intervals), the other constraint rows (rate bounds, soft bounds,
  obstacles) with their Jacobian, the cost gradient, and the state deviations eliminated
  through the linearized dynamics (condensing),

      dx_0 = m_0 = x_meas - x_0,   dx_{k+1} = A_k dx_k + B_k du_k + c_k,   c_k = F_k - x_{k+1},

  which leaves the dense QP in dz = (dU, dS, dO) (inputs, slacks, obstacle slacks) that it
  returns: Hessian, gradient, rows and bounds. The state cost must be block diagonal over the
  nodes, W_k (the NMPC's is: Q, P); then, with Phi(k, l) = A_{k-1} .. A_l, the condensing is
  O(N^2) small products (Frison's backward condensing, no (N nx x N nu) matrix formed):

      S_N = W_N,  S_k = W_k + A_k' S_{k+1} A_k                       (Riccati-like sweep)
      H_ij = B_i' Phi(j+1, i+1)' S_{j+1} B_j   (i <= j)              (input-input Hessian)
      lam_N = h_N,  lam_k = h_k + A_k' lam_{k+1},  q_j = B_j' lam_{j+1},  h_k = W_k m_k + g_k
      Z_{N-1} = C_N,  Z_{j-1} = C_j + Z_j A_j,  row block j = Z_j B_j (the rows' x_k-Jacobians C_k)

  with m_k the free response (m_{k+1} = A_k m_k + c_k) and g_k the cost gradient in x_k; the
  small products (S B, A' Y, B' Y, W + A' S A) are SX kernels, A' Y and B' Y mapped over the
  blocks (:meth:`CompiledRTI._block_kernels`);
* the dense QP solved by :mod:`uwsim.controllers.dense_qp` (``dense_qp``: DAQP by default,
  warm-started from its last active set, after a guess: the bounds the linearization point
  sits on (the previous solution's active set, shifted with it) taken as active, one Cholesky
  of the free block; where that point meets the KKT conditions it is the optimum and DAQP is
  not called. proxsuite, PIQP, qpOASES to compare);
* ``rti_expand(w, par, dz, A, B, c)``: the states back from the linearized dynamics;
* ``rti_point(w, par)``: the cost, the shooting gaps and the other rows at a point, for the
  backtracking line search on an L1 merit (:meth:`CompiledRTI.solve`).

The soft bounds and obstacles keep their slacks as QP variables (one per node and bound, as in
the sparse QP): the condensed QP has N nu + N ns + N n_obs variables. Not for the minimum-time
mode (its free final time enters every interval).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..errors import ConfigError
from .codegen import compile_function
from .dense_qp import SOLVERS, DaqpSolver


class CompiledRTI:
    """The RTI steps of one :class:`NMPCProblem` (see the module docstring). ``path``: "compiled"
    (generated C) or "casadi" (no compiler: the same functions evaluated by CasADi);
    ``cost``: the OCP's cost at the last iterate."""

    def __init__(self, problem, F, w, par, J, g, options):
        if problem.min_time:
            raise ConfigError("solver rti_compiled does not take the minimum-time mode; use rti", field="solver")
        solver = options.get("dense_qp", "daqp")
        if solver not in SOLVERS:
            raise ConfigError(f"dense_qp {solver!r} is not one of {sorted(SOLVERS)}", field="dense_qp")
        self.pb = problem
        self.nX = (problem.N + 1) * problem.nx
        self.iterations = int(options.get("iterations", 1))
        weight = options.get("merit_weight")
        self.merit_weight = None if weight is None else float(weight)
        W, Hzz = self._hessian_blocks(J, w, par)
        self.qp_data = compile_function(self._qp_function(F, w, par, J, g, W, Hzz))
        self.expand = compile_function(self._expand_function())
        for i, out in zip((3, 4, 5), self.qp_data.outputs[7:10]):  # A, B, c: read where rti_qp writes them
            self.expand.share_input(i, out)
        self.point = compile_function(self._point_function(F, w, par, J, g))
        functions = (self.qp_data, self.expand, self.point)
        paths = {f.path for f in functions}
        self.path = paths.pop() if len(paths) == 1 else "mixed"
        self.reason = next((f.reason for f in functions if f.reason), "")
        self.qp = DaqpSolver(zero_bound_guess=True) if solver == "daqp" else SOLVERS[solver]()
        self.qp_name = solver
        self.cost = float("nan")

    # ------------------------------------------------------------ build
    def _hessian_blocks(self, J, w, par):
        """The constant Hessian as the nodes' state blocks W_k and the dense (dU, dS, dO) block;
        refuses state-state terms across nodes and state-input cross terms."""
        pb, nX, nx = self.pb, self.nX, self.pb.nx
        H = ca.hessian(J, w)[0]
        if ca.depends_on(H, ca.vertcat(w, par)):
            raise ConfigError("the RTI needs a cost with a constant Hessian (quadratic)", field="solver")
        H = sp.csc_matrix(ca.DM(H).sparse())
        if H[:nX, nX:].count_nonzero():
            raise ConfigError("rti_compiled needs a cost without state-input cross terms", field="solver")
        Hxx = H[:nX, :nX].toarray()
        W = [Hxx[k * nx:(k + 1) * nx, k * nx:(k + 1) * nx] for k in range(pb.N + 1)]
        if np.any(Hxx != sp.block_diag(W).toarray()):
            raise ConfigError("rti_compiled needs a state cost without terms across nodes", field="solver")
        return W, H[nX:, nX:].toarray()

    def _successor(self, F):
        """(x, us, p) -> F(x, u, p) for one interval, us = u / u_scale the scaled input."""
        pb = self.pb
        x, us, p = ca.SX.sym("x", pb.nx), ca.SX.sym("us", pb.nu), ca.SX.sym("p", pb.n_p)
        return ca.Function("rti_successor", [x, us, p], [F(x, ca.DM(pb.u_scale) * us, p)])

    def _stage_function(self, F):
        """(x, us, p) -> (F, dF/dx, dF/dus) for one interval."""
        successor = self._successor(F)
        x, us, p = successor.sx_in()
        xn = successor(x, us, p)
        return ca.Function("rti_stage", [x, us, p], [xn, ca.jacobian(xn, x), ca.jacobian(xn, us)])

    @staticmethod
    def _block_kernels(stage):
        """The condensing's small products as SX kernels, generated as unrolled scalar C (prop and
        proj mapped over the blocks, sb and sweep called once a stage; with CasADi's generic matrix products instead the Hessian took 1.8x as
        long on the LAUV at N = 20, for the same numbers): prop(A, Y) = A' Y and proj(B, Y) =
        B' Y on one nx x nu block Y, sb(S, B) = S B, sweep(W, A, S) = W + A' S A; A and B with
        the stage Jacobians' sparsity."""
        nx, nu = stage.size1_out(0), stage.size2_out(2)
        A, B = ca.SX.sym("A", stage.sparsity_out(1)), ca.SX.sym("B", stage.sparsity_out(2))
        Y, S, W = ca.SX.sym("Y", nx, nu), ca.SX.sym("S", nx, nx), ca.SX.sym("W", nx, nx)
        return (ca.Function("rti_prop", [A, Y], [A.T @ Y]), ca.Function("rti_proj", [B, Y], [B.T @ Y]),
                ca.Function("rti_sb", [S, B], [S @ B]), ca.Function("rti_sweep", [W, A, S], [W + A.T @ (S @ A)]))

    def _symbols(self):
        """MX decision vector and parameters, the nodes X (nx x N + 1), scaled inputs and the
        intervals' model parameters (n_p x N)."""
        pb, nX, N, nx, nu = self.pb, self.nX, self.pb.N, self.pb.nx, self.pb.nu
        wm, pm = ca.MX.sym("w", pb.n_w), ca.MX.sym("par", pb.n_par)
        X = ca.reshape(wm[:nX], nx, N + 1)
        Us = ca.reshape(wm[nX:nX + N * nu], nu, N)
        p = pm[pb.p_slices["p"]]
        P = ca.reshape(p, pb.n_p, N) if pb.node_parameters else ca.repmat(p, 1, N)
        return wm, pm, X, Us, P

    def _qp_function(self, F, w, par, J, g, W, Hzz):
        """``rti_qp``: (w, par) -> the condensed QP (module docstring) and A, B, c for the expansion."""
        pb, nX, N, nx, nu = self.pb, self.nX, self.pb.N, self.pb.nx, self.pb.nu
        g_in = g[nX:]
        self.lb_in, self.ub_in = pb.lbg[nX:], pb.ubg[nX:]
        rest = ca.Function("rti_rows", [w, par], [g_in, ca.jacobian(g_in, w), ca.gradient(J, w)])
        wm, pm, X, Us, P = self._symbols()
        stage = self._stage_function(F)
        xn, A_all, B_all = stage.map(N)(X[:, :N], Us, P)
        gi, Jin, grad = rest(wm, pm)
        c = xn - X[:, 1:]
        A = [A_all[:, k * nx:(k + 1) * nx] for k in range(N)]
        B = [B_all[:, k * nu:(k + 1) * nu] for k in range(N)]
        AT, BT = [a.T for a in A], [b.T for b in B]
        Wd = [ca.DM(Wk) for Wk in W]
        m = [pm[pb.p_slices["x0"]] - X[:, 0]]  # the free response m_k
        for k in range(N):
            m.append(A[k] @ m[k] + c[:, k])
        gx = ca.reshape(grad[:nX], nx, N + 1)
        lam, q_u = Wd[N] @ m[N] + gx[:, N], [None] * N
        for k in range(N - 1, -1, -1):
            q_u[k] = BT[k] @ lam
            lam = Wd[k] @ m[k] + gx[:, k] + AT[k] @ lam
        prop, proj, sb, sweep = self._block_kernels(stage)
        H_rows, S, V = [None] * N, Wd[N], None
        for i in range(N - 1, -1, -1):
            SB = sb(S, B[i])  # S_{i+1} B_i
            # [Phi(j+1, i+1)' S_{j+1} B_j]_{j >= i}, one A' Y block per kernel call
            V = SB if V is None else ca.horzcat(SB, prop.map(N - 1 - i)(A[i + 1], V))
            H_rows[i] = ca.horzcat(ca.MX(nu, i * nu), proj.map(N - i)(B[i], V))  # H_ij, j >= i
            if i > 0:
                S = sweep(Wd[i], A[i], S)
        upper = ca.vertcat(*H_rows)
        diagonal = ca.diagcat(*[H_rows[i][:, i * nu:(i + 1) * nu] for i in range(N)])
        H_uu = upper + (upper - diagonal).T
        n_u, n_z = N * nu, pb.n_w - nX
        n_in = g_in.shape[0]
        C = [Jin[:, k * nx:(k + 1) * nx] for k in range(N + 1)]
        offset = gi + sum((C[k] @ m[k] for k in range(1, N + 1)), ca.MX(n_in, 1))
        rows_u, Z = [None] * N, C[N]
        for j in range(N - 1, -1, -1):
            rows_u[j] = Z @ B[j]
            if j > 0:
                Z = C[j] + Z @ A[j]
        pad = n_z - n_u
        H = ca.DM(Hzz) + ca.diagcat(H_uu, ca.MX(pad, pad))
        q = grad[nX:] + ca.vertcat(*q_u, ca.MX(pad, 1))
        rows = Jin[:, nX:] + ca.horzcat(*rows_u, ca.MX(n_in, pad))
        wz = wm[nX:]
        outputs = [H, q, rows, ca.DM(self.lb_in) - offset, ca.DM(self.ub_in) - offset,
                   ca.DM(pb.lbw[nX:]) - wz, ca.DM(pb.ubw[nX:]) - wz, A_all, B_all, c]
        names = ["H", "q", "A_rows", "row_lo", "row_hi", "z_lo", "z_hi", "A", "B", "c"]
        return ca.Function("rti_qp", [wm, pm], outputs, ["w", "p"], names)

    def _expand_function(self):
        """``rti_expand``: (w, par, dz, A, B, c) -> w + dw, the states from
        dx_{k+1} = A_k dx_k + B_k du_k + c_k, dx_0 = m_0."""
        pb, nX, N, nx, nu = self.pb, self.nX, self.pb.N, self.pb.nx, self.pb.nu
        wm, pm, X, _, _ = self._symbols()
        dz = ca.MX.sym("dz", pb.n_w - nX)
        A, B, c = ca.MX.sym("A", nx, N * nx), ca.MX.sym("B", nx, N * nu), ca.MX.sym("c", nx, N)
        dx = [pm[pb.p_slices["x0"]] - X[:, 0]]
        for k in range(N):
            dx.append(A[:, k * nx:(k + 1) * nx] @ dx[k] + B[:, k * nu:(k + 1) * nu] @ dz[k * nu:(k + 1) * nu]
                      + c[:, k])
        return ca.Function("rti_expand", [wm, pm, dz, A, B, c], [wm + ca.vertcat(*dx, dz)],
                           ["w", "p", "dz", "A", "B", "c"], ["w_new"])

    def _point_function(self, F, w, par, J, g):
        """``rti_point``: (w, par) -> (J(w), the shooting gaps F(x_k, u_k, p_k) - x_{k+1}, the other
        constraint rows)."""
        wm, pm, X, Us, P = self._symbols()
        gaps = self._successor(F).map(self.pb.N)(X[:, :self.pb.N], Us, P) - X[:, 1:]
        rows = ca.Function("rows", [w, par], [g[self.nX:]])(wm, pm)
        return ca.Function("rti_point", [wm, pm], [ca.Function("cost", [w, par], [J])(wm, pm), gaps, rows],
                           ["w", "p"], ["cost", "gaps", "rows"])

    # ------------------------------------------------------------- step
    def solve(self, par, w0):
        """(w, status, ok, iterations) of ``iterations`` QPs from ``w0``.

        Each QP's step is taken in full; with ``merit_weight`` sigma, unless it raises the L1 merit
        phi = J + sigma (|c|_1 + the other rows' violations) (the exact-penalty merit of SQP line
        searches): then it is halved, at most BACKTRACKS times (``rti_point`` gives J, the
        gaps c and the rows). The next QP linearizes at the point taken. A diverged warm start
        fails the step as in the RTI."""
        if not self._linearize(par, w0):
            return w0, "diverged warm start", False, 0
        w, iters, status = w0, 0, "no iteration"
        for i in range(self.iterations):
            if i > 0 and not self._linearize(par, w):
                return w, "diverged iterate", False, iters
            w_new, status, ok, it = self._qp_step(par, w)
            iters += it
            if not ok:
                return w, status, False, iters
            w = self._taken(par, w, w_new)
            if w is None:
                return w_new, "diverged iterate", False, iters
        return w, status, True, iters

    BACKTRACKS = 3

    def _merit(self, par, w):
        """(phi(w), J(w), the largest shooting gap) by ``rti_point`` (phi: the L1 merit with
        ``merit_weight``; called only with a line search)."""
        f = self.point
        f.inputs[0][:] = w
        f.inputs[1][:] = par
        cost, c, rows = f()
        violation = np.sum(np.maximum(self.lb_in - rows, 0.0)) + np.sum(np.maximum(rows - self.ub_in, 0.0))
        phi = float(cost[0]) + self.merit_weight * (float(np.sum(np.abs(c))) + float(violation))
        return phi, float(cost[0]), float(np.max(np.abs(c), initial=0))

    def _taken(self, par, w, w_new):
        """The point taken on the step w -> w_new, its cost into :attr:`cost`: the full step, or
        with ``merit_weight`` the first of the full step and its halves (1/2, 1/4, ...) that does
        not raise the merit phi, else the shortest tried; None where that one diverges
        (non-finite, or gaps above ``max_gap``). A shortened step still puts node 0 on the measured
        state (the initial-value row, which the merit does not count, is met in full)."""
        if self.merit_weight is None:
            return self._full_step(par, w_new)
        tries = self.BACKTRACKS + 1
        nx0 = self.pb.nx
        phi_0 = self._merit(par, w)[0]
        alpha = 1.0
        for k in range(tries):
            if k == 0:
                w_try = w_new
            else:
                w_try = w + alpha * (w_new - w)
                w_try[:nx0] = w_new[:nx0]
            phi, cost, gap = self._merit(par, w_try)
            usable = np.isfinite(phi) and gap <= self.pb.max_gap
            if usable and (phi <= phi_0 or k == tries - 1):
                self.cost = cost
                return w_try
            alpha *= 0.5
        return None

    def _full_step(self, par, w_new):
        """``w_new``, its cost into :attr:`cost`, where its cost and rows are finite and its gaps within
        ``max_gap`` (what :meth:`_taken` asks of a point, without the merit's sums), else None."""
        f = self.point
        f.inputs[0][:] = w_new
        f.inputs[1][:] = par
        cost, c, rows = f()
        gap = np.abs(c).max()
        if not (math.isfinite(cost[0]) and gap <= self.pb.max_gap and np.isfinite(rows).all()):
            return None
        self.cost = float(cost[0])
        return w_new

    def _linearize(self, par, w_bar) -> bool:
        """``rti_qp`` at ``w_bar``; False where its gaps are non-finite or above ``max_gap``."""
        f = self.qp_data
        f.inputs[0][:] = w_bar
        f.inputs[1][:] = par
        _, q, _, _, _, _, _, _, _, c = f()
        # c (nx x N) is never empty; a NaN in it makes gap NaN. x.max(), not np.max(x): ~3x cheaper
        gap = float(np.abs(c).max())
        return math.isfinite(gap) and gap <= self.pb.max_gap and bool(np.isfinite(q).all())

    def _qp_step(self, par, w_bar):
        """The QP linearized at ``w_bar`` (by the last :meth:`_linearize`) solved and expanded in C:
        (w_new, status, ok, QP iterations)."""
        H, q, rows, lo, hi, z_lo, z_hi = self.qp_data.outputs[:7]
        res = self.qp.solve(H, q, rows, z_lo, z_hi, lo, hi)
        if not res.ok:
            return w_bar, res.status, False, res.iterations
        e = self.expand  # its A, B, c are rti_qp's outputs (shared at set-up)
        e.inputs[0][:] = w_bar
        e.inputs[1][:] = par
        e.inputs[2][:] = res.z
        return e()[0].copy(), res.status, True, res.iterations


__all__ = ["CompiledRTI"]
