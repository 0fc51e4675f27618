"""Mission metrics of a run: when each waypoint was reached (in order), the smallest clearance
to each ship and each static obstacle, the integral of the squared speed through the water and
that of the squared horizontal distance to the waypoint being made for (the first not reached;
the last after all are). For seed 001's point mass their sum is the closed-loop value of the
MPC's cost J = integral of |u|^2 + |p - p_d|^2.

Sampled at the control steps, so a time is known to within one control period and a clearance
is the smallest over those samples (the NMPC's own constraint holds between them too). The
integrals are taken up to the last control step: the speed term exactly (the command is held over each step,
as the plant holds it), the distance term by the trapezoidal rule, each step's to the goal it
made for.
"""

from __future__ import annotations

import math

import numpy as np

from .scenario import box_gap, obstacle_gap


def ship_hull_gap(ship, t: float, p_n: np.ndarray) -> float:
    """Distance (m) from NED point p_n to ship's hull box at time t (0 inside; the box spans the
    draft below the water line and the freeboard above it, as in the MuJoCo scene)."""
    center, psi = ship.pose_at(t)
    c, s = math.cos(psi), math.sin(psi)
    d = np.asarray(p_n, float) - (center + ship.box_center_n)
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])  # into the hull's frame
    return box_gap(local, ship.half_size_mj)


class TrafficMetrics:
    """Accumulates the metrics of the module docstring over a run's control steps."""

    def __init__(self, targets, ships, static_obstacles):
        self.targets, self.ships, self.static = list(targets), list(ships), list(static_obstacles)
        self.reached: list[float] = []
        self.ship_clearance = {s.name: math.inf for s in self.ships}
        self.obstacle_clearance = {o.name: math.inf for o in self.static}
        self.speed_sq_integral = 0.0
        self.distance_sq_integral = 0.0
        self._t_last, self._speed_sq, self._distance_sq = None, 0.0, 0.0

    def update(self, t: float, eta_n: np.ndarray, nu_r_b: np.ndarray) -> None:
        """One control step at time t (s): pose eta_n (NED), body velocity through the water nu_r_b."""
        p = np.asarray(eta_n[:3], float)
        distance_before = self._goal_distance_sq(p)  # to the goal the last step made for
        k = len(self.reached)
        if k < len(self.targets) and np.linalg.norm(p - self.targets[k].position_n) <= self.targets[k].tolerance:
            self.reached.append(float(t))
        for ship in self.ships:
            self.ship_clearance[ship.name] = min(self.ship_clearance[ship.name], ship_hull_gap(ship, t, p))
        for o in self.static:
            self.obstacle_clearance[o.name] = min(self.obstacle_clearance[o.name], obstacle_gap(o, p))
        if self._t_last is not None:  # over the step just ended:
            dt = t - self._t_last
            self.speed_sq_integral += self._speed_sq * dt  # the speed commanded, held: exact
            self.distance_sq_integral += 0.5 * (self._distance_sq + distance_before) * dt  # trapezoid, O(dt^2)
        self._t_last, self._speed_sq = float(t), float(np.dot(nu_r_b[:3], nu_r_b[:3]))
        self._distance_sq = self._goal_distance_sq(p)  # to the goal the next step makes for

    def _goal_distance_sq(self, p_n: np.ndarray) -> float:
        """Squared horizontal distance (m^2) to the first waypoint not reached (the last after all)."""
        if not self.targets:
            return 0.0
        goal = self.targets[min(len(self.reached), len(self.targets) - 1)].position_n
        return float(np.sum((p_n[:2] - goal[:2]) ** 2))

    def summary(self) -> dict:
        """JSON-ready: waypoint_times_s (None for one not reached), all_waypoints_reached, the
        smallest clearances (m, to the hull box / obstacle surface), and the speed integral."""
        times = self.reached + [None] * (len(self.targets) - len(self.reached))
        finite = lambda d: {k: (None if math.isinf(v) else v) for k, v in d.items()}  # noqa: E731
        return {"waypoint_times_s": times, "all_waypoints_reached": len(self.reached) == len(self.targets),
                "min_ship_clearance_m": finite(self.ship_clearance),
                "min_obstacle_clearance_m": finite(self.obstacle_clearance),
                "water_speed_sq_integral_m2_s": self.speed_sq_integral,
                "goal_distance_sq_integral_m2_s": self.distance_sq_integral}


__all__ = ["TrafficMetrics", "ship_hull_gap"]
