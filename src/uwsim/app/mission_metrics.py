"""Mission metrics of a run: the smallest clearance to each ship and each static obstacle, the
integral of the squared speed through the water and that of the squared horizontal distance to
the waypoint being made for (the first not reached; the last after all are), read from the
run's :class:`uwsim.app.metrics.WaypointProgress` (which also says when each was reached). For seed 001's point mass their sum is the closed-loop value of the
MPC's cost J = integral of |u|^2 + |p - p_d|^2.

Sampled at the control steps, so a clearance is the smallest over those samples (the NMPC's own constraint holds between them too). The
integrals are taken up to the last control step: the speed term exactly (the command is held over each step,
as the plant holds it), the distance term by the trapezoidal rule, each step's to the goal it
made for.
"""

from __future__ import annotations

import math

import numpy as np

from .metrics import WaypointProgress
from .scenario import box_gap, obstacle_gap


def ship_hull_gap(ship, t: float, p_n: np.ndarray) -> float:
    """Distance (m) from NED point p_n to ship's hull box at time t (0 inside; the box spans the
    draft below the water line and the freeboard above it, as in the MuJoCo scene)."""
    return hull_gap(ship, *ship.pose_at(t), p_n)


def hull_gap(ship, center_n: np.ndarray, psi: float, p_n: np.ndarray) -> float:
    """:func:`ship_hull_gap` with the ship at the water-line point center_n (NED, m), heading psi (rad)."""
    c, s = math.cos(psi), math.sin(psi)
    d = np.asarray(p_n, float) - (center_n + ship.box_center_n)
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])  # into the hull's frame
    return box_gap(local, ship.half_size_mj)


class TrafficMetrics:
    """Accumulates the metrics of the module docstring over a run's control steps.

    progress: the run's waypoint progress, updated at each control step before :meth:`update`
    (by its owner, :class:`uwsim.app.metrics.MissionMetrics`, in a run).
    """

    def __init__(self, progress: WaypointProgress, ships, static_obstacles):
        self.progress, self.ships, self.static = progress, list(ships), list(static_obstacles)
        self.ship_clearance = {s.name: math.inf for s in self.ships}
        self.obstacle_clearance = {o.name: math.inf for o in self.static}
        self.speed_sq_integral = 0.0
        self.distance_sq_integral = 0.0
        self._t_last, self._speed_sq, self._distance_sq = None, 0.0, 0.0

    def update(self, t: float, eta_n: np.ndarray, nu_r_b: np.ndarray, ship_poses: dict | None = None) -> None:
        """One control step at time t (s): pose eta_n (NED), body velocity through the water nu_r_b;
        ``ship_poses``: each ship's {name: (NED position, heading)} at t when known (the plant's
        :meth:`~uwsim.app.scenario_plant.ScenarioPlant.place_ships`), else from its path."""
        progress = self.progress
        if progress.t != float(t):
            raise ValueError(f"TrafficMetrics.update at t = {t!r} s: the waypoint progress was last updated at "
                             f"t = {progress.t!r} s; update it at each control step first")
        p = np.asarray(eta_n[:3], float)
        distance_before = self._goal_distance_sq(p, progress.before)  # to the goal the last step made for
        for ship in self.ships:
            center, psi = ship.pose_at(t) if ship_poses is None else ship_poses[ship.name]
            self.ship_clearance[ship.name] = min(self.ship_clearance[ship.name], hull_gap(ship, center, psi, p))
        for o in self.static:
            self.obstacle_clearance[o.name] = min(self.obstacle_clearance[o.name], obstacle_gap(o, p))
        if self._t_last is not None:  # over the step just ended:
            dt = t - self._t_last
            self.speed_sq_integral += self._speed_sq * dt  # the speed commanded, held: exact
            self.distance_sq_integral += 0.5 * (self._distance_sq + distance_before) * dt  # trapezoid, O(dt^2)
        self._t_last, self._speed_sq = float(t), float(np.dot(nu_r_b[:3], nu_r_b[:3]))
        self._distance_sq = self._goal_distance_sq(p, progress.next)  # to the goal the next step makes for

    def _goal_distance_sq(self, p_n: np.ndarray, next_index: int) -> float:
        """Squared horizontal distance (m^2) to waypoint ``next_index``, the first not reached (the
        last after all)."""
        w = self.progress.w
        if not len(w):
            return 0.0
        goal = w[min(next_index, len(w) - 1)]
        dn, de = float(p_n[0] - goal[0]), float(p_n[1] - goal[1])
        return dn * dn + de * de  # (numpy's sum of the two squares, in plain floats: 10x faster a call)

    def summary(self) -> dict:
        """JSON-ready: the smallest clearances (m, to the hull box / obstacle surface), the speed and
        the goal-distance integrals (the waypoint times are the progress's: metrics.waypoint_times_s)."""
        finite = lambda d: {k: (None if math.isinf(v) else v) for k, v in d.items()}  # noqa: E731
        return {"min_ship_clearance_m": finite(self.ship_clearance),
                "min_obstacle_clearance_m": finite(self.obstacle_clearance),
                "water_speed_sq_integral_m2_s": self.speed_sq_integral,
                "goal_distance_sq_integral_m2_s": self.distance_sq_integral}


__all__ = ["TrafficMetrics", "hull_gap", "ship_hull_gap"]
