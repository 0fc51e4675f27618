"""Dense QP solvers for the condensed linear MPC QP, behind one call.

The condensed problem (:class:`uwsim.controllers.condensed_qp.CondensedMPCProblem`) in
dense form:

    min 0.5 z' H z + q' z   s.t.   z_lo <= z <= z_hi,   a_lo <= A z <= a_hi,

H (n x n) positive definite, the bounds +-inf where absent. :data:`SOLVERS` maps a name
to a class with ``solve(H, q, A, z_lo, z_hi, a_lo, a_hi) -> DenseResult``; each keeps what
it needs between calls (a warm start from the previous solution where the solver takes
one). DAQP (dual active set, Arnström et al. 2022) is the default: exact to its
tolerances, fastest on the LAUV's problems (benchmarks/bench_linear_qp.py). The others
(proxsuite's dense ProxQP, PIQP's dense interior point, qpOASES through CasADi's conic
interface) are there to be compared; each is imported when first used.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

BIG = 1e30
"""Infinite bounds as the solvers take them."""

AT_ZERO = 1e-9
"""A bound this close to zero is guessed active by ``DaqpSolver(zero_bound_guess=True)``."""


@dataclass
class DenseResult:
    """One dense solve: ok (solved, finite), status text, z, iterations, objective, wall time."""

    ok: bool
    status: str
    z: np.ndarray
    iterations: int
    objective: float
    solve_time: float


def _finite(b: np.ndarray) -> np.ndarray:
    return np.clip(b, -BIG, BIG)


class DaqpSolver:
    """DAQP, warm-started from the previous step's active set (its multipliers).

    ``zero_bound_guess`` (default off), for QPs in a step z from a warm start whose active bounds
    the warm start already sits on (the RTI's: a bound at zero, within :data:`AT_ZERO`): those
    bounds are guessed active, the other variables free, and each solve first takes the point
    they define (one LAPACK Cholesky of the free block, ~3x cheaper than DAQP's set-up at
    n = 120). Where it meets the KKT conditions exactly (free variables within their bounds, rows
    met, the guessed bounds' multipliers of the right sign) it is the optimum, its multipliers
    the warm start for the next call, and DAQP is not called; else DAQP solves as without the
    flag."""

    def __init__(self, zero_bound_guess: bool = False):
        import daqp

        self._daqp = daqp
        self._lam = None
        self.zero_bound_guess = zero_bound_guess

    def solve(self, H, q, A, z_lo, z_hi, a_lo, a_hi) -> DenseResult:
        t0 = time.perf_counter()
        if self.zero_bound_guess:
            res = self._guessed(H, q, A, z_lo, z_hi, a_lo, a_hi)
            if res is not None:
                return res
        upper = _finite(np.concatenate([z_hi, a_hi]))
        lower = _finite(np.concatenate([z_lo, a_lo]))
        kw = {} if self._lam is None else {"dual_start": self._lam}
        x, fval, flag, info = self._daqp.solve(H, q, A, upper, lower, None, **kw)
        elapsed = time.perf_counter() - t0
        ok = flag == 1 and bool(np.all(np.isfinite(x)))
        self._lam = np.array(info["lam"]) if ok else None
        return DenseResult(ok, "solved" if ok else f"daqp exitflag {flag}", np.array(x), int(info["iterations"]),
                           float(fval), elapsed)

    def _guessed(self, H, q, A, z_lo, z_hi, a_lo, a_hi) -> DenseResult | None:
        """The point with the bounds at zero active (lower first) and the rest free, as a solved
        result where it is the optimum (KKT conditions met exactly, no tolerance), else None
        (also where the free block is not positive definite)."""
        t0 = time.perf_counter()
        at_lo = np.abs(z_lo) <= AT_ZERO
        at_hi = (np.abs(z_hi) <= AT_ZERO) & ~at_lo
        fixed = at_lo | at_hi
        any_fixed = bool(fixed.any())
        z = _guess_point(H, q, z_lo, z_hi, at_lo, at_hi, fixed) if any_fixed else _spd_solve(H, -q)
        if z is None:
            return None
        gradient = H @ z + q
        # array methods, not np.all: ~2x cheaper on these small arrays
        if not ((z >= z_lo).all() and (z <= z_hi).all()):  # the free ones in their bounds, the fixed ones' other bound
            return None
        if any_fixed and not ((gradient[at_lo] >= 0.0).all() and (gradient[at_hi] <= 0.0).all()):
            return None
        if A.shape[0]:
            rows = A @ z
            if not ((rows >= a_lo).all() and (rows <= a_hi).all()):
                return None
        self._lam = np.zeros(z.size + A.shape[0])
        if any_fixed:
            self._lam[:z.size][fixed] = -gradient[fixed]  # DAQP's sign: positive at an upper bound
        return DenseResult(True, "solved", z, 0, 0.5 * float(z @ (gradient + q)), time.perf_counter() - t0)


def _spd_solve(M: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """M^-1 rhs by LAPACK's Cholesky (M symmetric), None where M is not positive definite."""
    factor, info = lapack.dpotrf(M, lower=1)
    if info != 0:
        return None
    z, info = lapack.dpotrs(factor, rhs, lower=1)
    return z if info == 0 else None


def _guess_point(H, q, z_lo, z_hi, at_lo, at_hi, fixed) -> np.ndarray | None:
    """The minimizer over the free variables with the ``fixed`` ones on their bounds (``at_lo``:
    the lower, ``at_hi``: the upper), None where the free block is not positive definite."""
    free = ~fixed
    z = np.where(at_lo, z_lo, np.where(at_hi, z_hi, 0.0))
    if free.any():  # every variable fixed: nothing to factor
        z_free = _spd_solve(H[np.ix_(free, free)], -q[free] - H[np.ix_(free, fixed)] @ z[fixed])
        if z_free is None:
            return None
        z[free] = z_free
    return z


class ProxsuiteSolver:
    """proxsuite's dense ProxQP with box constraints, warm-started from its previous result."""

    def __init__(self, eps_abs: float = 1e-9):
        import proxsuite

        self._proxsuite, self._qp, self.eps_abs = proxsuite, None, eps_abs

    def solve(self, H, q, A, z_lo, z_hi, a_lo, a_hi) -> DenseResult:
        px = self._proxsuite.proxqp
        t0 = time.perf_counter()
        n, m = H.shape[0], A.shape[0]
        args = (H, q, None, None, A, _finite(a_lo), _finite(a_hi), _finite(z_lo), _finite(z_hi))
        if self._qp is None:
            self._qp = px.dense.QP(n, 0, m, True)
            self._qp.settings.eps_abs, self._qp.settings.verbose = self.eps_abs, False
            self._qp.init(*args)
        else:
            self._qp.settings.initial_guess = px.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._qp.update(*args)
        self._qp.solve()
        res = self._qp.results
        ok = res.info.status == px.QPSolverOutput.PROXQP_SOLVED
        return DenseResult(ok, str(res.info.status), np.array(res.x), int(res.info.iter), float(res.info.objValue),
                           time.perf_counter() - t0)


class PiqpSolver:
    """PIQP's dense interior point (no warm start: interior-point methods take none), at
    tolerances 1e-9 (its defaults stop ~5e-5 of u_scale from the optimum here)."""

    TOLERANCES = ("eps_abs", "eps_rel", "eps_duality_gap_abs", "eps_duality_gap_rel")

    def __init__(self, eps: float = 1e-9):
        import piqp

        self._piqp, self._solver, self.eps = piqp, None, eps

    def solve(self, H, q, A, z_lo, z_hi, a_lo, a_hi) -> DenseResult:
        t0 = time.perf_counter()
        args = dict(P=H, c=q, G=A, h_l=a_lo, h_u=a_hi, x_l=z_lo, x_u=z_hi)  # PIQP takes infinities
        if self._solver is None:
            self._solver = self._piqp.DenseSolver()
            self._solver.settings.verbose = False
            for name in self.TOLERANCES:
                setattr(self._solver.settings, name, self.eps)
            self._solver.setup(**args)
        else:
            self._solver.update(**args)
        status = self._solver.solve()
        res = self._solver.result
        ok = status == self._piqp.PIQP_SOLVED
        return DenseResult(ok, str(status), np.array(res.x), int(res.info.iter), float(res.info.primal_obj),
                           time.perf_counter() - t0)


class QpoasesSolver:
    """qpOASES (online active set) through CasADi's conic interface, dense."""

    def __init__(self):
        self._conic = None

    def solve(self, H, q, A, z_lo, z_hi, a_lo, a_hi) -> DenseResult:
        import casadi as ca

        t0 = time.perf_counter()
        if self._conic is None:
            self._conic = ca.conic("condensed", "qpoases",
                                   {"h": ca.Sparsity.dense(*H.shape), "a": ca.Sparsity.dense(*A.shape)},
                                   {"printLevel": "none", "sparse": False, "error_on_fail": False})
        r = self._conic(h=H, g=q, a=A, lbx=z_lo, ubx=z_hi, lba=a_lo, uba=a_hi)
        stats = self._conic.stats()
        z = np.asarray(r["x"]).ravel()
        ok = bool(stats.get("success")) and bool(np.all(np.isfinite(z)))
        return DenseResult(ok, str(stats.get("return_status")), z, int(stats.get("iter_count", -1)),
                           float(r["cost"]), time.perf_counter() - t0)


SOLVERS = {"daqp": DaqpSolver, "proxsuite": ProxsuiteSolver, "piqp": PiqpSolver, "qpoases": QpoasesSolver}
"""The dense solvers by name (``LinearMPCSettings.qp_solver``); "osqp" is the condensed problem's own."""

__all__ = ["SOLVERS", "DenseResult", "DaqpSolver", "PiqpSolver", "ProxsuiteSolver", "QpoasesSolver"]
