"""Missions of seed 000 in kind on the 6DOF NMPC: the minimum-time goal taken through the
waypoints in order, static obstacles kept clear between the shooting nodes, a box met head-on
passed by the detour rule (without it, the box's flat face leaves the Gauss-Newton SQP no
sideways gradient and ODIN stops in front of it, clear but stuck), and ships that loop."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import closed_loop

from uwsim import Simulator
from uwsim.controllers import make_controller
from uwsim.controllers.base import ControlContext, Target
from uwsim.app.scenario import Obstacle, obstacle_gap, vehicle_radius

DT = 0.1


def odin_loop(controller, overrides, eta0, duration, targets=(), obstacles=()):
    """Positions (n, 3) after each control step, the statuses and info.extra of each step."""
    sim = Simulator("odin", dt=0.01, integrator="RK4")
    sim.reset(eta0, np.zeros(6))
    ctrl = make_controller(controller, overrides)
    ctrl.reset(ControlContext(params=sim.params, dt=DT, targets=targets, static_obstacles=obstacles,
                              vehicle_radius=vehicle_radius("odin")))
    run = closed_loop(sim, ctrl, round(duration / DT))
    return run.eta[:, :3], run.statuses, run.extras


def test_minimum_time_aims_at_each_waypoint_in_order():
    """In minimum-time mode with follow_targets the goal constraint aims at the first waypoint not
    yet reached, in the mission's order, and holds only the last: from (0, 3) the second waypoint
    (4, 4) is nearer than the first (4, 0), yet the goal is the first; within the first's
    tolerance it is the second; within hold_radius of the second the controller holds it."""
    sim = Simulator("odin")
    targets = [Target(np.array([4.0, 0.0, 5.0]), 0.3), Target(np.array([4.0, 4.0, 5.0]), 0.3)]
    ctrl = make_controller("odin_nmpc_rti", {"mode": "min_time", "follow_targets": True,
                                             "min_time": {"hold_radius": 0.2}})
    ctrl.reset(ControlContext(params=sim.params, dt=DT, targets=targets))
    seen = []
    for p in ([0.0, 3.0], [3.9, 0.1], [4.0, 3.9]):
        _, info = ctrl(0.0, np.array([p[0], p[1], 5.0, 0, 0, 0]), np.zeros(6))
        seen.append((info.extra["mode"], tuple(info.extra["goal_ne"])))
    assert seen == [("min_time", (4.0, 0.0)), ("min_time", (4.0, 4.0)), ("tracking", (4.0, 4.0))]


@pytest.mark.parametrize("obstacle", [
    Obstacle("pillar", "cylinder", position=(4.0, 0.2, 5.0), size=(0.6, 3.0)),
    Obstacle("rock", "sphere", position=(4.0, 0.2, 5.0), size=(0.6,)),
])
def test_static_obstacle_is_kept_clear_at_and_between_nodes(obstacle):
    """ODIN goes 8 m north (odin_nmpc, nodes 0.3 s apart) past an obstacle on its route. Its
    centre must keep clearance 0.5 m + its radius (0.36 m) from the surface at the nodes plus the
    inter-node margin |v| h/2; between nodes the distance can then fall short only by the
    second-order term a_max h^2/8 = 2 cm (ODIN braking at 1.35 m/s^2, tests/test_closed_loop.py)
    and by sampling the closed loop at 0.1 s: v^2 dt^2 / (8 d) < 1 mm here."""
    goal = [8.0, 0.0, 5.0]
    P, statuses, extras = odin_loop(
        "odin_nmpc", {"setpoint": {"position": goal}, "follow_targets": False,
                      "obstacles": {"max_obstacles": 1, "clearance": 0.5}},
        [0.0, 0.0, 5.0, 0, 0, 0], 20.0, obstacles=(obstacle,))
    assert set(statuses) == {"ok"}
    slack = max(e["obstacle_slack_max"] for e in extras)
    keep = 0.5 + vehicle_radius("odin")
    gaps = np.array([obstacle_gap(obstacle, p) for p in P])
    assert gaps.min() >= keep - 0.02 - 1e-3 - slack, (gaps.min(), slack)
    assert gaps.min() < keep + 0.3  # the obstacle was in the way: the constraint was (nearly) active
    assert np.linalg.norm(P[-1] - goal) < 0.2


def test_mission_metrics_against_hand_values():
    """A vehicle moving north at 1 m/s through the water, sampled every 0.1 s for 3 s, waypoints at
    1 m and 2 m (tolerance 1e-6), a ship standing 10 m east with its 12 m hull along east: waypoint
    times 1.0 s and 2.0 s; int |u|^2 = 3 m^2/s (exact: u held); the distance integral
    int_0^1 (1 - t)^2 + int_1^2 (2 - t)^2 + int_2^3 (t - 2)^2 = 1, which the trapezoidal rule
    over-estimates by exactly h^2/12 * f'' * 3 s = 0.005; the hull box's nearest end is 10 - 6 = 4 m
    away (the vehicle inside the ship's draft, abeam of its beam)."""
    from uwsim.app.metrics import WaypointProgress
    from uwsim.app.mission_metrics import TrafficMetrics
    from uwsim.app.world import Ship

    progress = WaypointProgress([[1.0, 0.0, 1.0], [2.0, 0.0, 1.0]], [1e-6, 1e-6])
    ship = Ship("moored", np.array([[1.5, 10.0], [1.5, 11.0]]), speed=0.0, loop=False, length=12.0, beam=4.0,
                draft=3.0)
    m = TrafficMetrics(progress, [ship], [])
    for k in range(31):
        t = 0.1 * k
        eta = np.array([t, 0.0, 1.0, 0, 0, 0])
        progress.update(t, eta[:3])
        m.update(t, eta, np.array([1.0, 0, 0, 0, 0, 0]))
    out = m.summary()
    assert progress.times_s == pytest.approx([1.0, 2.0], abs=1e-12)
    assert progress.completed
    assert out["water_speed_sq_integral_m2_s"] == pytest.approx(3.0, abs=1e-12)
    assert out["goal_distance_sq_integral_m2_s"] == pytest.approx(1.005, abs=1e-12)
    assert out["min_ship_clearance_m"]["moored"] == pytest.approx(4.0, abs=1e-12)


def test_traffic_metrics_from_the_placed_ship_poses_equal_those_from_the_paths():
    """TrafficMetrics.update given the ship poses the plant placed at t (what the runner passes) gives
    the very numbers it computes from the ships' paths itself: a ship sailing a bent lane past a
    vehicle that turns, 40 s at 0.5 s steps (the same arithmetic, so equal to the bit)."""
    from uwsim.app.metrics import WaypointProgress
    from uwsim.app.mission_metrics import TrafficMetrics
    from uwsim.app.world import Ship

    ship = Ship("ferry", np.array([[40.0, -30.0], [0.0, 0.0], [-20.0, 40.0]]), speed=2.0, loop=True, length=30.0,
                beam=8.0, draft=2.0)
    metrics = [TrafficMetrics(WaypointProgress([[10.0, 5.0, 2.0], [0.0, 20.0, 2.0]], [1.0, 1.0]), [ship], [])
               for _ in range(2)]
    for k in range(81):
        t = 0.5 * k
        eta = np.array([8.0 * np.sin(0.05 * t), 0.4 * t, 2.0, 0.0, 0.0, 0.1 * t])
        for m, poses in zip(metrics, (None, {ship.name: ship.pose_at(t)})):
            m.progress.update(t, eta[:3])
            m.update(t, eta, np.array([1.2, 0.1, 0.0, 0.0, 0.0, 0.05]), poses)
    from_paths, from_poses = (m.summary() for m in metrics)
    assert from_poses == from_paths and 0.0 < from_paths["min_ship_clearance_m"]["ferry"] < 40.0


def test_current_forecast_along_the_horizon_improves_station_keeping():
    """ODIN holds (0, 0, 5) for 12 s while a tidal current sin-swings east at 0.5 m/s amplitude
    (period 30 s). odin_nmpc_rti with ``forecast`` puts the known field into its model along
    the horizon, and its estimator then estimates only the residual: its current estimate
    (forecast + residual) stays within 1 cm/s of the truth (3 mm/s rms measured, after the first
    2 s), and it holds the position ten times closer (0.16 mm rms measured) than the same MPC
    holding its estimated current constant over the horizon (13.9 mm), whose estimate lags a
    current that keeps changing (0.10 m/s rms)."""
    from uwsim.dynamics.currents import FieldCurrent
    from uwsim.dynamics.flow_forecast import FlowForecast

    forecast = FlowForecast("tidal", (0.0, 0.0, 0.0), (0.0, 0.5, 0.0), 30.0)
    current = FieldCurrent(lambda t, p: forecast.velocity_n(t, p[1]), lambda t, p: forecast.acceleration_n(t, p[1]))
    errors, residuals = {}, {}
    for use in (True, False):
        sim = Simulator("odin", dt=0.01, integrator="RK4", current=current)
        sim.reset([0.0, 0.0, 5.0, 0, 0, 0], np.zeros(6))
        ctrl = make_controller("odin_nmpc_rti", {"forecast": use, "follow_targets": False,
                                                 "setpoint": {"position": [0.0, 0.0, 5.0]}})
        ctrl.reset(ControlContext(params=sim.params, dt=DT, current_forecast=forecast))
        run = closed_loop(sim, ctrl, 120)
        assert run.statuses == ["ok"] * 120
        res = [np.linalg.norm(e["current_estimate_n"] - current.velocity(t, eta[:3]))
               for t, eta, e in zip(run.t, run.eta_in, run.extras)]
        err = np.linalg.norm(run.eta[:, :3] - [0.0, 0.0, 5.0], axis=1)
        errors[use], residuals[use] = np.sqrt(np.mean(np.square(err))), np.sqrt(np.mean(np.square(res[20:])))
    assert residuals[True] < 0.01 < residuals[False]
    assert errors[True] < 0.1 * errors[False]


@pytest.mark.parametrize("spec", [
    {"type": "constant", "velocity": [0.2, -0.1, 0.0]},
    {"type": "tidal", "velocity": [0.0, 0.1, 0.0], "amplitude": [0.1, 0.15, 0.0], "period": 120.0},
    {"type": "jet", "amplitude": [1.1, 0.0, 0.0], "period": 1.0, "center_east": 0.2, "width": 0.3},
])
def test_forecast_is_the_plant_current(spec):
    """The forecast a controller gets (uwsim.dynamics.flow_forecast) is the field the plant feels
    (uwsim.app.scenario_plant.current_from_spec), for the deterministic current types, at arbitrary
    times and places (to round-off); numbers and CasADi symbols give the same values. Its acceleration is
    the plant's material one: exact for the tidal field, against the plant's central differences
    (h_t = 1e-4 s: truncation h^2/6 (2 pi)^3 1.1 ~ 5e-7 m/s^2) for the jet."""
    import casadi as ca

    from uwsim.dynamics.flow_forecast import FlowForecast
    from uwsim.app.scenario_plant import current_from_spec
    from uwsim.app.scenario import CurrentSpec

    cs = CurrentSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()})
    plant, forecast = current_from_spec(cs), FlowForecast.from_spec(cs)
    t_s, e_s = ca.SX.sym("t"), ca.SX.sym("e")
    symbolic = ca.Function("f", [t_s, e_s], [forecast.velocity_n(t_s, e_s)])
    rng = np.random.default_rng(0)
    for t, n, e in zip(rng.uniform(0, 200, 5), rng.uniform(-5, 5, 5), rng.uniform(-1, 1, 5)):
        p = np.array([n, e, 3.0])
        assert np.allclose(forecast.velocity_n(t, e), plant.velocity(t, p), atol=1e-14)
        assert np.allclose(np.asarray(symbolic(t, e)).ravel(), plant.velocity(t, p), atol=1e-14)
        assert np.allclose(forecast.acceleration_n(t, e), plant.acceleration(t, p), atol=1e-6)


def _out_and_back_east(t, speed=1.5, start=-30.0, length=60.0):
    """East (m) of a ship sailing a straight lane of ``length`` from ``start`` and back, for ever:
    a triangle wave of period 2 length / speed (closed form, independent of Ship.pose_at)."""
    phase = (speed * t / length) % 2.0
    return start + length * (phase if phase <= 1.0 else 2.0 - phase)


def test_looping_ship_on_an_open_lane_turns_back_and_the_nmpc_predicts_it():
    """A ship with loop = true on the open lane (15, -30) -> (15, 30) at 1.5 m/s sails it there and
    back (the lane closed by a leg back to its start), never jumping: sampled every 0.01 s over two
    round trips, no step exceeds speed x 0.01 s (1e-9 m round-off), and the positions match the
    closed-form triangle wave to 1e-9 m. (Before, it jumped 60 m back to the start at t = 40 s.)
    The NMPC's prediction of it at its shooting nodes, made at t = 39 s with the turn at t = 40 s
    inside the 2 s horizon, is where it will be (the same closed form, 1e-9 m), and the travel it
    allows for between nodes (the inter-node margin's ship term) is at most speed x h/2."""
    from uwsim.app.world import Ship, ships_positions_ne

    ship = Ship("ferry", np.array([[15.0, -30.0], [15.0, 30.0]]), speed=1.5, loop=True, length=12.0,
                beam=4.0, draft=3.0)
    t = np.arange(0.0, 160.0, 0.01)
    track = np.array([ships_positions_ne([ship], tk)[0] for tk in t])
    assert np.max(np.linalg.norm(np.diff(track, axis=0), axis=1)) <= 1.5 * 0.01 + 1e-9
    np.testing.assert_allclose(track[:, 0], 15.0, atol=1e-9)
    np.testing.assert_allclose(track[:, 1], [_out_and_back_east(tk) for tk in t], atol=1e-9)

    sim = Simulator("odin")
    ctrl = make_controller("odin_nmpc_rti", {"obstacles": {"max_obstacles": 1}})
    ctrl.reset(ControlContext(params=sim.params, dt=DT, ship_positions=lambda tq: ships_positions_ne([ship], tq)))
    problem, h, t0 = ctrl.tracking, ctrl.h, 39.0
    assert t0 < 40.0 < t0 + problem.N * h  # the turn lies inside the horizon
    x = ctrl.model.augment(np.array([5.0, 25.0, 5.0, 0, 0, 0, 0, 0, 0, 0, 0, 0]))
    pos, _, active, steps, _ = ctrl._obstacles(t0, h, problem, x)
    assert active[0] == 1.0
    nodes = t0 + h * np.arange(1, problem.N + 1)
    np.testing.assert_allclose(pos[:, 0, 0], 15.0, atol=1e-9)
    np.testing.assert_allclose(pos[:, 0, 1], [_out_and_back_east(tk) for tk in nodes], atol=1e-9)
    assert np.max(steps[:, 0]) <= 1.5 * h / 2 + 1e-9


def test_detour_waypoint_goes_round_the_nearer_corners():
    """A box footprint at (5, 0) with half sizes (0.5, 1.5), keep 1 m, margin 0.5 m: its keep
    rectangle spans north 3.5..6.5, east -2.5..2.5, and the widened corners sit at north 3 or 7,
    east +-3. From just west of the route the way round starts at the south-west corner, from just
    east at the south-east one; from beside the box it is the north corner on that side; from
    inside the keep rectangle (the clearance is soft) as from its nearest boundary point; with the
    line clear (past the box, or the box off the route) it is the goal."""
    from uwsim.controllers.static_obstacles import Footprint, detour_waypoint

    box = Footprint("block", np.array([5.0, 0.0]), np.array([0.5, 1.5]), 1.0)
    goal = np.array([10.0, 0.0])
    cases = {(0.0, -0.1): (3.0, -3.0), (0.0, 0.1): (3.0, 3.0), (5.0, 3.2): (7.0, 3.0), (8.0, 0.0): (10.0, 0.0),
             (3.7, -0.3): (3.0, -3.0), (5.0, 2.3): (7.0, 3.0)}
    for p, want in cases.items():
        np.testing.assert_allclose(detour_waypoint(np.array(p), goal, [box], 0.5), want, atol=1e-12)
    off_route = Footprint("aside", np.array([5.0, 10.0]), np.array([0.5, 1.5]), 1.0)
    np.testing.assert_allclose(detour_waypoint(np.zeros(2), goal, [off_route], 0.5), goal, atol=0)


def test_box_met_head_on_is_passed_with_its_clearance():
    """A box (half sizes 0.5 x 1.5 x 3 m) stands across ODIN's straight route from (0, 0) to
    (10, 0) at 5 m depth, its flat face square to it. With ``obstacles.detour`` the reference goes
    round the box's corners, and ODIN (odin_nmpc) reaches the goal (within 5 cm at 30 s), with no
    fallback, keeping clearance 0.5 m + its radius from the box between nodes to the same
    second-order terms as the round obstacles above (2 cm + 1 mm), less any slack taken. (Without
    the detour it stops 6.6 m short, in front of the face.)"""
    box = Obstacle("block", "box", position=(5.0, 0.0, 5.0), size=(0.5, 1.5, 3.0))
    goal = [10.0, 0.0, 5.0]
    P, statuses, extras = odin_loop(
        "odin_nmpc", {"setpoint": {"position": goal}, "follow_targets": False,
                      "obstacles": {"max_obstacles": 1, "clearance": 0.5, "detour": True}},
        [0.0, 0.0, 5.0, 0, 0, 0], 30.0, obstacles=(box,))
    assert set(statuses) == {"ok"}
    slack = max(e["obstacle_slack_max"] for e in extras)
    gaps = np.array([obstacle_gap(box, p) for p in P])
    assert gaps.min() >= 0.5 + vehicle_radius("odin") - 0.02 - 1e-3 - slack, (gaps.min(), slack)
    assert np.linalg.norm(P[-1] - goal) < 0.05


@pytest.mark.slow
def test_odin_traffic_holds_roll_and_pitch_through_the_dodge(tmp_path):
    """odin_goal_ship_traffic for 30 s, through the ship's crossing (15-25 s): no fallback; roll and
    pitch within their 10 deg soft bounds plus the largest plan slack plus what is left between
    samples h/2 = 0.3 s apart (nodes and midpoints, ``soft_bounds_midpoints``): at a peak the rate
    is zero, so the excess is at most phi''_max (h/4)^2 / 2, phi''_max = (40 N m - (z_g W - z_b B)
    sin 10 deg) / (I + added inertia) = 4.8 (roll), 5.0 (pitch) rad/s^2 from ODIN's parameters: 3.1,
    3.2 deg. The ship is kept clear: 7 m (radius 5 + clearance 2) from its centre, less the
    obstacle slack, is at least 7 - |(6, 2)| = 0.68 m from its 12 x 4 m hull box."""
    import dataclasses
    import math

    from uwsim.app.mission_metrics import ship_hull_gap
    from uwsim.app.runner import Run
    from uwsim.app.scenario import load_scenario

    sc = load_scenario("odin_goal_ship_traffic")
    sc = dataclasses.replace(sc, duration=30.0).with_outputs(mcap=False, rrd=False, plots=False)
    run = Run(sc, tmp_path / "run", progress=False)
    inner, angles, statuses, slacks, oslacks, gaps = run.controller, [], [], [], [], []

    class Logged:
        def reset(self, context):
            inner.reset(context)

        def __call__(self, t, eta, nu):
            cmd, info = inner(t, eta, nu)
            angles.append(np.array(eta[3:5], float))
            statuses.append(info.status)
            slacks.append(info.extra["slack_max"])
            oslacks.append(info.extra["obstacle_slack_max"])
            gaps.append(ship_hull_gap(run.ships[0], t, np.asarray(eta[:3], float)))
            return cmd, info

    run.controller = Logged()
    run.execute()
    assert set(statuses) == {"ok"}
    # the attitude slack, 1e6 per rad^2 + 1e5 per rad against the ship's 1e5 per m^2 + 1e4 per m, is
    # left for the closest approach only: under 1 deg (0.006 rad measured; 0.16 rad with 1e5 + 1e3)
    assert max(slacks) < math.radians(1.0), max(slacks)
    p = Simulator("odin").params
    h, bound = 0.6, math.radians(10.0)
    for axis in (0, 1):  # roll, pitch
        restoring = (p.r_g[2] * p.W - p.r_b[2] * p.B) * math.sin(bound)
        accel = (40.0 - restoring) / (p.I_o[axis, axis] + p.M_A[3 + axis, 3 + axis])
        peak = np.abs(np.array(angles)[:, axis]).max()
        assert peak <= bound + max(slacks) + accel * (h / 4) ** 2 / 2, (axis, math.degrees(peak))
    assert min(gaps) >= 7.0 - math.hypot(6.0, 2.0) - max(oslacks), (min(gaps), max(oslacks))
