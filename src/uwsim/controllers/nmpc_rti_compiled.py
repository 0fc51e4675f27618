"""The NMPC's real-time iteration on compiled sensitivities and a condensed dense QP.

``NMPCSettings.solver = "rti_compiled"``: the same Gauss-Newton QP as ``"rti"``
(:class:`uwsim.controllers.nmpc.NMPCProblem`, linearized at the shifted previous solution,
full steps, ``sqp_iterations`` QPs a step), assembled and solved differently:

* one generated C function (:mod:`uwsim.controllers.codegen`, built on first use and cached)
  gives the shooting nodes' successors F(x_k, u_k, p_k) and their Jacobians A_k, B_k (one
  stage function looped over the N intervals: compact C), the other constraint rows (rate
  bounds, soft bounds, obstacles) with their sparse Jacobian, and the cost gradient;
* the state deviations are eliminated through the linearized dynamics,
  dx_0 = x_meas - x_0, dx_{k+1} = A_k dx_k + B_k du_k + F_k - x_{k+1} (condensing in numpy),
  leaving a dense QP in the inputs, slacks and obstacle slacks, solved exactly by DAQP
  (:class:`uwsim.controllers.dense_qp.DaqpSolver`, warm-started from its last active set).

The cost's Hessian is the problem's own, constant (as for the RTI); it must not couple the
states with the other variables (no cross terms), which the NMPC's cost never does. Not for
the minimum-time mode (its free final time enters every interval).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..errors import ConfigError
from .codegen import compile_function
from .dense_qp import DaqpSolver


class CompiledRTI:
    """The RTI steps of one :class:`NMPCProblem` (see the module docstring)."""

    def __init__(self, problem, F, w, par, J, g, options):
        if problem.min_time:
            raise ConfigError("solver rti_compiled does not take the minimum-time mode; use rti", field="solver")
        self.pb = problem
        nx, N = problem.nx, problem.N
        self.nX = (N + 1) * nx
        self.iterations = int(options.get("iterations", 1))
        self._hessian_blocks(J, w, par)
        self.data = compile_function(self._data_function(F, w, par, J, g))
        self.path = self.data.path
        self.qp = DaqpSolver()

    # ------------------------------------------------------------ build
    def _hessian_blocks(self, J, w, par):
        """The constant Hessian split into its state and other blocks (no cross terms allowed)."""
        H = ca.hessian(J, w)[0]
        if ca.depends_on(H, ca.vertcat(w, par)):
            raise ConfigError("the RTI needs a cost with a constant Hessian (quadratic)", field="solver")
        H = sp.csc_matrix(ca.DM(H).sparse())
        nX = self.nX
        if H[:nX, nX:].count_nonzero():
            raise ConfigError("rti_compiled needs a cost without state-input cross terms", field="solver")
        self.Hxx = H[:nX, :nX].tocsr()
        self.Hzz = H[nX:, nX:].toarray()

    def _stage_function(self, F):
        """(x, us, p) -> (F, dF/dx, dF/dus) for one interval, us the scaled input."""
        pb = self.pb
        x, us, p = ca.SX.sym("x", pb.nx), ca.SX.sym("us", pb.nu), ca.SX.sym("p", pb.n_p)
        xn = F(x, ca.DM(pb.u_scale) * us, p)
        return ca.Function("rti_stage", [x, us, p], [xn, ca.jacobian(xn, x), ca.jacobian(xn, us)])

    def _data_function(self, F, w, par, J, g):
        """One function of (w, par): successors, A_k, B_k side by side, the other rows, their
        Jacobian's nonzeros and the cost gradient."""
        pb, nX, N, nx, nu = self.pb, self.nX, self.pb.N, self.pb.nx, self.pb.nu
        g_in = g[nX:]
        J_in = ca.jacobian(g_in, w)
        sparsity = J_in.sparsity()
        self.J_in_pattern = (np.array(sparsity.row()), np.array(sparsity.colind()), g_in.shape[0])
        self.lb_in, self.ub_in = pb.lbg[nX:], pb.ubg[nX:]
        rest = ca.Function("rti_rows", [w, par], [g_in, J_in.nz[:], ca.gradient(J, w)])
        wm, pm = ca.MX.sym("w", pb.n_w), ca.MX.sym("par", pb.n_par)
        X = ca.reshape(wm[:nX], nx, N + 1)
        Us = ca.reshape(wm[nX:nX + N * nu], nu, N)
        p = pm[pb.p_slices["p"]]
        P = ca.reshape(p, pb.n_p, N) if pb.node_parameters else ca.repmat(p, 1, N)
        xn, A, B = self._stage_function(F).map(N)(X[:, :N], Us, P)
        gi, jnz, grad = rest(wm, pm)
        return ca.Function("rti_compiled_data", [wm, pm], [xn, A, B, gi, jnz, grad],
                           ["w", "p"], ["x_next", "A", "B", "g_in", "J_in", "grad"])

    # ------------------------------------------------------------- step
    def solve(self, par, w0):
        """(w, status, ok, iterations) of ``iterations`` QPs from ``w0``."""
        w, iters, status, ok = w0, 0, "no iteration", True
        for _ in range(self.iterations):
            w, status, ok, it = self.step(par, w)
            iters += it
            if not ok:
                break
        return w, status, ok, iters

    def step(self, par, w_bar):
        """One Gauss-Newton QP at ``w_bar``: condensed, solved, expanded."""
        pb, nX, nx, N = self.pb, self.nX, self.pb.nx, self.pb.N
        self.data.inputs[0][:] = w_bar
        self.data.inputs[1][:] = par
        xn, A, B, g_in, jnz, grad = self.data()
        X = w_bar[:nX].reshape(N + 1, nx)
        gaps = xn.T - X[1:]  # F_k - x_{k+1}
        m0 = par[pb.p_slices["x0"]] - X[0]
        if not (np.all(np.isfinite(gaps)) and np.all(np.isfinite(g_in))) or np.max(np.abs(gaps), initial=0) > pb.max_gap:
            return w_bar, "diverged warm start", False, 0
        M, m = self._condense(A, B, gaps, m0)
        H, q, Ac, lo, hi, zlo, zhi = self._qp(M, m, g_in, jnz, grad, w_bar)
        res = self.qp.solve(H, q, Ac, zlo, zhi, lo, hi)
        if not res.ok:
            return w_bar, res.status, False, res.iterations
        dz = res.z
        n_u = M.shape[1]
        dX = M @ dz[:n_u] + m
        return w_bar + np.concatenate([dX, dz]), res.status, True, res.iterations

    def _condense(self, A, B, gaps, m0):
        """dX = M dU + m from the linearized dynamics (M lower block-triangular)."""
        pb = self.pb
        nx, nu, N = pb.nx, pb.nu, pb.N
        M = np.zeros((N + 1, nx, N * nu))
        m = np.zeros((N + 1, nx))
        m[0] = m0
        A = A.reshape(nx, nx, N, order="F")  # A[:, :, k] = A_k (blocks side by side)
        B = B.reshape(nx, nu, N, order="F")
        for k in range(N):
            Ak = A[:, :, k]
            M[k + 1, :, :k * nu] = Ak @ M[k, :, :k * nu]
            M[k + 1, :, k * nu:(k + 1) * nu] = B[:, :, k]
            m[k + 1] = Ak @ m[k] + gaps[k]
        return M.reshape(-1, N * nu), m.reshape(-1)

    def _qp(self, M, m, g_in, jnz, grad, w_bar):
        """The dense QP in dz = (dU, dS, dO): Hessian, gradient, rows and bounds."""
        pb, nX = self.pb, self.nX
        n_u = M.shape[1]
        H = self.Hzz.copy()
        HM = self.Hxx @ M
        H[:n_u, :n_u] += M.T @ HM
        q = grad[nX:].copy()
        q[:n_u] += M.T @ (self.Hxx @ m + grad[:nX])
        row, colind, n_in = self.J_in_pattern
        Jin = sp.csc_matrix((jnz, row, colind), shape=(n_in, pb.n_w))
        Jx, Jz = Jin[:, :nX], Jin[:, nX:].toarray()
        Jz[:, :n_u] += Jx @ M
        off = g_in + Jx @ m
        return (H, q, Jz, self.lb_in - off, self.ub_in - off,
                pb.lbw[nX:] - w_bar[nX:], pb.ubw[nX:] - w_bar[nX:])


__all__ = ["CompiledRTI"]
