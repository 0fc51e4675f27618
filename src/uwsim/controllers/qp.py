"""What the sparse and the condensed linear MPC QPs share: their checked data, the OSQP
solve and its result (:class:`uwsim.controllers.linear_mpc.LinearMPCProblem`,
:class:`uwsim.controllers.condensed_qp.CondensedMPCProblem`)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .weights import weight_matrix


def osqp_solve(solver):
    """(result, wall time s, status, ok) of one OSQP solve; ok: solved (accurately or not), finite."""
    t0 = time.perf_counter()
    res = solver.solve(raise_error=False)
    elapsed = time.perf_counter() - t0
    status = str(res.info.status)
    ok = status in ("solved", "solved inaccurate") and res.x is not None and bool(np.all(np.isfinite(res.x)))
    return res, elapsed, status, ok


def set_problem_data(qp, nx, nu, N, Q, R, P, Rd, u_min, u_max, du_max, soft, slack_l2, slack_l1,
                     Ad_mask, Bd_mask, u_scale) -> None:
    """The arguments of a linear MPC QP (:class:`LinearMPCProblem`, and the condensed one),
    checked and normalized onto ``qp``: weight matrices, bounds, soft bounds, masks, and the
    input scale with the weights of the scaled inputs (``_R``, ``_Rd``)."""
    qp.nx, qp.nu, qp.N = nx, nu, N
    qp.Q, qp.R = weight_matrix(Q, nx), weight_matrix(R, nu)
    qp.P_N = weight_matrix(P, nx)
    qp.Rd = np.zeros((nu, nu)) if Rd is None else weight_matrix(Rd, nu)
    qp.soft = [(int(i), float(lo), float(hi)) for i, lo, hi in soft]
    qp.ns = len(qp.soft)
    qp.slack_l2, qp.slack_l1 = float(slack_l2), float(slack_l1)
    qp.u_min = np.full(nu, -np.inf) if u_min is None else np.asarray(u_min, float)
    qp.u_max = np.full(nu, np.inf) if u_max is None else np.asarray(u_max, float)
    qp.du_max = None if du_max is None else np.asarray(du_max, float) * np.ones(nu)
    # inputs are scaled inside to about [-1, 1] by their bounds: OSQP converges in far
    # fewer iterations on such a problem (measured 10-20 instead of 600 at eps 1e-5)
    bound = np.maximum(np.abs(qp.u_min), np.abs(qp.u_max))
    qp.u_scale = (np.where(np.isfinite(bound) & (bound > 0), bound, 1.0) if u_scale is None
                  else np.asarray(u_scale, float) * np.ones(nu))
    S = qp.u_scale
    qp._R = S[:, None] * qp.R * S[None, :]
    qp._Rd = S[:, None] * qp.Rd * S[None, :]
    qp.Ad_mask = np.ones((nx, nx), bool) if Ad_mask is None else np.asarray(Ad_mask, bool)
    qp.Bd_mask = np.ones((nx, nu), bool) if Bd_mask is None else np.asarray(Bd_mask, bool)


@dataclass
class QPSolution:
    """What one solve of a linear MPC QP returned."""

    ok: bool
    status: str
    u: np.ndarray  # (N, nu)
    x: np.ndarray  # (N + 1, nx)
    cost: float
    iterations: int
    solve_time: float
    slack_max: float = 0.0
