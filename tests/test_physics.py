"""Whole-vehicle physics: MuJoCo-stepped motion against analytic results and
against an independent integration of Fossen's 6DOF equations."""

import numpy as np
import pytest
from conftest import neutral_ideal, reference_solution, rotation_angle

from uwsim import FieldCurrent, Simulator, load_params
from uwsim.dynamics import frames
from uwsim.dynamics.fossen import restoring_forces


def random_case(seed):
    rng = np.random.default_rng(seed)
    tau = rng.normal(size=6) * np.array([10.0, 10.0, 10.0, 1.0, 1.0, 1.0])
    eta0 = np.array([1.0, 2.0, 5.0, 0.1, -0.2, 0.3])
    nu0 = rng.normal(size=6) * 0.3
    return eta0, nu0, tau


def full_added_mass(params, seed=5):
    """A symmetric positive-definite M_A with every coupling nonzero, scaled like the vehicle's."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    scale = np.sqrt(np.diag(params.M_RB))
    return 0.3 * np.outer(scale, scale) * (A @ A.T / 6.0) + np.diag(np.diag(params.M_RB)) * 0.1


@pytest.mark.parametrize("added_mass", ["shipped", "full"])
def test_rk4_matches_independent_integration(vehicle, added_mass):
    """RK4 at dt = 1e-3 against DOP853 (rtol = atol = 1e-12) over 10 s.

    RK4's global error is O(dt^4): with the fastest rate of these vehicles
    (LAUV roll, ~6 rad/s) (omega dt)^4 ~ 1e-9, so 1e-6 m / 1e-6 rad (the
    required accuracy) has three orders of margin; measured ~1e-10.
    """
    params = load_params(vehicle)
    overrides = {"M_A": full_added_mass(params)} if added_mass == "full" else {}
    eta0, nu0, tau = random_case(1)
    current = [0.2, -0.1, 0.05]
    sim = Simulator(vehicle, dt=1e-3, integrator="RK4", current=current, overrides=overrides)
    sim.reset(eta0, nu0)
    sim.apply_body_wrench(tau)
    sim.step(10_000)
    sol = reference_solution(sim.params, eta0, nu0, tau, current, 10.0)
    x_ref = sol.y[:, -1]
    assert sim.time == pytest.approx(10.0, abs=1e-9)
    assert np.abs(sim.eta[:3] - x_ref[:3]).max() < 1e-6
    assert rotation_angle(sim.R_nb, frames.rotation_from_quat(x_ref[3:7])) < 1e-6
    assert np.abs(sim.nu - x_ref[7:]).max() < 1e-6


def test_semi_implicit_euler_converges_at_first_order(vehicle):
    """Halving dt halves the error of MuJoCo's semi-implicit Euler (global order 1).

    Errors at dt = 4, 2, 1 ms over 2 s: their ratios must be 2 within the
    O(dt) correction of the next order term (+-20 %).
    """
    eta0, nu0, tau = random_case(2)
    current = [0.2, -0.1, 0.05]
    errors = []
    ref = None
    for dt in (4e-3, 2e-3, 1e-3):
        sim = Simulator(vehicle, dt=dt, integrator="Euler", current=current)
        sim.reset(eta0, nu0)
        sim.apply_body_wrench(tau)
        sim.step(round(2.0 / dt))
        if ref is None:
            ref = reference_solution(sim.params, eta0, nu0, tau, current, 2.0).y[:, -1]
        errors.append(np.abs(sim.eta[:3] - ref[:3]).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.6) & (ratios < 2.4)), (errors, ratios)


def test_ideal_fluid_conserves_kinetic_energy(vehicle):
    """No damping, neutral buoyancy, CG = CB: 0.5 nu^T (M_RB + M_A) nu is a constant of motion.

    RK4 at dt = 1e-3 is not symplectic; its energy error is O(dt^4) per unit
    time, ~(omega dt)^4 ~ 1e-9 of E for these rates over 10 s. Bound: 1e-8 E.
    """
    params = load_params(vehicle)
    overrides = neutral_ideal(params) | {"M_A": full_added_mass(params)}
    sim = Simulator(vehicle, dt=1e-3, integrator="RK4", overrides=overrides)
    sim.reset([0, 0, 5, 0.2, 0.1, -0.3], [0.8, -0.2, 0.3, 0.5, -0.4, 0.6])
    E0 = sim.kinetic_energy()
    energies = []
    for _ in range(20):
        sim.step(500)
        energies.append(sim.kinetic_energy())
    assert np.abs(np.array(energies) - E0).max() < 1e-8 * E0


def test_munk_moment_destabilizes_pure_surge():
    """LAUV in an ideal fluid: pure surge u0 with a heave perturbation w0 grows as cosh(lambda t).

    Linearizing Kirchhoff's equations about (u0, 0, ...) gives
    m33 w' = m11 u0 q and m55 q' = (m33 - m11) u0 w, so with q(0) = 0
    w(t) = w0 cosh(lambda t), lambda^2 = m11 (m33 - m11) u0^2 / (m33 m55),
    unstable because m33 > m11 (the Munk moment). Neglected terms are
    O(w/u0) ~ 1e-4 relative at the end; RK4 error is ~1e-10. Bound: 1e-3.
    """
    params = load_params("lauv")
    sim = Simulator("lauv", dt=1e-3, integrator="RK4", overrides=neutral_ideal(params))
    M = params.M
    m11, m33, m55 = M[0, 0], M[2, 2], M[4, 4]
    u0, w0 = 1.0, 1e-6
    lam = np.sqrt(m11 * (m33 - m11) / (m33 * m55)) * u0
    sim.reset([0, 0, 5, 0, 0, 0], [u0, 0, w0, 0, 0, 0])
    sim.step(3000)
    growth = sim.nu[2] / w0
    assert lam > 1.0  # clearly unstable: growth e^(lambda t) > 20 over 3 s
    assert growth == pytest.approx(np.cosh(lam * 3.0), rel=1e-3)


@pytest.mark.parametrize("added_mass", ["shipped", "full"])
def test_initial_acceleration_is_inverse_mass_times_wrench(vehicle, added_mass):
    """At rest, nu' = (M_RB + M_A)^-1 (tau - g(eta)): velocity terms vanish.

    One linear solve of a matrix with condition number < 1e4: agreement to 1e-9 relative.
    """
    params = load_params(vehicle)
    overrides = {"M_A": full_added_mass(params)} if added_mass == "full" else {}
    sim = Simulator(vehicle, overrides=overrides)
    eta0 = [0, 0, 5, 0.3, -0.2, 1.0]
    sim.reset(eta0)
    tau = np.array([5.0, -3.0, 2.0, 0.5, -0.7, 0.4])
    sim.apply_body_wrench(tau)
    sim.forward()
    p = sim.params
    R_nb = frames.rotation_from_euler(*eta0[3:])
    expected = np.linalg.solve(p.M, tau - restoring_forces(p.W, p.B, p.r_g, p.r_b, R_nb))
    np.testing.assert_allclose(sim.acceleration_b, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("vehicle, force", [("lauv", 8.34), ("odin", 100.0)])
def test_terminal_surge_speed_is_root_of_damping_law(vehicle, force):
    """Constant surge force F: u settles at the positive root of D_l00 u + D_q00 u^2 = F.

    Neutral buoyancy keeps the steady motion pure surge. The surge time constant is
    m11 / (D_l00 + 2 D_q00 u) < 5 s, so after 100 s the transient is < e^-20;
    the fixed point of the integrator is the force balance itself: bound 1e-6 m/s.
    ODIN's CG below the origin pitches it while it accelerates; that heave/pitch
    transient decays with m33 / D_l33 = 10.5 s, to < e^-9 of ~0.05 m/s: bound 1e-5.
    For the LAUV the root is the published trim point, 1.43 m/s at 8.34 N (B).
    """
    params = load_params(vehicle)
    sim = Simulator(vehicle, dt=0.01, integrator="RK4", overrides={"volume": params.mass / params.rho})
    sim.reset([0, 0, 5, 0, 0, 0])
    sim.apply_body_wrench([force, 0, 0, 0, 0, 0])
    sim.step(10_000)
    a, b = params.D_q[0, 0], params.D_l[0, 0]
    u_root = (-b + np.sqrt(b * b + 4 * a * force)) / (2 * a)
    assert sim.nu[0] == pytest.approx(u_root, abs=1e-6)
    assert np.abs(sim.nu[1:]).max() < 1e-5
    if vehicle == "lauv":
        assert u_root == pytest.approx(1.43, abs=5e-3)


def test_neutral_body_at_rest_stays_at_rest(vehicle):
    """W = B with CB straight above CG: the rest state is an equilibrium (bound: round-off)."""
    params = load_params(vehicle)
    sim = Simulator(vehicle, overrides={"volume": params.mass / params.rho})
    eta0 = np.array([3.0, -2.0, 10.0, 0.0, 0.0, 0.7])
    sim.reset(eta0)
    sim.step(2000)
    assert np.abs(sim.nu).max() < 1e-12
    assert np.abs(sim.eta - eta0).max() < 1e-12


def restoring_stiffness(p):
    """G = d g(eta) / d eta at rest (6x6), by central differences of the reference's g(eta)
    (uwsim.dynamics.fossen.restoring_forces, independent of uwsim.dynamics.terms).

    g is smooth (sines and cosines); with h = 1e-6 the difference error is ~1e-12 N.
    """
    G = np.zeros((6, 6))
    h = 1e-6
    for j in (3, 4, 5):
        e = np.zeros(3)
        e[j - 3] = h
        g_plus = restoring_forces(p.W, p.B, p.r_g, p.r_b, frames.rotation_from_euler(*e))
        g_minus = restoring_forces(p.W, p.B, p.r_g, p.r_b, frames.rotation_from_euler(*-e))
        G[:, j] = (g_plus - g_minus) / (2 * h)
    return G


@pytest.mark.parametrize("axis", [3, 4], ids=["roll", "pitch"])
def test_small_roll_and_pitch_oscillation_periods(vehicle, axis):
    """Small oscillations obey M eta'' + G eta = 0: period 2 pi / sqrt(eig(M^-1 G)).

    No damping, W = B. The mode's period comes from the generalized
    eigenproblem (it includes the sway/surge coupling of a CG below the origin).
    Amplitude 0.01 rad changes the period by ~a^2/16 ~ 6e-6; zero crossings
    interpolated linearly at dt = 1e-3 err by < 1e-6 s. Bound: 1e-4 relative.
    """
    params = load_params(vehicle)
    Z = np.zeros((6, 6))
    sim = Simulator(vehicle, dt=1e-3, integrator="RK4",
                    overrides={"D_l": Z, "D_q": Z, "volume": params.mass / params.rho})
    p = sim.params
    G = restoring_stiffness(p)
    evals, evecs = np.linalg.eig(np.linalg.solve(p.M, G))
    mode = np.argmax(np.abs(evecs[axis, :]) * (np.abs(evals) > 1e-9))
    omega = np.sqrt(evals[mode].real)
    period = 2 * np.pi / omega
    eta0 = np.zeros(6)
    eta0[2] = 5.0
    eta0[axis] = 0.01
    sim.reset(eta0)
    t, angle = [], []
    for _ in range(int(4 * period / 1e-3)):
        sim.step(1)
        t.append(sim.time)
        angle.append(sim.eta[axis])
    t, angle = np.array(t), np.array(angle)
    idx = np.nonzero(np.diff(np.sign(angle)) != 0)[0]
    crossings = t[idx] - angle[idx] * (t[idx + 1] - t[idx]) / (angle[idx + 1] - angle[idx])
    measured = 2 * np.mean(np.diff(crossings))
    assert len(crossings) >= 6
    assert measured == pytest.approx(period, rel=1e-4)


def test_unpowered_body_drifts_with_the_current(vehicle):
    """With damping, an unpowered neutrally buoyant body ends moving with the water.

    Each translational relative speed decays at least as fast as it would alone: with
    linear damping as exp(-t D_l / M) (LAUV surge: 19 kg / 2.4 N s/m = 7.9 s, residual
    ~2e-7 m/s after 150 s), without (BlueROV2 surge and sway) as the quadratic law's
    v0 / (1 + D_q v0 t / M) < M / (D_q t) (BlueROV2 sway: 20.6 / (217 x 150) = 6.3e-4 m/s).
    Bound: the root-sum-square of the three, floor 1e-5 m/s.

    The rotation starts at rest and is driven only through couplings (the Munk moment of
    unequal added masses); where a rotation has no linear damping (BlueROV2 roll and yaw) it
    decays like 1/t, so it is held to the DOP853 solution of Fossen's equations instead:
    RK4 at dt = 0.01 s, error O((omega dt)^4) ~ 1e-7 for the BlueROV2's 1.7 rad/s roll mode,
    measured < 1e-9. Bound: 1e-6 rad/s.
    """
    params = load_params(vehicle)
    v_c_n = np.array([0.3, -0.2, 0.05])
    eta0, t_end = [0, 0, 10, 0, 0, 0.4], 150.0
    sim = Simulator(vehicle, dt=0.01, integrator="RK4", current=v_c_n,
                    overrides={"volume": params.mass / params.rho})
    sim.reset(eta0)
    sim.step(15_000)
    M, d_l, d_q = np.diag(sim.params.M)[:3], np.diag(params.D_l)[:3], np.diag(params.D_q)[:3]
    v0 = np.linalg.norm(v_c_n)
    with np.errstate(divide="ignore"):
        per_dof = np.minimum(v0 * np.exp(-t_end * d_l / M), M / (d_q * t_end))
    v_n = sim.R_nb @ sim.nu[:3]
    assert np.linalg.norm(v_n - v_c_n) < max(1e-5, float(np.linalg.norm(per_dof)))
    ref = reference_solution(sim.params, eta0, np.zeros(6), np.zeros(6), v_c_n, t_end).y[:, -1]
    assert np.abs(sim.nu[3:] - ref[10:]).max() < 1e-6


def test_water_density_body_follows_accelerating_current_exactly(vehicle):
    """m = rho V, CG = CB, starting with the water: Froude-Krylov plus added-mass force
    (seed 000, eqs. 5-7) make the body accelerate exactly with the fluid.

    v_c(t) is smooth; RK4's error on v' = a_c(t) is ~dt^4 |a_c''''| ~ 1e-12.
    Bound: 1e-9 m/s over 10 s.
    """
    params = load_params(vehicle)

    def v_c(t, p_n):
        return np.array([0.5 * np.sin(0.7 * t), 0.3 * (1 - np.cos(0.4 * t)), 0.1 * np.sin(0.5 * t)])

    def a_c(t, p_n):
        return np.array([0.35 * np.cos(0.7 * t), 0.12 * np.sin(0.4 * t), 0.05 * np.cos(0.5 * t)])

    sim = Simulator(vehicle, dt=1e-3, integrator="RK4", current=FieldCurrent(v_c, a_c),
                    overrides={"volume": params.mass / params.rho, "r_b": params.r_g})
    sim.reset([0, 0, 5, 0.1, 0.2, 0.3])
    worst = 0.0
    for _ in range(10):
        sim.step(1000)
        v_n = sim.R_nb @ sim.nu[:3]
        worst = max(worst, np.abs(v_n - v_c(sim.time, None)).max())
    assert worst < 1e-9
    assert np.abs(v_c(sim.time, None)).max() > 0.1  # the water really moved


def test_denser_body_lags_accelerating_current():
    """Control for the test above: a body heavier than water does not follow exactly."""
    params = load_params("odin")
    current = FieldCurrent(lambda t, p: np.array([0.5 * np.sin(0.7 * t), 0, 0]),
                           lambda t, p: np.array([0.35 * np.cos(0.7 * t), 0, 0]))
    sim = Simulator("odin", dt=1e-3, current=current,
                    overrides={"volume": 0.8 * params.mass / params.rho, "r_b": params.r_g})
    sim.reset([0, 0, 5, 0, 0, 0])
    sim.step(2000)
    v_n = sim.R_nb @ sim.nu[:3]
    assert abs(v_n[0] - 0.5 * np.sin(0.7 * sim.time)) > 1e-3


@pytest.mark.parametrize("integrator", ["Euler", "RK4", "implicitfast"])
def test_model_files_load_and_step_without_warnings(vehicle, integrator):
    """Every shipped scene compiles, and steps 5 s at the default dt with no MuJoCo warning."""
    sim = Simulator(vehicle, integrator=integrator, current=[0.1, 0.0, 0.0])
    sim.reset([0, 0, 5, 0, 0, 0], [0.5, 0, 0, 0, 0, 0])
    sim.apply_body_wrench([5.0, 0, 0, 0, 0, 0.1])
    sim.step(1000)
    assert sim.warnings() == {}
    assert np.all(np.isfinite(sim.eta))


def test_implicitfast_agrees_with_rk4(vehicle):
    """implicitfast integrates the water forces explicitly at first order: it must approach RK4.

    Over 2 s at dt = 1e-3 a first-order method errs by O(dt) ~ 1e-3 of the motion: bound 5e-3 m.
    """
    eta0, nu0, tau = random_case(3)
    finals = []
    for integrator in ("RK4", "implicitfast"):
        sim = Simulator(vehicle, dt=1e-3, integrator=integrator, current=[0.1, 0.1, 0])
        sim.reset(eta0, nu0)
        sim.apply_body_wrench(tau)
        sim.step(2000)
        finals.append(sim.eta)
    assert np.abs(finals[0][:3] - finals[1][:3]).max() < 5e-3
