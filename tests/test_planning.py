"""Seed 002 motion planning: decoupling vector fields, timed segments, open-loop execution, refusals.

The ideal-fluid model of seed 002 eq. 28 is ODIN with CG = CB, no drag and neutral buoyancy
(m = rho V exactly): Simulator("odin", overrides=IDEAL).
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from uwsim import Simulator
from uwsim.controllers import ControlContext
from uwsim.controllers.plan_playback import PlanController, PlanSettings, rotation_error_b
from uwsim.dynamics.frames import rotation_from_euler
from uwsim.planning import PlanInfeasible, decoupling_check, plan_motion
from uwsim.planning.motions import full_actuation_specs, horizontal_only_specs, vertical_only_specs
from uwsim.planning.vector_fields import axial_motion, covariant_derivative

IDEAL = {"r_g": np.zeros(3), "D_l": np.zeros((6, 6)), "D_q": np.zeros((6, 6))}
ETA_F = np.array([4.0, 3.0, 2.0, 0.0, 0.0, math.radians(-90.0)])


@pytest.fixture(scope="module")
def ideal_sim():
    return Simulator("odin", overrides=IDEAL)


def _sets(sim):
    B = sim.actuators.B_thrusters
    return {"H": B[:, :4], "V": B[:, 4:8], "H+buoyancy": np.column_stack([B[:, :4], np.eye(6)[:, 2]]), "all": B}


def test_every_planned_field_is_decoupling_in_the_ideal_fluid(ideal_sim):
    """V and nabla_V V lie in the span of the input vector fields (seed 002 §4.1) for every segment the
    planner builds, with the thrusters each case may use; round-off only (1e-12 relative)."""
    G = ideal_sim.params.M
    sets = _sets(ideal_sim)
    cases = [("V", vertical_only_specs(np.zeros(6), ETA_F)),
             ("H+buoyancy", horizontal_only_specs(np.zeros(6), ETA_F, True)),
             ("all", full_actuation_specs(np.zeros(6), ETA_F))]
    kinds = set()
    for set_name, specs in cases:
        for name, kind, V in specs:
            check = decoupling_check(G, sets[set_name], V)
            assert check.holds(1e-12), (set_name, name, check)
            kinds.add(kind)
    assert kinds == {"pure", "coordinate"}
    # an axial motion (heave with yaw) is decoupling for the H set with the buoyancy control
    assert decoupling_check(G, sets["H+buoyancy"], axial_motion(2, 1.0, 0.5)).holds(1e-12)


def test_the_condition_fails_where_the_seed_says_it_must(ideal_sim):
    """Surge with pitch has nabla_V V = J^-1(...) + M^-1(Omega x M nu) with a heave part -q m_1 u / m_3
    (eq. 18): not in span{I1, I5}; and a coordinate motion is not in the V set's span at all."""
    G = ideal_sim.params.M
    V = np.array([0.5, 0, 0, 0, 0.2, 0])
    span = np.eye(6)[:, [0, 4]]
    check = decoupling_check(G, span, V)
    assert check.field_residual < 1e-12 and check.derivative_residual > 0.99
    m1, m3 = G[0, 0], G[2, 2]
    assert covariant_derivative(G, V)[2] == pytest.approx(-0.2 * m1 * 0.5 / m3, rel=1e-12)
    coordinate = horizontal_only_specs(np.zeros(6), ETA_F, True)[0][2]
    assert decoupling_check(G, _sets(ideal_sim)["V"], coordinate).field_residual > 0.5


def _execute(sim, plan_settings, duration, dt):
    """Open-loop playback stepping the plant every physics step (control period = physics step)."""
    ctrl = PlanController(plan_settings)
    ctrl.reset(ControlContext(params=sim.params, dt=dt, actuator_names=sim.actuators.names,
                              actuators=sim.actuators, actuator_outputs=lambda: sim.thrusts,
                              initial_eta=np.zeros(6)))
    sim.reset(np.zeros(6))
    ts, etas, refs = [], [], []
    for _ in range(int(round(duration / dt))):
        t = sim.time
        cmd, info = ctrl(t, sim.eta, sim.nu)
        sim.apply_body_wrench(cmd.wrench_b)
        sim.set_actuator_commands(cmd.actuators)
        ts.append(t)
        etas.append(sim.eta)
        refs.append(info.extra["reference_eta"])
        sim.step(round(dt / sim.dt))
    return ctrl, np.array(ts), np.array(etas), np.array(refs)


def test_pure_surge_open_loop_in_the_ideal_fluid_follows_its_plan(ideal_sim):
    """A pure surge of 2 m through the H thrusters, thrust commands only.

    The planned thrust is piecewise linear (bang-bang s'' with 0.9 s junctions, eq. 28: X = m_1 s'' h).
    The playback commands c = T + tau T' at the middle of each step h: on each linear piece the
    held command's impulse is exact, so only (a) the jumps of c at the profile's knots (by tau |dT'|)
    and (b) the 1 N dead band leave impulse errors: (a) at most tau |dT'| h / 2 per knot (held on the
    wrong side of the jump for at most half a step), (b) at most 1 N times the time |c| < 1 N. A
    thrust impulse error J changes the surge speed by |B_X| J / m_1 and the position by at most that
    times the remaining time; (c) the plant holds a step's thrust over the step, a time shift of at most
    h, worth at most top speed x h of position. MuJoCo's RK4 and the exact added mass contribute ~1e-10 m (DESIGN.md).
    """
    sim, h = ideal_sim, ideal_sim.dt
    plan = plan_motion("pure_motions", np.zeros(6), [2.0, 0, 0, 0, 0, 0], sim.params, sim.actuators)
    assert len(plan.segments) == 1
    T_end = plan.duration + 1.0
    ctrl, t, eta, ref = _execute(sim, PlanSettings(strategy="pure_motions", target_position=(2.0, 0.0, 0.0)),
                                 T_end, h)
    seg = plan.segments[0]
    m1 = sim.params.M[0, 0]
    used = plan.actuation.available
    bx = np.abs(sim.actuators.B_thrusters[0, used])
    tau = plan.actuation.time_constant[used]
    bound = 0.0
    for tk in seg.profile.knot_t:
        jump = tau * np.abs(plan.input_rates(tk + 1e-6) - plan.input_rates(tk - 1e-6))
        bound += float(bx @ jump) * h / 2 * (T_end - tk) / m1
    # dead band: commands inside it go out as pulses whose impulse error stays within width x h per
    # stretch inside the band (PlanController._through_dead_band)
    grid = np.linspace(0, plan.duration, 2001)
    c = np.array([plan.inputs(tk) + tau * plan.input_rates(tk) for tk in grid])
    inside = (np.abs(c) > 0) & (np.abs(c) < plan.actuation.dead_band[used])
    stretches = (np.diff(inside.astype(int), axis=0) == 1).sum(axis=0) + inside[0]
    bound += float(bx @ (stretches * plan.actuation.dead_band[used])) * h * T_end / m1
    # (c) the plant holds the thrust of one end of each physics step over the step: the thrust profile is
    # shifted by at most one step h, which moves a rest-to-rest motion by at most its top speed times h
    v_top = max(abs(plan.reference(tk)[1][0]) for tk in grid)
    bound += v_top * h
    assert bound < 0.02  # the bound is tight enough to mean something (2 cm on 2 m)
    err = np.abs(eta[:, 0] - ref[:, 0]).max()
    assert err <= bound, (err, bound)
    assert np.abs(eta[:, 1:]).max() < 1e-6  # the H set's surge makes no sway, heave or rotation
    assert eta[-1, 0] == pytest.approx(2.0, abs=bound)


def _open_loop_error_bound(plan, h: float, heave_index: int) -> tuple[float, float]:
    """(attitude bound (rad, the rotation angle), position bound (m)) on the open-loop execution error of a
    decoupling plan through thrusters with a dead band and a first-order lag, linearized about the plan.

    Impulse errors (as in the pure-surge test): each stretch of a command inside the dead band leaves at
    most width x h (N s) of thrust impulse (the sigma-delta pulses), and each knot of a segment's s''
    profile at most tau |dT'| h / 2 (the lead c = T + tau T' held on the wrong side of its jump). A body
    impulse J = |B_j| x that changes the twist by G^-1 J; linearized about the plan, the error decays
    through the linear drag (the quadratic drag only adds damping), so an angular impulse J_rot turns the
    vehicle by at most |J_rot| / D_l,rot for good (CG = CB: nothing restores it; ODIN's rotational drag is
    the same about every axis, so the later planned rotations, which carry the error vector to other body
    axes, do not change its size) and a force impulse moves it by at most |J_trans| / D_l,trans. An attitude error made before or during the heave tilts the rest of
    the heave: (heave still to go) x angle. The terms are added with their worst signs."""
    act = plan.actuation
    used = act.available
    B, tau, width = act.B[:, used], act.time_constant[used], act.dead_band[used]
    d_t, d_r = np.diag(plan.params.D_l)[:3], np.diag(plan.params.D_l)[3:]
    grid = np.arange(0.0, plan.duration, h) + h / 2  # where the playback samples the plan's commands
    c = np.array([plan.inputs(tk) + tau * plan.input_rates(tk) for tk in grid])
    inside = (np.abs(c) > 1e-12) & (np.abs(c) < width)
    events = [(grid[k], np.abs(B[:, j]) * width[j] * h) for j in range(B.shape[1])
              for k in range(len(grid)) if inside[k, j] and (k == 0 or not inside[k - 1, j])]
    for seg, t0 in zip(plan.segments, plan.starts):
        for tk in t0 + seg.profile.knot_t:
            jump = tau * np.abs(plan.input_rates(tk + 1e-6) - plan.input_rates(tk - 1e-6))
            events.append((tk, np.abs(B) @ jump * h / 2))
    heave, t_h = plan.segments[heave_index], plan.starts[heave_index]
    length = float(np.linalg.norm(heave.twist_b[:3]))

    def heave_to_go(t):
        return length * (1.0 - float(heave.profile.evaluate(min(max(t - t_h, 0.0), heave.duration))[0]))

    assert np.ptp(d_r) == 0.0, "the attitude bound needs the same rotational drag about every axis"
    angle, position = 0.0, 0.0
    for tk, J in events:
        turn = float(np.linalg.norm(J[3:] / d_r))
        angle += turn
        position += float(np.linalg.norm(J[:3] / d_t)) + heave_to_go(tk) * turn
    return angle, position


@pytest.mark.slow
def test_vertical_only_plan_reaches_the_seed_target_with_cg_at_cb():
    """Seed 002 §4.2 first example, real drag, CG = CB: the plan ends at (4, 3, 2, 0, 0, -90 deg)
    exactly (compositions of exponentials, round-off), and executed open loop it gets there within
    the bound of :func:`_open_loop_error_bound` (the dead band's 56 stretches and the 36 knots' lag
    errors, linearized, worst signs: 27.8 deg of rotation and 1.03 m). Measured: 0.121 m, roll 4.0, pitch 1.6, yaw 0.7 deg: the bound is loose (it adds every impulse error with the same sign and lets
    none cancel) but it is derived; the end pose checked against it is the executed one."""
    sim = Simulator("odin", overrides={"r_g": np.zeros(3)})
    plan = plan_motion("vertical_only", np.zeros(6), ETA_F, sim.params, sim.actuators)
    names = [s.name for s in plan.segments]
    assert names[0].startswith("aim: pure pitch to 63.4") and names[1].startswith("aim: pure roll to -33.9")
    assert names[2] == "pure heave 5.385 m"
    eta_end, nu_end = plan.reference(plan.duration)
    assert np.allclose(eta_end, ETA_F, atol=1e-9) and np.allclose(nu_end, 0, atol=1e-12)
    assert not plan.actuation.available[:4].any()
    h = 0.02
    _, t, eta, ref = _execute(sim, PlanSettings(strategy="vertical_only", target_position=(4.0, 3.0, 2.0),
                                                target_euler_deg=(0.0, 0.0, -90.0)), plan.duration + 1.0, h)
    angle_bound, position_bound = _open_loop_error_bound(plan, h, heave_index=2)
    assert position_bound < 1.5 and math.degrees(angle_bound) < 30.0  # the bound means something
    R_end = rotation_from_euler(*eta[-1, 3:])
    rotation_error = math.asin(min(1.0, np.linalg.norm(rotation_error_b(R_end, rotation_from_euler(*ETA_F[3:])))))
    assert np.linalg.norm(eta[-1, :3] - ETA_F[:3]) <= position_bound
    assert rotation_error <= angle_bound, (math.degrees(rotation_error), math.degrees(angle_bound))


def test_vertical_only_plan_is_refused_with_odins_cg_below_its_cb():
    """With CG 5 cm below the CB, holding 63.4 deg of pitch needs z_g W sin(63.4 deg) = 61.3 N m; with no
    net heave the V set gives at most 4 x 0.26989 m x 50 N = 54.0 N m (the reverse limit)."""
    sim = Simulator("odin")
    with pytest.raises(PlanInfeasible) as info:
        plan_motion("vertical_only", np.zeros(6), ETA_F, sim.params, sim.actuators)
    msg = str(info.value)
    need = 0.05 * sim.params.W * math.sin(math.atan2(4, 2))
    give = 4 * 0.26989 * 50.0
    assert "segment 1 'aim: pure pitch to 63.4 deg'" in msg
    assert f"M = {need:.1f}" in msg
    assert f"short by {need - give:.1f} N m in M" in msg
    assert info.value.segment.startswith("aim: pure pitch")


def test_horizontal_only_without_buoyancy_control_refuses_the_depth_change():
    sim = Simulator("odin")
    with pytest.raises(PlanInfeasible, match="depth change of 2.000 m"):
        plan_motion("horizontal_only", np.zeros(6), ETA_F, sim.params, sim.actuators)


def test_an_infeasible_plan_is_a_bad_scenario_before_the_run(tmp_path):
    """ODIN's own CG (5 cm below the CB) in the V-only scenario: the runner plans when it builds the run,
    so ``uwsim run`` exits 2 (bad input) with one line naming the segment and the shortfall (the same
    numbers as the refusal test above: 61.3 N m needed, 7.3 N m short), and no run is recorded."""
    import subprocess
    import sys

    from uwsim.app.scenario import resolve_scenario_path

    text = resolve_scenario_path("odin_vertical_set_plan").read_text()
    bad = tmp_path / "odin_vertical_set_plan_real_cg.toml"
    bad.write_text(text.replace("vehicle_overrides = { r_g = [0.0, 0.0, 0.0] }\n", ""))
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "uwsim.app.cli", "run", str(bad), "--out", str(out),
                             "--no-progress"], capture_output=True, text=True, timeout=300,
                            env={**__import__("os").environ, "MUJOCO_GL": "egl"})
    assert result.returncode == 2, result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("uwsim: error")]
    assert len(errors) == 1, result.stderr
    assert "segment 1 'aim: pure pitch to 63.4 deg'" in errors[0] and "short by 7.3 N m in M" in errors[0]
    assert not (out / "run.mcap").exists()


def test_the_plan_is_recorded_once_as_a_reference_path(tmp_path):
    """The whole plan goes to MCAP (/plan: every t and eta, once, at t = 0; /plan/scene: the line strip)
    and to Rerun (world/plan, plots/eta/plan/*) at the start, whatever the run's duration (0.5 s here)."""
    import dataclasses

    from rerun.chunk import RrdReader

    from uwsim.app.records_read import read_messages
    from uwsim.app.runner import Run
    from uwsim.app.scenario import load_scenario

    base = load_scenario("odin_stpp")
    scenario = dataclasses.replace(base, duration=0.5).with_outputs(plots=False)
    run = Run(scenario, tmp_path / "run", progress=False)
    assert run.execute()["status"] == "completed"
    plan = run.controller.plan
    messages = list(read_messages(tmp_path / "run" / "run.mcap", topics=["/plan", "/plan/scene"]))
    assert [(topic, t) for topic, t, _ in messages] == [("/plan", 0), ("/plan/scene", 0)]
    path = messages[0][2]
    assert path["t"][-1] == pytest.approx(plan.duration, abs=1e-12) and plan.duration > 10.0
    np.testing.assert_allclose(path["eta"][-1], plan.reference(plan.duration)[0], atol=1e-12)
    assert np.linalg.norm(np.array(path["eta"][-1][:3]) - [6.0, 4.0, 1.0]) < 0.01
    assert len(messages[1][2]["entities"][0]["lines"][0]["points"]) == len(path["t"])
    entities = set(RrdReader(str(tmp_path / "run" / "run.rrd")).store().schema().entity_paths())
    assert {"/world/plan", "/plots/eta/plan/x", "/plots/eta/plan/psi"} <= entities


@pytest.mark.slow
def test_stpp_is_no_slower_than_the_minimum_time_nmpc():
    """Seed 002 Fig. 2's target, 6 m north, 4 m east, 1 m down, from rest: the STPP plan (at rest at the
    target, in the model) against controllers/odin_nmpc_rti.toml in minimum-time mode (free final time,
    feedback) in the same plant, as tests/test_closed_loop.py runs it. Both start at 5 m depth (the
    dynamics do not depend on depth; from the surface the minimum-time NMPC stalled 1.4 m short in 20 s,
    a problem of that controller left alone here). The NMPC's wrench box (+-100 N in X and Y) is no
    smaller than the thrusters' along this path (they give 184 N in X or Y alone, 92 % of (100, 100) N),
    so the NMPC is not handicapped by its box, nor by its QP solver: its minimum-time QPs are hard for
    OSQP's ADMM, and at the shipped limit of 1000 iterations a third of them stopped at the limit on one
    machine (64 % of the steps solved, none arriving: the plan shifted instead, and which QPs stop
    hinges on rounding that differs between CPUs), so here the limit is OSQP's own default, 4000, and
    at least 80 % of the steps must have solved (93 % there). Measured: STPP 10.15 s to rest at the
    target; the NMPC first within 0.3 m of it at 12.2-14.5 s (14.5 s with 1000 iterations on another
    machine; 12.2 and 13.6 s with 2000 and 4000 on the one above). Asserted: the STPP plan, ending at
    rest, is no later than the NMPC's 0.3 m arrival, and its model end pose is within 1 cm of the
    target (RK4 on the plan's 0.01 s grid)."""
    from test_closed_loop import run

    from uwsim.planning.stpp import plan_stpp

    start, target = np.array([0, 0, 5.0, 0, 0, 0]), np.array([6.0, 4.0, 6.0, 0, 0, 0])
    sim = Simulator("odin")
    plan = plan_stpp(sim.params, sim.actuators, start, target)
    assert np.linalg.norm(plan.eta[-1, :3] - target[:3]) < 0.01 and np.abs(plan.nu[-1]).max() < 0.01
    t, X, statuses = run("odin", "odin_nmpc_rti", start, np.zeros(6), 16.0,
                         overrides={"setpoint": {"position": target[:3].tolist()}, "follow_targets": False,
                                    "mode": "min_time", "obstacles": {"max_obstacles": 0},
                                    "min_time": {"goal": [6.0, 4.0], "goal_tolerance": 0.1, "hold_radius": 0.2},
                                    "osqp_max_iter": 4000})
    assert statuses.count("ok") >= 0.8 * len(statuses), Counter(statuses)
    d = np.linalg.norm(X[:, :3] - target[:3], axis=1)
    assert (d < 0.3).any(), f"the minimum-time NMPC never came within 0.3 m (closest {d.min():.2f} m)"
    assert plan.duration <= t[np.argmax(d < 0.3)]
