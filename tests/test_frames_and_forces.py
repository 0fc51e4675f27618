"""Frame conversions round-trip; the force terms (uwsim.dynamics.terms, the one definition) equal
hand-derived values and the reference's matrix forms (uwsim.dynamics.fossen)."""

import numpy as np
import pytest

from uwsim import load_params
from uwsim.dynamics import fossen, frames, terms

rng = np.random.default_rng(0)


def value(dm) -> np.ndarray:
    """A force term evaluated on numbers (a CasADi DM) as a flat numpy array."""
    return dm.full().ravel()

ANGLES = [rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi]) for _ in range(20)]


@pytest.mark.parametrize("angles", ANGLES)
def test_euler_rotation_round_trip(angles):
    R = frames.rotation_from_euler(*angles)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(frames.euler_from_rotation(R), angles, atol=1e-12)


@pytest.mark.parametrize("angles", ANGLES)
def test_quaternion_round_trip(angles):
    R = frames.rotation_from_euler(*angles)
    np.testing.assert_allclose(frames.rotation_from_quat(frames.quat_from_rotation(R)), R, atol=1e-14)


def test_euler_matches_elementary_rotations():
    """R_nb = Rz(psi) Ry(theta) Rx(phi) (Fossen 2011, eq. 2.18)."""
    phi, theta, psi = 0.3, -0.4, 1.1
    c, s = np.cos, np.sin
    Rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    Ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    Rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    np.testing.assert_allclose(frames.rotation_from_euler(phi, theta, psi), Rz @ Ry @ Rx, atol=1e-15)


@pytest.mark.parametrize("angles", ANGLES[:5])
def test_mujoco_pose_and_velocity_round_trip(angles):
    eta = np.concatenate([[1.0, -2.0, 3.0], angles])
    qpos = frames.qpos_from_eta(eta)
    R_mj = frames.rotation_from_quat(qpos[3:])
    np.testing.assert_allclose(frames.eta_from_pose(qpos[:3], R_mj), eta, atol=1e-12)
    nu = rng.normal(size=6)
    np.testing.assert_allclose(frames.nu_from_qvel(frames.qvel_from_nu(nu, R_mj), R_mj), nu, atol=1e-14)
    # NED depth is MuJoCo's -z; FRD's y is FLU's -y
    assert qpos[2] == -3.0
    tau = rng.normal(size=6)
    qvel = frames.qvel_from_nu(nu, R_mj)
    assert frames.qfrc_from_body_wrench(tau, R_mj) @ qvel == pytest.approx(tau @ nu, rel=1e-12)


def test_flu_matrix_conversion_is_consistent_with_vectors():
    A = rng.normal(size=(6, 6))
    x = rng.normal(size=6)
    np.testing.assert_allclose(frames.matrix6_flu_from_frd(A) @ (frames.S6 * x), frames.S6 * (A @ x))


def test_cross_and_skew():
    a, b = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(frames.cross3(a, b), np.cross(a, b), atol=1e-15)
    np.testing.assert_allclose(frames.skew(a) @ b, np.cross(a, b), atol=1e-15)


def test_wrap_angle():
    np.testing.assert_allclose(frames.wrap_angle([3 * np.pi / 2, -3 * np.pi / 2, 0.1]),
                               [-np.pi / 2, np.pi / 2, 0.1], atol=1e-15)


def random_spd(n=6, seed=1):
    A = np.random.default_rng(seed).normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def test_coriolis_matrix_is_skew_and_matches_kirchhoff_form():
    """C(nu) of Fossen's Thm 3.2 is skew-symmetric (does no work) and C(nu) nu = Kirchhoff form."""
    M = random_spd()
    nu = rng.normal(size=6)
    C = fossen.coriolis_matrix(M, nu)
    np.testing.assert_allclose(C, -C.T, atol=1e-14)
    np.testing.assert_allclose(C @ nu, value(terms.coriolis_force(M, nu)), atol=1e-12)
    assert nu @ value(terms.coriolis_force(M, nu)) == pytest.approx(0.0, abs=1e-12)


def test_coriolis_of_rigid_body_by_hand():
    """Point mass m at the origin spinning with r about z and moving with u: m [-r v... ] by hand.

    C_RB(nu) nu = [m (omega x v), omega x (I omega)] for CG at the origin.
    """
    m, I = 2.0, np.diag([1.0, 2.0, 3.0])
    M = np.block([[m * np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), I]])
    nu = np.array([1.0, 0.5, 0.0, 0.2, 0.0, 0.3])
    v, w = nu[:3], nu[3:]
    expected = np.concatenate([m * np.cross(w, v), np.cross(w, I @ w)])
    np.testing.assert_allclose(value(terms.coriolis_force(M, nu)), expected, atol=1e-15)


def test_damping_with_couplings_by_hand():
    """Linear part D_l nu and quadratic part D_q (|nu| o nu), signs opposing motion."""
    D_l = np.zeros((6, 6))
    D_l[1, 1], D_l[1, 5] = 23.0, -11.5
    D_q = np.zeros((6, 6))
    D_q[5, 5], D_q[5, 1] = 9.1, 1.5
    nu = np.array([0.0, 0.2, 0.0, 0.0, 0.0, -0.1])
    f = value(terms.damping_force(D_l, D_q, nu))
    assert f[1] == pytest.approx(-(23.0 * 0.2 - 11.5 * -0.1))
    assert f[5] == pytest.approx(-(9.1 * 0.1 * -0.1 + 1.5 * 0.2 * 0.2))
    assert np.count_nonzero(f) == 2


def test_restoring_equals_fossen_euler_form():
    """Vector form of -g(eta) equals the component form of Fossen 2011, eq. 4.6."""
    W, B = 176.58, 177.58
    xg, yg, zg = 0.01, -0.02, 0.03
    xb, yb, zb = -0.01, 0.0, -0.02
    phi, theta = 0.3, -0.5
    R = frames.rotation_from_euler(phi, theta, 0.9)
    c, s = np.cos, np.sin
    g = np.array([
        (W - B) * s(theta),
        -(W - B) * c(theta) * s(phi),
        -(W - B) * c(theta) * c(phi),
        -(yg * W - yb * B) * c(theta) * c(phi) + (zg * W - zb * B) * c(theta) * s(phi),
        (zg * W - zb * B) * s(theta) + (xg * W - xb * B) * c(theta) * c(phi),
        -(xg * W - xb * B) * c(theta) * s(phi) - (yg * W - yb * B) * s(theta),
    ])
    tau = value(terms.restoring_wrench(W, B, np.array([xg, yg, zg]), np.array([xb, yb, zb]), R[2, :]))
    np.testing.assert_allclose(tau, -g, atol=1e-12)


def test_fluid_acceleration_wrench_by_hand():
    """rho V a at the CB plus M_A nu_c'."""
    M_A = np.diag([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    a_b = np.array([0.1, -0.2, 0.3])
    r_b = np.array([0.0, 0.0, -0.1])
    nu_c_dot = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.0])
    tau = value(terms.fluid_acceleration_wrench(10.0, r_b, M_A, a_b, nu_c_dot))
    np.testing.assert_allclose(tau[:3], 10.0 * a_b + [0.1, -0.4, 0.9])
    np.testing.assert_allclose(tau[3:], np.cross(r_b, 10.0 * a_b))


def test_current_rate_of_constant_current_in_rotating_frame():
    """Yawing at r under a steady north current: d/dt (R^T v_c) = -omega x v_c_b."""
    v_c_b = np.array([1.0, 0.0, 0.0])
    rate = value(terms.current_rate_body(np.zeros(3), v_c_b, np.array([0, 0, 0.5])))
    np.testing.assert_allclose(rate, [0.0, -0.5, 0.0, 0, 0, 0])


def _lauv_sources(p):
    assert p.mass == 18.0 and p.W == pytest.approx(176.58)
    assert p.B == pytest.approx(177.58, abs=0.01)
    np.testing.assert_allclose(p.r_b - p.r_g, [0, 0, -0.01])  # CB 1 cm above CG
    assert p.D_l[1, 5] == -11.5 and p.D_l[5, 1] == 3.1 and p.D_q[4, 2] == -1.5


def _odin_sources(p):
    assert p.B == pytest.approx(p.W, rel=1e-12)
    assert p.r_g[2] > p.r_b[2]  # CG below CB
    np.testing.assert_allclose(np.diag(p.I_g), [5.46, 5.29, 5.72])
    np.testing.assert_allclose(np.diag(p.M_A)[:3], 0.5 * 998 * 0.14, rtol=1e-12)


def _bluerov2_sources(p):  # von Benzon et al. (2022), shared/reference/bluerov2.md
    assert p.mass == 13.5 and p.g == 9.82 and p.rho == 1000.0 and p.volume == 0.0134
    np.testing.assert_array_equal(np.diag(p.I_g), [0.26, 0.23, 0.37])
    np.testing.assert_array_equal(p.r_b - p.r_g, [0, 0, -0.01])  # CB 1 cm above CG
    np.testing.assert_array_equal(np.diag(p.M_A), [6.36, 7.12, 18.68, 0.189, 0.135, 0.222])
    np.testing.assert_array_equal(np.diag(p.D_l), [13.7, 0, 33.0, 0, 0.8, 0])
    np.testing.assert_array_equal(np.diag(p.D_q), [141.0, 217.0, 190.0, 1.19, 0.47, 1.5])
    for m in (p.M_A, p.D_l, p.D_q):
        assert np.count_nonzero(m - np.diag(np.diag(m))) == 0


SHIPPED_SOURCES = {"lauv": _lauv_sources, "odin": _odin_sources, "bluerov2": _bluerov2_sources}
"""Per shipped vehicle: checks of its loaded parameters against its README's sources."""


def test_shipped_parameters(vehicle):
    """Loaded parameters match the sources in models/<vehicle>/README.md."""
    p = load_params(vehicle)
    assert p.M_RB.shape == (6, 6) and np.allclose(p.M_RB, p.M_RB.T)
    assert np.all(np.linalg.eigvalsh(p.M) > 0)
    SHIPPED_SOURCES[vehicle](p)


def test_a_mocap_heading_quaternion_is_the_matrix_paths():
    """frames.quat_mj_from_heading (a ship's MuJoCo quaternion from its heading, in closed form)
    equals quat_from_rotation(R_mj_from_R_nb(R_z(psi))) for headings all round, both signs and
    beyond +-2 pi (the same w >= 0 sign): round-off of cos and sin against Shepperd's square root,
    within 4 ulp of 1."""
    for psi in np.linspace(-4 * np.pi, 4 * np.pi, 721):
        matrix_path = frames.quat_from_rotation(frames.R_mj_from_R_nb(frames.rotation_from_euler(0.0, 0.0, psi)))
        np.testing.assert_allclose(frames.quat_mj_from_heading(psi), matrix_path, rtol=0, atol=4 * np.finfo(float).eps)
