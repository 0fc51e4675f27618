"""Control allocation: ODIN's matrix from its sites, the two allocators, faults, the LAUV's fins.

The reference for the bounded problems is scipy's bounded least squares (BVLS), an
active-set method independent of OSQP.
"""

import math

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from uwsim import ConfigError, Simulator, load_params
from uwsim.plant.allocation import (ActuatorAllocator, PseudoInverseAllocator, QPAllocator, allocation_matrix)

# Seed 002, eqs. 29-30, as printed there (vehicles.md): rows (X, Y, N) and (Z, K, M).
TCM_H = np.array([[-0.707, 0.707, 0.707, -0.707],
                  [0.707, 0.707, -0.707, -0.707],
                  [0.48160, -0.48160, 0.48160, -0.48160]])
TCM_V = np.array([[-1.0, -1.0, -1.0, -1.0],
                  [-0.26989, -0.26989, 0.26989, 0.26989],
                  [0.26989, -0.26989, -0.26989, 0.26989]])
# decimals the seed prints for each entry
DIGITS_H = np.array([[3] * 4, [3] * 4, [5] * 4])
DIGITS_V = np.array([[1] * 4, [5] * 4, [5] * 4])


@pytest.fixture(scope="module")
def odin():
    sim = Simulator("odin")
    act = sim.actuators
    lo = np.array([t.thrust_min for t in act.thrusters])
    hi = np.array([t.thrust_max for t in act.thrusters])
    return sim, allocation_matrix(act), lo, hi


def round_like_seed(A, digits):
    return np.vectorize(lambda x, d: round(float(x), int(d)))(A, digits)


def test_odin_allocation_matrix_from_the_sites_is_the_seeds_tcm(odin):
    """Columns H1..H4 = thruster_h1..h4, V1..V4 = thruster_v1..v4; rows (X, Y, N) and (Z, K, M).

    The seed prints cos 45 deg as 0.707 (3 decimals) and the arms to 5 decimals: our
    matrix, rounded entry by entry to the decimals the seed prints, equals the seed's
    to 1e-4 (here: exactly). Unrounded it differs by the seed's rounding of 0.70711,
    1.1e-4, and no more. The rows the TCMs leave out are zero (H makes no Z, K, M; V no X, Y, N).
    """
    _, B, _, _ = odin
    H, V = B[[0, 1, 5], :4], B[[2, 3, 4], 4:]
    np.testing.assert_allclose(round_like_seed(H, DIGITS_H), TCM_H, atol=1e-4, rtol=0)
    np.testing.assert_allclose(round_like_seed(V, DIGITS_V), TCM_V, atol=1e-4, rtol=0)
    assert np.abs(H - TCM_H).max() < 1.1e-4
    assert np.abs(V - TCM_V).max() < 1e-5
    assert np.abs(B[[2, 3, 4], :4]).max() < 1e-12 and np.abs(B[[0, 1, 5], 4:]).max() < 1e-12


def bounded_lsq(B, tau, lo, hi, weights, effort):
    """The allocation QP solved by scipy (BVLS): min |W^1/2 (B u - tau)|^2 + effort |u|^2."""
    sw = np.sqrt(weights)
    A = np.vstack([sw[:, None] * B, math.sqrt(effort) * np.eye(B.shape[1])])
    b = np.concatenate([sw * tau, np.zeros(B.shape[1])])
    free = hi > lo
    x = lo.copy()
    if free.any():
        rest = b - A[:, ~free] @ lo[~free]
        x[free] = lsq_linear(A[:, free], rest, bounds=(lo[free], hi[free]), method="bvls", tol=1e-15).x
    return x


def qp_cost(B, u, tau, weights, effort):
    e = tau - B @ u
    return float(e @ (weights * e)) + effort * float(u @ u)


def test_attainable_wrench_is_reproduced_exactly_by_both_allocators(odin):
    """A wrench well inside ODIN's attainable set (no thruster near its limits).

    pinv: B B^+ tau = tau (B has full row rank): round-off, 1e-10 N. QP: its effort term
    (1e-8) biases the optimum by effort (B B^T)^-1 tau, < 1e-8 x |tau| / 0.29 here (0.29 =
    the smallest eigenvalue of B B^T): bound 2 x that, 1e-6 N; the polish makes it the exact
    optimum of that QP, so nothing else is added.
    """
    _, B, lo, hi = odin
    tau = np.array([30.0, -20.0, 25.0, 4.0, -3.0, 6.0])
    bias = 1e-8 * np.abs(np.linalg.solve(B @ B.T, tau)).max()
    for allocator, bound in ((PseudoInverseAllocator(B), 1e-10), (QPAllocator(B), 2 * bias + 1e-12)):
        r = allocator.solve(tau, lo, hi)
        assert np.abs(r.tau_achieved - tau).max() < bound, allocator.method
        np.testing.assert_allclose(B @ r.u, r.tau_achieved, atol=1e-12)
        assert r.met and r.unmet == () and r.saturated == () and r.lost_dofs == ()
        assert np.all(r.u > lo) and np.all(r.u < hi)
    assert bias < 1e-6


@pytest.mark.parametrize("seed", range(6))
def test_with_a_thruster_saturated_the_qp_respects_every_bound_and_beats_clipping(odin, seed):
    """Wrenches that saturate at least one thruster (random, from seed).

    The QP's u lies in the bounds exactly (no tolerance); its weighted error is no larger
    than the clipped pseudo-inverse's (smaller in each of these cases: clipping one thruster
    throws away what the others could make up); its cost equals
    the independent bounded least-squares optimum (scipy BVLS) to 1e-9 relative (both are
    active-set solutions of the same convex problem: round-off, conditioning ~1e8 from the
    1e-8 effort).
    """
    _, B, lo, hi = odin
    rng = np.random.default_rng(seed)
    tau = rng.normal(size=6) * np.array([90.0, 90.0, 90.0, 20.0, 20.0, 20.0])
    tau[0] = 150.0 + 20 * seed  # surge beyond what the H set's reverse thrust allows
    qp, pinv = QPAllocator(B), PseudoInverseAllocator(B)
    r_qp, r_pinv = qp.solve(tau, lo, hi), pinv.solve(tau, lo, hi)
    assert r_pinv.saturated and r_qp.saturated
    assert np.all(r_qp.u >= lo) and np.all(r_qp.u <= hi)
    assert np.all(r_pinv.u >= lo) and np.all(r_pinv.u <= hi)
    assert r_qp.weighted_error < r_pinv.weighted_error
    assert r_pinv.unmet
    ref = bounded_lsq(B, tau, lo, hi, np.ones(6), qp.effort)
    J_ref = qp_cost(B, ref, tau, np.ones(6), qp.effort)
    assert qp_cost(B, r_qp.u, tau, np.ones(6), qp.effort) == pytest.approx(J_ref, rel=1e-9, abs=1e-9)
    assert r_qp.lost_dofs == () and r_qp.status == "solved"


@pytest.mark.parametrize("method", ["qp", "pinv"])
def test_qp_meets_a_wrench_that_clipping_misses(odin, method):
    """tau = B u* with u*_h = (-60, 40, 40, -40) N: H1 beyond its -50 N limit, yet adding the H
    set's null vector (1, 1, 1, 1) x 10 N gives (-50, 50, 50, -30), inside every bound. The
    pseudo-inverse's minimum-norm answer (-55, 45, 45, -35) is clipped at H1 and misses X, Y, N;
    the QP meets the wrench (effort bias only, < 1e-6 N)."""
    _, B, lo, hi = odin
    tau = B @ np.array([-60.0, 40.0, 40.0, -40.0, 0, 0, 0, 0])
    r = (QPAllocator(B) if method == "qp" else PseudoInverseAllocator(B)).solve(tau, lo, hi)
    if method == "pinv":
        np.testing.assert_allclose(r.u[:4], [-50.0, 45.0, 45.0, -35.0], atol=1e-9)
        assert r.unmet == ("X", "Y", "N")
    else:
        assert r.met and np.abs(r.tau_achieved - tau).max() < 1e-6
        assert r.u[0] == -50.0 and r.saturated == ("u0",)


def test_qp_stays_right_over_a_sequence_of_warm_started_calls(odin):
    """200 calls along a smooth wrench path (the warm start carries over): every one within the
    bounds and equal to the BVLS optimum (1e-9 relative); nothing rebuilt between calls."""
    _, B, lo, hi = odin
    qp = QPAllocator(B)
    prob = qp._prob
    t = np.arange(200) * 0.05
    for k in range(200):
        tau = np.array([120 * math.sin(0.3 * t[k]), 90 * math.cos(0.2 * t[k]), 100 * math.sin(0.5 * t[k] + 1),
                        20 * math.sin(0.4 * t[k]), 15.0, -25 * math.cos(0.7 * t[k])])
        r = qp.solve(tau, lo, hi)
        assert np.all(r.u >= lo) and np.all(r.u <= hi)
        J_ref = qp_cost(B, bounded_lsq(B, tau, lo, hi, np.ones(6), qp.effort), tau, np.ones(6), qp.effort)
        assert qp_cost(B, r.u, tau, np.ones(6), qp.effort) == pytest.approx(J_ref, rel=1e-9, abs=1e-9)
    assert qp._prob is prob


def fail_set(sim, which):
    for i in range(1, 5):
        sim.set_fault(f"thruster_{which}{i}", 0.0)


@pytest.mark.parametrize("method", ["qp", "pinv"])
def test_with_the_vertical_set_failed_odin_cannot_heave_and_the_allocators_say_so(method):
    """V1..V4 dead: heave, roll and pitch are lost; the H set is left with surge, sway, yaw
    (seed 002's second case). Asking for heave gets none; over 5 s ODIN stays at its depth
    (neutral, at rest: an exact equilibrium) while a healthy ODIN rises."""
    p = load_params("odin")
    request = np.array([0.0, 0.0, -100.0, 0.0, 0.0, 0.0])  # up
    depths = {}
    for failed in (True, False):
        sim = Simulator("odin", overrides={"volume": p.mass / p.rho})
        sim.reset([0, 0, 5, 0, 0, 0])
        if failed:
            fail_set(sim, "v")
        for _ in range(50):  # control at 10 Hz
            r = sim.set_desired_wrench(request, allocator=method)
            sim.step(20)
        depths[failed] = sim.eta[2]
        if failed:
            assert r.lost_dofs == ("Z", "K", "M")
            assert r.unmet == ("Z",) and abs(r.tau_achieved[2]) < 1e-12
            assert r.failed == ("thruster_v1", "thruster_v2", "thruster_v3", "thruster_v4")
            assert np.abs(sim.nu).max() < 1e-12
        else:
            assert r.met and r.lost_dofs == ()
    assert depths[True] == pytest.approx(5.0, abs=1e-12)
    assert depths[False] < 4.0


@pytest.mark.parametrize("method", ["qp", "pinv"])
def test_with_the_horizontal_set_failed_odin_cannot_surge_and_the_allocators_say_so(method):
    """H1..H4 dead: surge, sway and yaw are lost (seed 002's first case keeps heave, roll, pitch)."""
    p = load_params("odin")
    sim = Simulator("odin", overrides={"volume": p.mass / p.rho})
    sim.reset([0, 0, 5, 0, 0, 0])
    fail_set(sim, "h")
    for _ in range(50):
        r = sim.set_desired_wrench([60.0, 0, 0, 0, 0, 0], allocator=method)
        sim.step(20)
    assert r.lost_dofs == ("X", "Y", "N") and r.unmet == ("X",)
    assert np.abs(sim.nu).max() < 1e-12 and sim.eta[0] == 0.0


@pytest.mark.parametrize("method", ["qp", "pinv"])
@pytest.mark.parametrize("working, reachable", [("v", [0, 0, -40.0, 5.0, -6.0, 0]),
                                                ("h", [40.0, -30.0, 0, 0, 0, 8.0])])
def test_seed_002_under_actuated_cases_still_reach_their_own_dofs(method, working, reachable):
    """Only V working: heave, roll, pitch met exactly; only H working: surge, sway, yaw met exactly
    (pinv: round-off; QP: the effort bias, < 1e-6 N)."""
    sim = Simulator("odin")
    fail_set(sim, "h" if working == "v" else "v")
    r = sim.set_desired_wrench(reachable, allocator=method)
    assert r.met and np.abs(r.tau_achieved - reachable).max() < 1e-6
    assert set(r.lost_dofs) == ({"X", "Y", "N"} if working == "v" else {"Z", "K", "M"})


def test_a_thruster_stuck_at_a_value_is_worked_around(odin):
    """thruster_h1 stuck at 20 N: seven thrusters keep rank 6, so a moderate wrench is still met,
    with h1 held at its stuck 20 N by both allocators."""
    sim = Simulator("odin")
    sim.set_fault("thruster_h1", 20.0)
    tau = [20.0, 10.0, -30.0, 2.0, 1.0, -3.0]
    for method in ("qp", "pinv"):
        r = sim.allocator(method).allocate(tau, np.zeros(6), 0.0)
        assert r.u[0] == 20.0 and r.commands[0] == 20.0
        assert r.met and r.lost_dofs == () and r.fixed == ("thruster_h1",)
        assert np.abs(r.tau_achieved - tau).max() < 1e-6


def test_faults_take_effect_from_their_time_in_the_allocator():
    sim = Simulator("odin")
    fail_set(sim, "v")
    for i in range(1, 5):
        sim.set_fault(f"thruster_v{i}", 0.0, time=2.0)
    alloc = sim.allocator("qp")
    assert alloc.allocate([0, 0, -50, 0, 0, 0], np.zeros(6), t=1.9).met
    assert not alloc.allocate([0, 0, -50, 0, 0, 0], np.zeros(6), t=2.0).met


# ------------------------------------------------------------------ the LAUV
def test_lauv_allocation_maps_surge_and_moments_to_propeller_and_fins():
    """At u_r = 1.43 m/s: (X, K, M, N) met exactly (sway and heave are not controlled); the
    propeller gets the rotor speed for X; the fin moments follow the README's sign table."""
    sim = Simulator("lauv")
    tau = np.array([8.34, 0, 0, 0.05, 0.4, -0.3])
    for method in ("qp", "pinv"):
        r = sim.allocator(method).allocate(tau, np.array([1.43, 0, 0, 0, 0, 0]))
        assert r.met and r.lost_dofs == ()
        np.testing.assert_allclose(r.tau_achieved[[0, 3, 4, 5]], tau[[0, 3, 4, 5]], atol=1e-6)
        assert r.commands[0] == pytest.approx(math.sqrt(8.34 / 0.0002), rel=1e-6)
        top, bottom, port, starboard = r.commands[1:]
        assert top - bottom < 0  # N < 0: rudder pair the other way
        assert port - starboard > 0  # M > 0: elevators port +, starboard -
        assert top + bottom + port + starboard < 0  # K > 0 needs all four negative on average


def test_lauv_fin_authority_grows_with_speed_squared_and_vanishes_at_rest():
    """The same yaw moment needs a quarter of the fin angle at twice the speed; at rest (below
    min_fin_speed) the fins can do nothing: roll, pitch and yaw are lost, surge is not."""
    alloc = Simulator("lauv").allocator("qp")
    tau = np.array([5.0, 0, 0, 0, 0, 0.2])
    a1 = alloc.allocate(tau, np.array([1.0, 0, 0, 0, 0, 0])).commands[1:]
    a2 = alloc.allocate(tau, np.array([2.0, 0, 0, 0, 0, 0])).commands[1:]
    np.testing.assert_allclose(a2, a1 / 4, rtol=1e-6, atol=1e-12)
    r = alloc.allocate(tau, np.zeros(6))
    assert r.lost_dofs == ("K", "M", "N") and r.unmet == ("N",)
    assert np.all(r.commands[1:] == 0.0)
    assert r.tau_achieved[0] == pytest.approx(5.0, abs=1e-6)


def test_lauv_fin_limits_are_respected_by_the_allocators():
    """A yaw moment beyond the fins' reach at 1 m/s: the QP holds every fin within
    min(angle limit, stall) = 25 deg and reports N unmet."""
    sim = Simulator("lauv")
    for method in ("qp", "pinv"):
        r = sim.allocator(method).allocate([5.0, 0, 0, 0, 0, 5.0], np.array([1.0, 0, 0, 0, 0, 0]))
        assert np.all(np.abs(r.commands[1:]) <= math.radians(25) + 1e-12)
        assert "N" in r.unmet and r.saturated


def test_desired_wrench_drives_the_lauv_through_its_fins():
    """set_desired_wrench with N > 0 each control step turns the LAUV to starboard."""
    sim = Simulator("lauv", overrides={"volume": 18 / 1028})
    sim.reset([0, 0, 5, 0, 0, 0], [1.43, 0, 0, 0, 0, 0])
    for _ in range(40):
        r = sim.set_desired_wrench([8.34, 0, 0, 0, 0, 0.3])
        sim.step(20)
    assert r.met and sim.nu[5] > 0.02 and sim.eta[5] > 0.1


def test_allocator_arguments_are_checked():
    B = np.eye(6, 8)
    with pytest.raises(ConfigError, match="6 weights"):
        QPAllocator(B, weights=[1, 1, 1])
    with pytest.raises(ConfigError, match="6 x n"):
        PseudoInverseAllocator(np.ones((3, 4)))
    with pytest.raises(ConfigError, match="lower bounds must not exceed"):
        QPAllocator(B).solve(np.zeros(6), np.ones(8), np.zeros(8))
    with pytest.raises(ConfigError, match="tau"):
        PseudoInverseAllocator(B).solve([1.0, np.nan, 0, 0, 0, 0], -np.ones(8), np.ones(8))
    with pytest.raises(ConfigError, match="unknown allocator"):
        ActuatorAllocator(Simulator("odin").actuators, "lp")
