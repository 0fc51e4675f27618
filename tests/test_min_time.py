"""Minimum time on the LAUV with the Gauss-Newton RTI (controllers/lauv_nmpc_min_time.toml):
through several waypoints in order from several starts, the normalized-time warm start, and
sqpmethod with qrqp (once an IndexError in the shift)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import closed_loop

from uwsim import Simulator
from uwsim.controllers import make_controller
from uwsim.controllers.base import ControlContext, Target
from uwsim.controllers.time_grid import min_time_positions, resample_rows

DT = 0.1
TARGETS = [Target(np.array([15.0, 0.0, 2.0]), 3.0), Target(np.array([22.0, 14.0, 2.0]), 3.0)]


def lauv_loop(overrides, eta0, duration, targets=TARGETS):
    """(positions (n, 3), Euler angles (n, 3), body velocities (n, 6), statuses, extras) per step."""
    sim = Simulator("lauv", dt=0.01, integrator="RK4", current=[0.05, 0.1, 0.0])
    sim.reset(eta0, [1.0, 0, 0, 0, 0, 0])
    ctrl = make_controller("lauv_nmpc_min_time", overrides)
    ctrl.reset(ControlContext(params=sim.params, dt=DT, targets=targets))
    run = closed_loop(sim, ctrl, round(duration / DT))
    extras = [{**e, "predicted_roll": p[:, 3]} for e, p in zip(run.extras, run.predicted_eta)]
    return run.eta[:, :3], run.eta[:, 3:], run.nu, run.statuses, extras


def test_normalized_shift_keeps_the_final_node():
    """After dt the new node k is the old plan at dt + k (T - dt) / N: on a plan linear in time the
    interpolation is exact, the first new node is the old one at dt and the last is the old last."""
    T, dt, N = 5.0, 0.1, 20
    old = (np.arange(N + 1) * T / N)[:, None]  # x(t) = t on the old nodes
    new = resample_rows(old, min_time_positions(T, dt, np.arange(N + 1), N))[:, 0]
    np.testing.assert_allclose(new, dt + np.arange(N + 1) * (T - dt) / N, rtol=0, atol=1e-12)
    assert new[-1] == pytest.approx(T, abs=1e-12)


@pytest.mark.parametrize("eta0", [
    [0.0, 0.0, 2.0, 0.0, 0.0, 0.0],
    [-2.0, -5.0, 2.0, 0.0, 0.0, 0.6],
    [0.0, 4.0, 2.5, 0.0, 0.0, -0.6],
])
def test_lauv_minimum_time_through_waypoints_from_several_starts(eta0):
    """From three starts (offset, turned 35 deg either way, deeper) the LAUV makes both waypoints
    in order with no fallback, the minimum-time phase runs before each (T within its bounds and
    falling about one control period per step: the plan's remaining time counts down), and the
    vehicle comes to rest at the last waypoint."""
    P, A, V, statuses, extras = lauv_loop({}, eta0, 30.0)
    assert statuses.count("ok") == len(statuses), sorted(set(statuses))
    hits = [int(np.argmax(np.linalg.norm(P[:, :2] - t.position_n[:2], axis=1) <= t.tolerance)) for t in TARGETS]
    for t, i in zip(TARGETS, hits):
        assert np.linalg.norm(P[i, :2] - t.position_n[:2]) <= t.tolerance
    assert hits[0] < hits[1]
    T = np.array([e["final_time"] if e["mode"] == "min_time" else np.nan for e in extras])
    goals = [tuple(e["goal_ne"]) for e in extras]
    for t in TARGETS:  # a minimum-time phase aimed at each waypoint
        phase = [i for i, e in enumerate(extras) if e["mode"] == "min_time" and goals[i] == tuple(t.position_n[:2])]
        assert len(phase) >= 10
        Tp = T[phase]
        assert np.all((Tp >= 0.5 - 1e-6) & (Tp <= 10.0 + 1e-6))
        # T - T_next: one control period when the plan is kept (dT_max = 0.5 s bounds it either way)
        assert np.median(-np.diff(Tp)) == pytest.approx(DT, abs=0.05)
    assert extras[-1]["mode"] == "tracking"  # holding the last waypoint
    assert np.linalg.norm(P[-1, :2] - TARGETS[-1].position_n[:2]) <= 3.0
    assert np.linalg.norm(V[-1, :3]) < 0.2  # at rest (m/s), not circling
    assert_roll_bound_held(A, extras)


def assert_roll_bound_held(A, extras, bound=math.radians(15.0), flight_tolerance=math.radians(2.0)):
    """The roll soft bound (15 deg) of lauv_nmpc_min_time holds.

    In every plan it holds at the nodes to the slack the solver reports plus OSQP's primal
    tolerance, eps_abs + eps_rel max(|Ax|, |z|) = 1e-5 + 1e-5 x 30 (the largest entries: positions
    under 30 m here): the goal's slack weighs 1e2 per m^2 against the bound's 1e4 per rad^2, so the
    plan no longer buys a closer last node with roll (it planned 54 deg when both weighed 1e4).
    The flight may exceed it by what the plans leave out: the path between nodes h = T / N apart
    (unconstrained there) and the RTI's linearization (one or two QPs a step, not converged). No
    closed bound on these is tight (at a peak p = 0 and the excess is at most phi''_max (h/2)^2 / 2,
    17 deg at phi''_max = 9.7 rad/s^2, h = 0.5 s); measured 0.2-1.3 deg over the three starts and
    the seed-000 scenario, so the flight is held to 2 deg over the bound (it reached 29.7 before)."""
    slack = max(e["slack_max"] for e in extras)
    for e in extras:
        assert np.abs(e["predicted_roll"]).max() <= bound + slack + 1e-5 * (1 + 30.0)
    assert np.abs(A[:, 0]).max() <= bound + slack + flight_tolerance, np.degrees(np.abs(A[:, 0]).max())


def test_sqp_with_qrqp_in_minimum_time_runs_without_crash():
    """sqpmethod with qrqp in minimum-time mode raised IndexError in the shift on step 2 (a final
    time outside its bounds from the QP). Now such an iterate is a failed step (the fallback takes
    over), and every plan used keeps T within [T_min, T_max]."""
    P, A, V, statuses, extras = lauv_loop({"solver": "sqp", "qpsol": "qrqp", "min_time": {"reach": 100.0}},
                                          [0.0, 0.0, 2.0, 0.0, 0.0, 0.0], 1.0)
    used = [e["final_time"] for e, s in zip(extras, statuses) if s == "ok"]
    assert used and all(0.5 - 1e-6 <= T <= 10.0 + 1e-6 for T in used)
    for e, s in zip(extras, statuses):
        if s != "ok":
            assert "outside its bounds" in e["solver_status"] or "diverging" in e["solver_status"] \
                or e["solver_status"] == "Non_Regular_Sensitivities", e["solver_status"]
    assert all(math.isfinite(x) for x in P.ravel())
