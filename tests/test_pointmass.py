"""Seed 001's point-mass AUV: the plant against the formula, the MPC against an independent
collocation of the same optimal control problem, obstacle clearance at and between the nodes,
and the shipped scenarios end to end."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad

from uwsim.controllers import ControlContext, make_controller
from uwsim.dynamics.currents import FieldCurrent
from uwsim.dynamics.flow_forecast import FlowForecast
from uwsim import load_params
from uwsim.plant.pointmass import PointMassSimulator, rk4_step
from uwsim.app.scenario import Obstacle, obstacle_gap

ROOT = Path(__file__).resolve().parents[1]
A, WIDTH = 1.1, 0.3  # seed 001's jet: 1.1 exp(-(y/0.3)^2) cos(2 pi t), northward
JET = FlowForecast("jet", (0.0, 0.0, 0.0), (A, 0.0, 0.0), 1.0, 0.0, WIDTH)


def seed_flow(t, y):
    """Seed 001's flow written out here, independently of uwsim.dynamics.flow_forecast."""
    return A * math.exp(-((y / WIDTH) ** 2)) * math.cos(2 * math.pi * t)


def jet_current():
    return FieldCurrent(lambda t, p: np.array([seed_flow(t, p[1]), 0.0, 0.0]))


# ------------------------------------------------------------------ plant
@pytest.mark.parametrize("u, y0", [((0.3, 0.0), 0.1), ((0.2, 0.4), -0.6)])
def test_plant_follows_the_seed_formula(u, y0):
    """x(t) = x0 + u1 t + int_0^t 1.1 exp(-((y0 + u2 s)/0.3)^2) cos(2 pi s) ds, y = y0 + u2 t.

    The integral by adaptive quadrature (epsabs 1e-12); the plant is RK4 with h = 2.5 ms, whose
    global error ~ h^4 max|d^5 x/dt^5| t = 4e-11 (2 pi)^5 1.1 (1 + 2 u2 / 0.3)^5 3 s < 1e-6 m for
    these inputs; asserted to 1e-7 m after 3 s (the measured error is ~1e-11)."""
    sim = PointMassSimulator("pointmass", dt=0.01, current=jet_current())
    sim.reset([0.5, y0, 1.0, 0, 0, 0])
    sim.set_actuator_commands(u)
    for step in range(1, 301):
        sim.step(1)
        if step % 100:
            continue
        t = sim.time
        integral = quad(lambda s: seed_flow(s, y0 + u[1] * s), 0.0, t, epsabs=1e-12, epsrel=1e-12, limit=200)[0]
        expected = np.array([0.5 + u[0] * t + integral, y0 + u[1] * t, 1.0])
        assert np.allclose(sim.eta[:3], expected, atol=1e-7, rtol=0)
        assert np.allclose(sim.eta[3:], 0.0)
    v_expected = np.array([u[0] + seed_flow(sim.time, sim.eta[1]), u[1], 0.0])
    assert np.allclose(sim.nu[:3], v_expected, atol=1e-12)  # x' = u1 + flow, y' = u2
    assert np.allclose(sim.nu_r[:2], u)


def test_plant_rejects_a_wrench():
    sim = PointMassSimulator("pointmass")
    sim.apply_body_wrench(np.zeros(6))  # a zero wrench is accepted
    with pytest.raises(Exception, match="velocity commands"):
        sim.apply_body_wrench([1.0, 0, 0, 0, 0, 0])


# ------------------------------------------------------------------ MPC vs collocation
def point_mass_mpc(overrides=None, targets=(), obstacles=()):
    ctrl = make_controller("pointmass_mpc", overrides or {})
    ctrl.reset(ControlContext(params=load_params("pointmass"), dt=0.05, targets=targets, current_forecast=JET,
                              static_obstacles=obstacles, vehicle_radius=0.05))
    return ctrl


def collocation_optimum(p0, t0, goal, T, intervals, u_max=1.0, degree=3):
    """min int_t0^{t0+T} |u|^2 + |p - goal|^2 s.t. the seed's dynamics and |u_i| <= u_max, by direct
    collocation at Legendre points (``degree``) on ``intervals`` equal intervals, u constant on each,
    solved once by IPOPT. Returns (optimal cost, interval times, inputs, node positions)."""
    tau = np.append(0.0, ca.collocation_points(degree, "legendre"))
    # Lagrange basis on tau: C[j, r] = l_j'(tau_r), D[j] = l_j(1), B[j] = int_0^1 l_j
    C, D, B = np.zeros((degree + 1, degree + 1)), np.zeros(degree + 1), np.zeros(degree + 1)
    for j in range(degree + 1):
        poly = np.poly1d([1.0])
        for r in range(degree + 1):
            if r != j:
                poly *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[j] = poly(1.0)
        C[j] = np.polyder(poly)(tau)
        B[j] = np.polyint(poly)(1.0)
    h = T / intervals
    opti = ca.Opti()
    U = opti.variable(2, intervals)
    P = opti.variable(2, intervals + 1)
    Z = [opti.variable(2, degree) for _ in range(intervals)]
    opti.subject_to(P[:, 0] == p0)
    cost = 0
    for i in range(intervals):
        pts = [P[:, i]] + [Z[i][:, r] for r in range(degree)]
        for r in range(1, degree + 1):
            dp = sum(C[j, r] * pts[j] for j in range(degree + 1))
            t = t0 + (i + tau[r]) * h
            y = pts[r][1]
            f = ca.vertcat(U[0, i] + A * ca.exp(-((y / WIDTH) ** 2)) * ca.cos(2 * math.pi * t), U[1, i])
            opti.subject_to(dp == h * f)
            e = pts[r] - goal
            cost += B[r] * h * (ca.sumsqr(U[:, i]) + ca.sumsqr(e))
        opti.subject_to(P[:, i + 1] == sum(D[j] * pts[j] for j in range(degree + 1)))
    opti.subject_to(opti.bounded(-u_max, ca.vec(U), u_max))
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10})
    sol = opti.solve()
    return float(sol.value(cost)), t0 + h * np.arange(intervals), np.asarray(sol.value(U)).T, np.asarray(sol.value(P)).T


def true_cost(p0, t0, goal, u_seq, h, substeps=50):
    """J of a piecewise-constant input sequence on the true plant: RK4 (uwsim.plant.pointmass) with
    h / substeps, the state integral by the trapezoidal rule on that grid (error ~ 1e-7 here)."""
    current = jet_current()
    p, t, J = np.array([p0[0], p0[1], 1.0]), t0, 0.0
    dt = h / substeps
    for u in u_seq:
        for _ in range(substeps):
            e0 = np.sum((p[:2] - goal) ** 2)
            p = rk4_step(current, t, p, u, dt)
            t += dt
            J += dt * (float(u @ u) + 0.5 * (e0 + np.sum((p[:2] - goal) ** 2)))
    return J


def test_mpc_solves_the_seed_problem_as_collocation_does():
    """The MPC's optimal plan from (0, -1) at t = 0.3 s towards (2, 1) over its 2 s horizon,
    against the continuous problem solved independently by collocation with u on a 10x finer
    grid. The collocation optimum J_c is a lower bound (up to its own error, ~1e-6) on the true
    cost J_m of the MPC's piecewise-constant inputs; restricting u to steps of h costs at most
    ~ (h^2 / 12) int |u'|^2 (the mean-square error of a step approximation of a smooth u, which is
    what a first-order-optimal cost loses), doubled for the state response: asserted. Also the
    MPC's own value of J (trapezoidal rule) equals J_m to O(h^2) and the first input agrees."""
    goal, p0, t0 = np.array([2.0, 1.0]), np.array([0.0, -1.0]), 0.3
    ctrl = point_mass_mpc()
    s = ctrl.settings
    T, h = s.horizon * s.prediction_dt, s.prediction_dt
    sol = ctrl.plan(t0, p0, 1.0, np.array([0.0, 0.0, 1.0]), goal)
    assert sol.ok, sol.status
    J_c, t_c, u_c, P_c = collocation_optimum(p0, t0, goal, T, 10 * s.horizon)
    J_m = true_cost(p0, t0, goal, sol.u, h)
    du = np.diff(u_c, axis=0) / (t_c[1] - t_c[0])
    loss_bound = 2 * h**2 / 12 * float(np.sum(du**2) * (t_c[1] - t_c[0]))
    assert J_c - 1e-6 <= J_m <= J_c + loss_bound, (J_c, J_m, loss_bound)
    J_mpc = sol.cost + h / 2 * float(np.sum((p0 - goal) ** 2))  # + the trapezoid's constant k = 0 term
    assert abs(J_mpc - J_m) <= 1e-3 * J_m  # RK4 + trapezoid, O(h^2) relative: 3e-5 measured
    assert np.allclose(sol.u[0], u_c[:10].mean(axis=0), atol=1e-3)  # both at U+ = (1, 1) here
    # the predicted path follows the optimal one at the MPC's nodes (0.3 mm measured; a step
    # approximation of u moves the path by ~ h^2 |u'| / 8 = 3 mm at most at |u'| ~ 10 m/s^2)
    assert np.max(np.linalg.norm(sol.x[:, :2] - P_c[::10], axis=1)) < 3e-3


# ------------------------------------------------------------------ obstacles between nodes
def fine_path(p0, t0, u_seq, h, substeps=50):
    """The true plant's positions every h / substeps under the plan's inputs."""
    current = jet_current()
    p, t, out = np.array([p0[0], p0[1], 1.0]), t0, [np.array([p0[0], p0[1], 1.0])]
    for u in u_seq:
        for _ in range(substeps):
            p = rk4_step(current, t, p, u, h / substeps)
            t += h / substeps
            out.append(p.copy())
    return np.array(out)


@pytest.mark.parametrize("obstacle", [
    Obstacle("pillar", "cylinder", position=(0.0, 0.0, 1.0), size=(0.2, 1.0)),
    Obstacle("rock", "sphere", position=(0.0, 0.05, 1.0), size=(0.25,)),
    Obstacle("block", "box", position=(0.05, 0.0, 1.0), size=(0.15, 0.2, 1.0)),
])
def test_obstacle_clearance_holds_at_and_between_nodes(obstacle):
    """Straight across the jet to (0, 1.5) the obstacle is in the way; the plan's inputs, run on the
    true plant and sampled 50 times per interval, keep the vehicle's centre at least radius +
    clearance (0.1 m) from the surface. At the nodes the constraint asks for that plus the margin
    m = 0.5 h (|U|max + 1.1) = 63 mm, the most the vehicle can travel in half an interval; it is
    asserted active there (the plan is pressed against it), and the slack ~0."""
    p0, goal, t0 = np.array([0.0, -1.0]), np.array([0.0, 1.5]), 0.0
    ctrl = point_mass_mpc(obstacles=(obstacle,))
    keep = ctrl.settings.clearance + ctrl.context.vehicle_radius
    sol = ctrl.plan(t0, p0, 1.0, np.array([0.0, 0.0, 1.0]), goal)
    assert sol.ok, sol.status
    assert sol.obstacle_slack_max < 1e-6
    path = fine_path(p0, t0, sol.u, ctrl.settings.prediction_dt)
    gaps = np.array([obstacle_gap(obstacle, p) for p in path])
    assert gaps.min() >= keep - 1e-6, gaps.min()
    margin = 0.5 * ctrl.settings.prediction_dt * (math.hypot(1.0, 1.0) + A)
    node_gaps = np.array([obstacle_gap(obstacle, np.array([x[0], x[1], 1.0])) for x in sol.x[1:]])
    assert abs(node_gaps.min() - (keep + margin)) < 2e-3  # the rectangle's smoothing: 1e-4 / (2 d)
    assert np.linalg.norm(path[-1, :2] - p0) > 1.0  # and the plan did go past it


# ------------------------------------------------------------------ scenarios end to end
def run_cli(tmp_path, name):
    out = tmp_path / name
    cmd = [sys.executable, "-c", "import sys; from uwsim.app.cli import main; sys.exit(main(sys.argv[1:]))",
           "run", str(ROOT / "scenarios" / f"{name}.toml"), "--out", str(out), "--no-progress"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "summary.json").read_text())


def test_crossflow_scenario_reaches_the_goal_clear_of_the_pillar(tmp_path):
    """pointmass_aguiar_crossflow through the CLI: completed, no fallbacks, the goal reached, the
    pillar kept 0.1 m (vehicle radius + clearance) from the vehicle's centre at every control step."""
    summary = run_cli(tmp_path, "pointmass_aguiar_crossflow")
    m = summary["metrics"]
    assert summary["status"] == "completed"
    assert m["controller"]["fallbacks"] == 0
    assert m["mission_completed"]
    assert m["mission"]["min_obstacle_clearance_m"]["pillar"] >= 0.1 - 1e-3
    assert m["final_position_error_m"] < 0.05


def closed_loop_cost(name):
    """The closed-loop value of J (mission metrics) of a shipped scenario, no records written."""
    import tempfile

    from uwsim.app.runner import run_scenario
    from uwsim.app.scenario import load_scenario

    sc = load_scenario(name)
    sc = sc.with_outputs(mcap=False, rrd=False, plots=False)
    summary = run_scenario(sc, Path(tempfile.mkdtemp()) / "run", progress=False)
    assert summary["status"] == "completed" and summary["metrics"]["controller"]["fallbacks"] == 0
    assert summary["metrics"]["mission_completed"]
    mi = summary["metrics"]["mission"]
    return mi["water_speed_sq_integral_m2_s"] + mi["goal_distance_sq_integral_m2_s"]


def test_closed_loop_with_forecast_is_near_the_mission_optimum():
    """pointmass_aguiar_goal's closed loop (2 s horizon, re-solved every 0.05 s) against the whole
    8 s mission solved once by collocation (400 intervals, IPOPT; 4e-5 above its value at 1600):
    the optimum bounds J from below up to the closed-loop metric's trapezoid error
    (h^2/12 int f'' ~ 1e-3 here); with the
    flow forecast the loop is within 0.5 % of it (0.03 % measured); with a constant estimated
    current instead it is worse by more than 0.02 (0.057 measured: 20x the forecast's excess)."""
    J_opt = collocation_optimum(np.array([0.0, -1.0]), 0.0, np.array([2.0, 1.0]), 8.0, 400)[0]
    J_forecast = closed_loop_cost("pointmass_aguiar_goal")
    J_constant = closed_loop_cost("pointmass_aguiar_goal_no_forecast")
    assert J_opt - 2e-3 <= J_forecast <= 1.005 * J_opt, (J_opt, J_forecast)
    assert J_constant > J_forecast + 0.02, (J_constant, J_forecast)
