"""Static obstacles (sphere, cylinder, box) as the MPCs' soft horizontal constraints.

Each obstacle that the vehicle's depth band meets becomes one slot of
:class:`uwsim.controllers.nmpc.NMPCProblem`'s obstacle constraint

    d_j(p_k - c_j) + o_jk >= r_j + m_jk,     d_j(d) = |max(|d| - b_j, 0)|

with c_j its centre (NED north, east), b_j the half sizes of its horizontal footprint and
r_j = rho_j + clearance + vehicle radius:

* vertical cylinder [radius R, half height]: b = 0, rho = R (its footprint, exactly);
* sphere [radius R]: b = 0, rho = R (the vertical cylinder around it: conservative by at most
  R - sqrt(R^2 - dz^2) at a depth offset dz);
* axis-aligned box [half x, y, z]: b = (half x, half y), rho = 0 (the footprint, exactly).

An obstacle is kept when the vehicle's depth is within its vertical half extent plus
``r_j`` of its centre (it is above or below it otherwise). The margin m_jk
(:meth:`~uwsim.controllers.nmpc.NMPCProblem.inter_node_margin`, with no obstacle motion)
makes the clearance hold between the shooting nodes.

A soft clearance met head-on has a local minimum in front of a flat face (no sideways
gradient): :func:`detour_waypoint` routes a pose reference round the corners of the first
obstacle that blocks the straight line to it (the NMPC's ``obstacles.detour``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Footprint:
    """A static obstacle's horizontal footprint: centre (NED north, east, m), half sizes b (m)
    and the distance r (m) to keep from it (its radius rho + clearance + vehicle radius)."""

    name: str
    center_ne: np.ndarray
    half_ne: np.ndarray
    keep_m: float


def vertical_half_extent(obstacle) -> float:
    """Half the obstacle's height (m): sphere R, cylinder its half height, box its half z."""
    return float(obstacle.size[0] if obstacle.type == "sphere" else obstacle.size[-1])


def footprint(obstacle, clearance_m: float, vehicle_radius_m: float) -> Footprint:
    """The constraint data of one static obstacle (see the module docstring)."""
    c = np.asarray(obstacle.position[:2], float)
    if obstacle.type == "box":
        half, rho = np.asarray(obstacle.size[:2], float), 0.0
    else:
        half, rho = np.zeros(2), float(obstacle.size[0])
    return Footprint(obstacle.name, c, half, rho + clearance_m + vehicle_radius_m)


def footprints_at_depth(obstacles, depth_m: float, clearance_m: float, vehicle_radius_m: float) -> list[Footprint]:
    """The footprints of the obstacles whose vertical extent, widened by the distance to keep,
    holds ``depth_m`` (NED z, m), in the scenario's order."""
    out = []
    for o in obstacles:
        f = footprint(o, clearance_m, vehicle_radius_m)
        if abs(depth_m - float(o.position[2])) <= vertical_half_extent(o) + f.keep_m:
            out.append(f)
    return out


def fill_slots(slots, first: int, footprints: list[Footprint], p_ne: np.ndarray) -> None:
    """Put the footprints nearest to ``p_ne`` (NED north, east) into the obstacle slots from
    ``first`` on: ``slots`` = (centres (N, n_obs, 2), radii, on/off flags, half sizes (n_obs, 2)),
    filled in place; those beyond the last slot are left out."""
    centres, radii, active, half = slots
    gap = lambda f: float(np.linalg.norm(np.maximum(np.abs(p_ne - f.center_ne) - f.half_ne, 0.0)))  # noqa: E731
    for j, f in zip(range(first, len(radii)), sorted(footprints, key=gap)):
        centres[:, j] = f.center_ne
        radii[j], active[j], half[j] = f.keep_m, 1.0, f.half_ne


def _keep_half(f: Footprint) -> np.ndarray:
    """Half sizes (m) of the rectangle the vehicle's centre must stay out of: the footprint's
    half sizes plus the distance to keep (a round footprint's bounding square)."""
    return f.half_ne + f.keep_m


def _segment_enters(a: np.ndarray, b: np.ndarray, center: np.ndarray, half: np.ndarray) -> bool:
    """Whether the segment a -> b (NED north, east) passes through the open axis-aligned
    rectangle (centre, half sizes): the slab method (Liang-Barsky clipping) on the open box."""
    t0, t1 = 0.0, 1.0
    d = b - a
    for i in range(2):
        lo, hi = center[i] - half[i] - a[i], center[i] + half[i] - a[i]
        if abs(d[i]) < 1e-12:
            if not lo < 0.0 < hi:
                return False
            continue
        ta, tb = sorted((lo / d[i], hi / d[i]))
        t0, t1 = max(t0, ta), min(t1, tb)
        if t1 - t0 <= 1e-9:
            return False
    return True


def _out_of_box(p: np.ndarray, center: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``p`` itself outside the rectangle (centre, half sizes); inside it (the clearance is soft,
    so the vehicle can get in), its nearest point on the boundary, from which the corners are seen."""
    inside = half - np.abs(p - center)
    if np.any(inside <= 0.0):
        return p
    i = int(np.argmin(inside))
    q = p.copy()
    q[i] = center[i] + np.copysign(half[i], p[i] - center[i] if p[i] != center[i] else 1.0)
    return q


def detour_waypoint(p_ne, goal_ne, footprints: list[Footprint], margin_m: float) -> np.ndarray:
    """Where to head for so as to go round the first footprint that blocks the straight line from
    ``p_ne`` to ``goal_ne`` (NED north, east): the first vertex of the shortest path to the goal
    through the corners of its keep rectangle (:func:`_keep_half`) widened by ``margin_m``, by
    visibility (a corner or the goal is reachable when the segment to it stays out of the keep
    rectangle); the goal itself when nothing blocks the line. Going round the corners removes the
    local minimum of a soft clearance met head-on, where a flat face gives no sideways gradient."""
    p, goal = np.asarray(p_ne, float), np.asarray(goal_ne, float)
    blocking = [f for f in footprints if _segment_enters(p, goal, f.center_ne, _keep_half(f))]
    if not blocking:
        return goal
    f = min(blocking, key=lambda f: float(np.linalg.norm(f.center_ne - p)))
    keep = _keep_half(f)
    corners = [f.center_ne + (keep + margin_m) * np.array(s) for s in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    nodes = [_out_of_box(p, f.center_ne, keep)] + corners + [goal]  # Dijkstra on the visibility graph, goal last
    dist, first = {0: 0.0}, {0: None}
    todo = set(range(len(nodes)))
    while todo:
        i = min((j for j in todo if j in dist), key=dist.get, default=None)
        if i is None or i == len(nodes) - 1:
            break
        todo.discard(i)
        for j in todo:
            if _segment_enters(nodes[i], nodes[j], f.center_ne, keep):
                continue
            dj = dist[i] + float(np.linalg.norm(nodes[j] - nodes[i]))
            if dj < dist.get(j, np.inf):
                dist[j], first[j] = dj, j if i == 0 else first[i]
    end = len(nodes) - 1
    return nodes[first[end]] if first.get(end) is not None else goal


__all__ = ["Footprint", "detour_waypoint", "fill_slots", "footprint", "footprints_at_depth", "vertical_half_extent"]
