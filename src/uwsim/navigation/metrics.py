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
