"""Warm starts on the NMPC's time grids: node trajectories resampled at new node times.

A multiple-shooting solution holds the states at node times t_k (k = 0..N) and inputs held over
the intervals [t_k, t_{k+1}). With a fixed spacing h, t_k = k h; in minimum-time mode the grid is
the normalized time tau_k = k / N scaled by the free final time T, t_k = T tau_k. Moving to the
next control step (dt later) or switching between the fixed-spacing tracking phase and the
minimum-time phase asks for the trajectory at new node times t'_k; this module interpolates it
linearly between the old nodes (inputs: at the interval that holds t'_k), holding the last node
beyond the old horizon.

The minimum-time shift (:func:`min_time_positions`) is consistent in normalized time: after dt the
remaining horizon is T' = T - dt, and node k of the new grid sits at t'_k = dt + k T' / N of the old
time, so the new last node is the old last node (the goal it reached is still reached) and the new
first node is the old plan at dt.
"""

from __future__ import annotations

import numpy as np


def min_time_positions(T: float, dt: float, k: np.ndarray, N: int) -> np.ndarray:
    """Fractional old-node indices s_k = (dt + k (T - dt) / N) N / T of the new nodes ``k`` after a
    shift by ``dt`` of a minimum-time grid with final time ``T`` over N intervals (module docstring)."""
    if not T > 0.0:
        raise ValueError(f"final time must be positive, got {T!r}")
    T_new = max(T - dt, 0.0)
    return (dt + np.asarray(k, float) * T_new / N) * N / T


def resample_rows(M: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Rows of ``M`` (one per node) linearly interpolated at fractional row ``positions``, the first
    and last rows held outside [0, n - 1]."""
    n = M.shape[0]
    s = np.clip(np.asarray(positions, float), 0.0, n - 1)
    i0 = np.minimum(np.floor(s).astype(int), n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    a = (s - i0)[:, None]
    return (1.0 - a) * M[i0] + a * M[i1]


def shifted_rows(M: np.ndarray, steps: int) -> np.ndarray:
    """:func:`resample_rows` at the whole-row positions 0 + steps, ..., n - 1 + steps: the rows
    moved up by ``steps``, the last held (the same values, no interpolation arithmetic)."""
    n = M.shape[0]
    return M[np.clip(np.arange(n) + steps, 0, n - 1)]

