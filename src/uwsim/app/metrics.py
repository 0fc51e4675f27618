"""Seed 003's mission metrics, accumulated as a run goes (bounded memory).

Seed 003 (Sudirman, Rameli et al., Sec. II.E, eqs. 15-17) splits a trajectory into legs
between consecutive waypoints w_{i-1}, w_i. With depth, roll and pitch held, the energy of
a leg is k1 Dx + k2 Dy + k3 D_psi (eq. 16); at a held speed Dx and Dy are fixed by the
waypoints, so the heading controller's share is measured by the *total yaw deviation*

    T_energy = sum_{i=1..N} D_psi(w_{i-1}, w_i)                          (eq. 17)

where D_psi over a leg is the yaw angle travelled on it, sum_k |wrap(psi_{k+1} - psi_k)|
(rad): a heading that overshoots and swings back travels further than the turn itself.
The seed's "total amount of rudder and fin angles (angular deviations from zero)" is the
same sum for the fins: sum over the legs, the control steps and the fins of
|delta_{k+1} - delta_k| (rad), the total fin travel. The legs run from the first waypoint
reached to the last one (the scenario's waypoints in order; each counts as reached when
the vehicle first comes within its tolerance after reaching the one before:
:class:`WaypointProgress`, the run's one record of which waypoints were reached and when).

Also: the time each waypoint is reached, the cross-track error (distance to the segment
w_{i-1} w_i being flown, RMS and max over the legs), the fin-angle integral
int sum_fins |delta| dt over the legs (not the seed's metric: reported for comparison),
and the fins' peak-to-peak angle over the last ``window_s`` of the run (a sustained
oscillation keeps it large; a settled loop brings it to zero).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..dynamics.frames import wrap_angle


def distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance (m) from point p to the segment a-b (NED, m)."""
    ab = b - a
    L2 = float(ab @ ab)
    s = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / L2))
    return float(np.linalg.norm(p - (a + s * ab)))


class WaypointProgress:
    """The waypoints, taken in order, reached so far and when: the one reach rule of a run.

    Waypoint i counts as reached at the first sample, from the one that reached waypoint i-1
    on, at which |p_n - w_i| <= tol_i (several can be reached at one sample). Sampled at the
    control steps, so a time is known to within one control period.

    positions_n: (N, 3) NED positions (m); tolerances: (N,) radii (m).
    """

    def __init__(self, positions_n, tolerances):
        self.w = np.asarray(positions_n, float).reshape(-1, 3)
        self.tol = np.asarray(tolerances, float).reshape(-1)
        if self.tol.shape != (len(self.w),):
            raise ValueError(f"WaypointProgress: {len(self.w)} waypoints but {self.tol.size} tolerances")
        self.times_s: list[float | None] = [None] * len(self.w)
        self.next = 0
        """Index of the waypoint being made for (N once all are reached)."""
        self.before = 0
        """``next`` before the last update: the waypoint made for over the step that ended there."""
        self.t: float | None = None
        """Time (s) of the last update."""

    def update(self, t: float, p_n: np.ndarray) -> None:
        """One sample: time t (s), position p_n (NED, m)."""
        p_n = np.asarray(p_n, float)
        self.before, self.t = self.next, float(t)
        while self.next < len(self.w) and np.linalg.norm(p_n - self.w[self.next]) <= self.tol[self.next]:
            self.times_s[self.next] = float(t)
            self.next += 1

    @property
    def completed(self) -> bool:
        """True when there are waypoints and all are reached."""
        return bool(len(self.w)) and self.next == len(self.w)


class MissionMetrics:
    """Streaming seed 003 metrics over a run sampled at the control period.

    waypoints_n: (N, 3) NED positions (m); tolerances: (N,) radii (m); window_s: the
    final window (s) for the fins' peak-to-peak angle. It owns the run's
    :class:`WaypointProgress` (:attr:`progress`, updated by :meth:`add`).
    """

    def __init__(self, waypoints_n, tolerances, *, window_s: float = 10.0):
        self.progress = WaypointProgress(waypoints_n, tolerances)
        self.w = self.progress.w
        self.window_s = float(window_s)
        self.yaw_travel = 0.0
        self.fin_travel = 0.0
        self.fin_integral = 0.0
        self.xte_sq = 0.0
        self.xte_max = 0.0
        self.xte_time = 0.0
        self.prev: tuple[float, float, np.ndarray] | None = None
        self.recent: deque[tuple[float, np.ndarray]] = deque()

    def _on_legs(self) -> bool:
        """Between reaching the first waypoint and reaching the last one."""
        return 0 < self.progress.next < len(self.w)

    def add(self, t: float, eta: np.ndarray, fin_angles: np.ndarray) -> None:
        """One sample: time (s), pose eta (NED m, ZYX rad), fin angles (rad)."""
        p, psi = np.asarray(eta[:3], float), float(eta[5])
        fins = np.asarray(fin_angles, float).copy()
        if self.prev is not None and self._on_legs():
            t0, psi0, fins0 = self.prev
            dt = t - t0
            self.yaw_travel += abs(float(wrap_angle(psi - psi0)))
            self.fin_travel += float(np.abs(fins - fins0).sum())
            self.fin_integral += float(np.abs(fins0).sum()) * dt
            k = self.progress.next
            e = distance_to_segment(p, self.w[k - 1], self.w[k])
            self.xte_sq += e * e * dt
            self.xte_time += dt
            self.xte_max = max(self.xte_max, e)
        self.progress.update(t, p)
        self.prev = (t, psi, fins)
        self.recent.append((t, fins))
        while self.recent and self.recent[0][0] < t - self.window_s:
            self.recent.popleft()

    def result(self) -> dict:
        """The metrics (names carry their units); leg metrics are None with fewer than 2 waypoints."""
        legs, progress = len(self.w) >= 2, self.progress
        done = max(0, progress.next - 1)
        out = {
            "waypoint_times_s": list(progress.times_s),
            "waypoints_reached": progress.next,
            "mission_completed": progress.completed,
            "legs_flown": done,
            "yaw_total_deviation_rad": self.yaw_travel if legs else None,
            "fin_total_deviation_rad": self.fin_travel if legs else None,
            "fin_angle_integral_rad_s": self.fin_integral if legs else None,
            "cross_track_rms_m": math.sqrt(self.xte_sq / self.xte_time) if legs and self.xte_time > 0 else None,
            "cross_track_max_m": self.xte_max if legs and self.xte_time > 0 else None,
            "fin_peak_to_peak_final_deg": None,
        }
        if self.recent and self.recent[0][1].size:
            angles = np.array([f for _, f in self.recent])
            out["fin_peak_to_peak_final_deg"] = float(np.degrees((angles.max(axis=0) - angles.min(axis=0)).max()))
        return out


def settling_time(t: np.ndarray, y: np.ndarray, target: float, band: float) -> float | None:
    """The first time (s) from which |y - target| <= band to the end of the record (None if
    the last sample is outside the band): the settling time of a step response."""
    outside = np.flatnonzero(np.abs(np.asarray(y, float) - target) > band)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])


def overshoot(y: np.ndarray, y0: float, target: float) -> float:
    """How far y goes past the target, in the direction of the step from y0 (units of y; 0 if
    it never passes). For a regulation to the target from an offset y0, the largest excursion
    to the other side."""
    direction = np.sign(target - y0) or 1.0
    return float(max(0.0, np.max(direction * (np.asarray(y, float) - target))))
