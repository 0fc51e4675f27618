"""Navigation metrics of a run: estimate error, dead-reckoning drift per distance, cross-track."""

from __future__ import annotations

import numpy as np


def rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")


def distance_to_polyline(p_ne: np.ndarray, vertices_ne: np.ndarray) -> float:
    """Horizontal distance (m) from a point to the nearest leg of a polyline (cross-track error)."""
    best = np.inf
    for a, b in zip(vertices_ne[:-1], vertices_ne[1:]):
        ab = b - a
        s = np.clip(np.dot(p_ne - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(p_ne - (a + s * ab))))
    return best


def cross_track_errors(path_ne: np.ndarray, vertices_ne: np.ndarray) -> np.ndarray:
    """Cross-track error (m) of each point of a path against the mission's legs."""
    return np.array([distance_to_polyline(p, vertices_ne) for p in path_ne])


def dead_reckoning_segments(aided: np.ndarray, fixed: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [i0, i1] of maximal stretches without velocity aiding (no bottom-lock DVL
    reading fused), each cut at a position fix: within one, the filter dead-reckons."""
    segments, start = [], None
    for i, (a, f) in enumerate(zip(aided, fixed)):
        if start is not None and (a or f):
            segments.append((start, i - 1))  # up to the step before the aiding or the fix
            start = None
        if start is None and not a:
            start = i
    if start is not None and len(aided) - 1 > start:
        segments.append((start, len(aided) - 1))
    return [(i0, i1) for i0, i1 in segments if i1 > i0]


def drift_per_distance(err_h: np.ndarray, path_n: np.ndarray, segments, min_distance: float = 5.0) -> list[dict]:
    """Horizontal error growth over each dead-reckoning stretch divided by the distance travelled
    in it (m/m); stretches shorter than ``min_distance`` (m) are left out."""
    out = []
    for i0, i1 in segments:
        steps = np.linalg.norm(np.diff(path_n[i0:i1 + 1, :2], axis=0), axis=1)
        distance = float(steps.sum())
        if distance >= min_distance:
            out.append({"start_index": i0, "end_index": i1, "distance_m": distance,
                        "error_start_m": float(err_h[i0]), "error_end_m": float(err_h[i1]),
                        "growth_per_distance": float((err_h[i1] - err_h[i0]) / distance)})
    return out


NEES_DOF = 12
"""Degrees of freedom of the navigation NEES: position, velocity and attitude errors (3 each),
the horizontal current (2) and the compass's heading bias (1)."""
NEES_P = 0.01
"""Two-sided chi-square test level of the NEES intervals (99 % intervals)."""


def nees_interval(runs: int = 1, dof: int = NEES_DOF, p: float = NEES_P) -> tuple[float, float]:
    """Two-sided (1 - p) interval of the NEES averaged over ``runs`` independent runs at one step:
    for a consistent filter runs * mean NEES ~ chi2(runs * dof) (Bar-Shalom, Li, Kirubarajan 2001,
    sec. 5.4.2, eq. 5.4.2-5), so the interval is chi2.ppf([p/2, 1 - p/2], runs * dof) / runs."""
    from scipy.stats import chi2

    lo, hi = chi2.ppf([p / 2, 1 - p / 2], runs * dof) / runs
    return float(lo), float(hi)


def nees_run_summary(nees) -> dict:
    """One run's NEES series summarized: its mean over the steps with a value, and the fraction
    of those inside the single-run (1 - NEES_P) chi2(NEES_DOF) interval (about 1 - NEES_P if the
    filter is consistent)."""
    nees = np.asarray(nees, dtype=float)
    nees = nees[np.isfinite(nees)]
    lo, hi = nees_interval(1)
    return {"dof": NEES_DOF, "steps": int(nees.size), "mean": float(nees.mean()) if nees.size else None,
            "interval_99": [lo, hi],
            "fraction_inside_99": float(np.mean((nees >= lo) & (nees <= hi))) if nees.size else None}


def nees_consistency(series, t) -> dict:
    """The run-averaged NEES test over R runs of one experiment (their series at the common step
    times ``t``; NaN where a run has no value, and a step counts where every run has one): at each
    step the mean over the runs against :func:`nees_interval` (R runs, R * NEES_DOF dof); the
    fraction of steps inside, the average's range and series, and the mean over all runs and
    steps (NEES_DOF expected)."""
    lengths = {len(s) for s in series} | {len(t)}
    if not series or len(lengths) != 1:
        raise ValueError(f"expected NEES series as long as their {len(t)} step times, found lengths "
                         f"{[len(s) for s in series]}")
    nees = np.array(series, dtype=float)
    kept = np.all(np.isfinite(nees), axis=0)
    nees = nees[:, kept]
    runs, steps = nees.shape
    if steps == 0:
        raise ValueError("no step with a NEES value in every run")
    lo, hi = nees_interval(runs)
    average = nees.mean(axis=0)
    return {"runs": runs, "steps": steps, "dof": NEES_DOF, "interval_99": [lo, hi],
            "fraction_inside_99": float(np.mean((average >= lo) & (average <= hi))),
            "average_min": float(average.min()), "average_max": float(average.max()),
            "mean": float(nees.mean()), "t": np.asarray(t, float)[kept].tolist(), "average": average.tolist()}
