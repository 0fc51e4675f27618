"""Seed 002 motion planning: decoupling vector fields, timed segments, open-loop execution, refusals.

The ideal-fluid model of seed 002 eq. 28 is ODIN with CG = CB, no drag and neutral buoyancy
(m = rho V exactly): Simulator("odin", overrides=IDEAL).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwsim import Simulator
from uwsim.controllers import ControlContext
from uwsim.controllers.plan_playback import PlanController, PlanSettings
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
                              actuators=sim.actuators, actuator_outputs=lambda: sim.thrusts))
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


@pytest.mark.slow
def test_vertical_only_plan_reaches_the_seed_target_with_cg_at_cb():
    """Seed 002 §4.2 first example, real drag, CG = CB: the plan ends at (4, 3, 2, 0, 0, -90 deg)
    exactly (compositions of exponentials, round-off), and executed open loop it gets there."""
    sim = Simulator("odin", overrides={"r_g": np.zeros(3)})
    plan = plan_motion("vertical_only", np.zeros(6), ETA_F, sim.params, sim.actuators)
    names = [s.name for s in plan.segments]
    assert names[0].startswith("aim: pure pitch to 63.4") and names[1].startswith("aim: pure roll to -33.9")
    assert names[2] == "pure heave 5.385 m"
    eta_end, nu_end = plan.reference(plan.duration)
    assert np.allclose(eta_end, ETA_F, atol=1e-9) and np.allclose(nu_end, 0, atol=1e-12)
    assert not plan.actuation.available[:4].any()
    _, t, eta, ref = _execute(sim, PlanSettings(strategy="vertical_only", target_position=(4.0, 3.0, 2.0),
                                                target_euler_deg=(0.0, 0.0, -90.0)), plan.duration + 1.0, 0.02)
    # Open loop on a vehicle with no restoring moment (CG = CB): attitude errors are not corrected and
    # turn into position errors over the 5.4 m heave, so this bound is not derived; it checks that the
    # plan is executable through ODIN's thrusters (lag, rate limit, dead band) at all.
    assert np.linalg.norm(eta[-1, :3] - ETA_F[:3]) < 0.2
    assert np.degrees(np.abs(np.angle(np.exp(1j * (eta[-1, 3:] - ETA_F[3:]))))).max() < 5.0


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
