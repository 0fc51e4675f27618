"""Cost weights of the MPCs: weight matrices from settings, and the DARE terminal weight.

Shared by the linear MPC (sparse and condensed QPs) and the nonlinear MPC.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..errors import ConfigError
from ..dynamics.prediction import NX


def weight_matrix(w, n: int) -> np.ndarray:
    """A weight as an n x n symmetric matrix (a vector is its diagonal)."""
    w = np.asarray(w, float)
    if w.ndim == 1:
        if w.size != n:
            raise ValueError(f"expected {n} weights, found {w.size}")
        return np.diag(w)
    if w.shape != (n, n) or not np.allclose(w, w.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(w).max())):
        raise ValueError(f"a weight matrix must be symmetric {n} x {n}, found shape {w.shape}")
    return 0.5 * (w + w.T)


def setting_entries(values, n: int, what: str, default: float | None = None) -> np.ndarray:
    """A settings vector of n entries (one per input or state); empty gives ``default`` when one
    is given. ConfigError naming ``what`` otherwise."""
    if len(values) == 0 and default is not None:
        return np.full(n, default, float)
    if len(values) != n:
        raise ConfigError(f"expected {n} entries (one per input or state), found {len(values)}",
                          field=what)
    return np.asarray(values, float)


def state_weight(q_diag, nx: int) -> np.ndarray:
    """Q (nx x nx) from the 12 vehicle-state weights; actuator states (nx > 12) get none
    (their commands are weighed by R)."""
    q = np.zeros(nx)
    q[:NX] = setting_entries(q_diag, NX, "q_diag")
    return np.diag(q)


def dare_terminal_weight(Ad, Bd, Q, R, eps: float = 1e-6):
    """(P, K): the DARE solution and the LQR gain u = -K x (scipy.linalg.solve_discrete_are).

    States with zero weight that nothing else depends on (an unweighted position:
    its column of Ad is a unit vector) cannot change the cost-to-go, so they are
    left out of the DARE and get zero rows and columns in P: exact, and it keeps
    a terminal cost from pulling on where an AUV cruising on a heading ends up.
    Other zero weights on undamped modes would make the DARE undetectable;
    ``eps`` is added to Q's diagonal so a solution exists.
    """
    nx, nu = Bd.shape
    Q, R = weight_matrix(Q, nx), weight_matrix(R, nu)
    free = [j for j in range(nx) if Q[j, j] == 0 and not Q[j].any() and
            np.array_equal(Ad[:, j], np.eye(nx)[:, j])]
    keep = [j for j in range(nx) if j not in free]
    A_, B_ = Ad[np.ix_(keep, keep)], Bd[keep]
    Qe = Q[np.ix_(keep, keep)] + eps * np.eye(len(keep))
    P_ = scipy.linalg.solve_discrete_are(A_, B_, Qe, R)
    P = np.zeros((nx, nx))
    P[np.ix_(keep, keep)] = 0.5 * (P_ + P_.T)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    return P, K
