"""Seed 003's mission metrics (uwsim.app.metrics) on prescribed histories with known answers."""

import math

import numpy as np
import pytest

from uwsim.dynamics.frames import wrap_angle
from uwsim.app.metrics import MissionMetrics, distance_to_segment, overshoot, settling_time

W = np.array([[10.0, 0.0, 5.0], [10.0, 10.0, 5.0], [0.0, 10.0, 5.0]])
DT = 0.1
A_FIN = 0.1  # rad


def _history():
    """Approach (not counted), two legs flown 1 m beside the segments, then 20 s after the mission.

    Leg 1 (w0 -> w1) at north 11: yaw 0 -> 2.0 -> pi/2 (travel 2.0 + (2.0 - pi/2)); leg 2
    (w1 -> w2) at east 11: yaw pi/2 -> pi + 0.5, written wrapped (travel pi/2 + 0.5). Fins:
    all four 0, A, 0, -A, ... on the legs (each step moves each fin by A).
    """
    rows = []  # (north, east, psi)
    for x in (0.0, 5.0):  # approach: w0 not yet reached
        rows.append((x, 0.0, 0.3 * x))
    rows.append((10.0, 0.0, 0.0))  # w0 reached here (distance 0)
    n1 = 50
    east = np.linspace(0.0, 10.0, n1 + 1)[1:]
    psi1 = np.concatenate([np.linspace(0.0, 2.0, n1 // 2 + 1)[1:], np.linspace(2.0, math.pi / 2, n1 // 2 + 1)[1:]])
    rows += [(11.0, e, p) for e, p in zip(east, psi1)]  # last: (11, 10), 1 m from w1: reached
    n2 = 40
    north = np.linspace(10.0, 0.0, n2 + 1)[1:]
    psi2 = np.linspace(math.pi / 2, math.pi + 0.5, n2 + 1)[1:]
    rows += [(n, 11.0, float(wrap_angle(p))) for n, p in zip(north, psi2)]  # last (0, 11): w2 reached
    legs = len(rows)
    rows += [(0.0, 11.0 + 0.01 * k, 0.0) for k in range(1, 201)]  # 20 s after the mission
    t = DT * np.arange(len(rows))
    fins = np.zeros(len(rows))
    on_legs = np.arange(2, legs) - 2  # from the sample reaching w0 to the one reaching w2
    fins[2:legs] = A_FIN * np.array([0, 1, 0, -1])[on_legs % 4]
    fins[legs:] = 0.05 * np.array([0, 1, 0, -1])[np.arange(len(rows) - legs) % 4]
    return t, np.array(rows), fins, (2, 2 + n1, legs - 1)


def test_mission_metrics_on_a_prescribed_history():
    t, rows, fins, (i0, i1, i2) = _history()
    m = MissionMetrics(W, [1.0, 1.0, 1.0])
    for k in range(len(t)):
        eta = np.array([rows[k, 0], rows[k, 1], 5.0, 0.0, 0.0, rows[k, 2]])
        m.add(t[k], eta, np.full(4, fins[k]))
    r = m.result()
    assert r["waypoint_times_s"] == pytest.approx([t[i0], t[i1], t[i2]], abs=1e-12)
    assert r["mission_completed"] and r["legs_flown"] == 2
    # eq. 17: the yaw travelled on the two legs (closed form above)
    assert r["yaw_total_deviation_rad"] == pytest.approx(2.0 + (2.0 - math.pi / 2) + math.pi / 2 + 0.5, abs=1e-9)
    # every step on the legs moves each of the 4 fins by A_FIN
    assert r["fin_total_deviation_rad"] == pytest.approx(4 * A_FIN * (i2 - i0), abs=1e-12)
    # left-rectangle integral of sum |delta|, computed independently on the arrays
    assert r["fin_angle_integral_rad_s"] == pytest.approx(np.sum(4 * np.abs(fins[i0:i2]) * np.diff(t[i0:i2 + 1])))
    # every sample on the legs is 1 m beside its segment
    assert r["cross_track_rms_m"] == pytest.approx(1.0, abs=1e-12)
    assert r["cross_track_max_m"] == pytest.approx(1.0, abs=1e-12)
    # the last 10 s: fins between -0.05 and 0.05 rad
    assert r["fin_peak_to_peak_final_deg"] == pytest.approx(math.degrees(0.1), abs=1e-9)


def test_mission_not_completed_and_too_few_waypoints():
    m = MissionMetrics(W[:1], [1.0])
    m.add(0.0, np.zeros(6), np.zeros(4))
    r = m.result()
    assert r["yaw_total_deviation_rad"] is None and r["waypoint_times_s"] == [None]
    assert not r["mission_completed"] and r["waypoints_reached"] == 0


def test_distance_to_segment():
    a, b = np.zeros(3), np.array([10.0, 0, 0])
    assert distance_to_segment(np.array([5.0, 3, 4]), a, b) == pytest.approx(5.0)
    assert distance_to_segment(np.array([13.0, 4, 0]), a, b) == pytest.approx(5.0)  # past the end


def test_settling_time_and_overshoot_of_analytic_responses():
    tau, dt = 2.0, 1e-3
    t = np.arange(0.0, 30.0, dt)
    y = 1.0 - np.exp(-t / tau)  # first order: |y - 1| <= 0.02 from tau ln 50 on
    assert settling_time(t, y, 1.0, 0.02) == pytest.approx(tau * math.log(50.0), abs=dt)
    assert overshoot(y, 0.0, 1.0) == 0.0
    zeta, wn = 0.3, 1.0  # second order: overshoot exp(-pi zeta / sqrt(1 - zeta^2))
    wd = wn * math.sqrt(1 - zeta ** 2)
    y2 = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    # sampling error of the peak <= max|y''| dt^2 / 2 ~ wn^2 dt^2 / 2 = 5e-7
    assert overshoot(y2, 0.0, 1.0) == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), abs=1e-6)
    assert overshoot(-y2, 0.0, -1.0) == pytest.approx(overshoot(y2, 0.0, 1.0))
    assert settling_time(t[:100], y[:100], 1.0, 0.02) is None


def test_waypoint_progress_takes_the_waypoints_in_order():
    """Waypoint 1 passed before waypoint 0 does not count; once 0 is reached, 1 and 2 (both
    within tolerance at that sample) count at the same time; ``before`` is the one made for."""
    from uwsim.app.metrics import WaypointProgress

    wp = WaypointProgress([[10.0, 0, 0], [0.0, 0, 0], [10.5, 0, 0]], [0.1, 0.1, 1.0])
    wp.update(0.0, [0.0, 0.0, 0.0])  # on waypoint 1, but 0 is first
    assert wp.times_s == [None, None, None] and wp.next == 0
    wp.update(1.0, [10.0, 0.0, 0.0])  # reaches 0; 2 is within its 1 m too, but 1 comes first
    assert wp.times_s == [1.0, None, None] and (wp.before, wp.next) == (0, 1)
    wp.update(2.0, [0.0, 0.05, 0.0])
    assert wp.times_s == [1.0, 2.0, None] and not wp.completed
    wp.update(3.0, [10.4, 0.0, 0.0])
    assert wp.times_s == [1.0, 2.0, 3.0] and wp.completed and (wp.before, wp.next) == (2, 3)
    with pytest.raises(ValueError, match="3 waypoints but 2 tolerances"):
        WaypointProgress(np.zeros((3, 3)), [1.0, 1.0])


def test_waypoint_progress_several_at_one_sample_and_the_traffic_reads_it():
    """Two waypoints within tolerance at one sample are both reached then; TrafficMetrics reads
    the progress and refuses one not updated at its step."""
    from uwsim.app.metrics import WaypointProgress
    from uwsim.app.mission_metrics import TrafficMetrics

    wp = WaypointProgress([[1.0, 0, 0], [1.2, 0, 0]], [0.5, 0.5])
    traffic = TrafficMetrics(wp, [], [])
    with pytest.raises(ValueError, match="last updated at t = None"):
        traffic.update(0.0, np.zeros(6), np.zeros(6))
    wp.update(0.5, [1.1, 0.0, 0.0])
    assert wp.times_s == [0.5, 0.5] and wp.completed and wp.before == 0
    traffic.update(0.5, np.array([1.1, 0, 0, 0, 0, 0]), np.zeros(6))
    wp.update(1.5, [1.1, 0.0, 0.0])
    traffic.update(1.5, np.array([1.1, 0, 0, 0, 0, 0]), np.zeros(6))
    # all reached: the goal is the last waypoint, 0.1 m away over the 1 s between the samples
    assert traffic.summary()["goal_distance_sq_integral_m2_s"] == pytest.approx(0.1 ** 2, abs=1e-15)
