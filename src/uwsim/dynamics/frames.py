"""Frame conventions and every conversion between Fossen's frames and MuJoCo's.

Users and controllers speak Fossen (2011):

* ``eta = [x, y, z, phi, theta, psi]``: position of the body-frame origin in NED
  (metres) and ZYX Euler angles (radians) of the body frame relative to NED;
* ``nu = [u, v, w, p, q, r]``: linear and angular velocity of the body frame
  relative to NED, expressed in the body frame FRD (forward, right, down).

MuJoCo's world is z-up. uwsim's MuJoCo world is NWU (x north, y west, z up) and
each MuJoCo body frame is FLU (forward, left, up): both are Fossen's frames
turned by 180 degrees about their x axis, ``S = diag(1, -1, -1)``. So

    p_mj = S p_n,    R_mj = S R_nb S,    v_b_flu = S v_b_frd.

``S`` is a proper rotation (det S = +1), so cross products commute with it,
``S a x S b = S (a x b)``, and a 6x6 matrix in FRD maps to FLU as ``S6 A S6``.

MuJoCo's free joint velocity is ``qvel = [v_world (3), omega_body (3)]``: the
origin's linear velocity in the world frame and the angular velocity in the
body frame. ``nu_flu = T qvel`` with ``T = blockdiag(R_mj^T, I)``.
"""

from __future__ import annotations

import math

import numpy as np

S3 = np.array([1.0, -1.0, -1.0])
"""Diagonal of S = diag(1, -1, -1): NED <-> NWU and FRD <-> FLU."""
S6 = np.concatenate([S3, S3])
"""Diagonal of blockdiag(S, S), for 6-vectors (velocities, wrenches)."""


def skew(a: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix S(a) with S(a) b = a x b (Fossen 2011, eq. 2.9)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors, written out: np.cross costs ~30 us on 3-vectors."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def rotation_from_euler(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_nb(Theta) for ZYX Euler angles in radians (Fossen 2011, eq. 2.18)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.array(
        [
            [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
            [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
            [-st, ct * sf, ct * cf],
        ]
    )


def euler_from_rotation(R_nb: np.ndarray) -> np.ndarray:
    """ZYX Euler angles [phi, theta, psi] (rad) of R_nb (Fossen 2011, eq. 2.65).

    theta is in [-pi/2, pi/2]; phi and psi in (-pi, pi].
    """
    phi = np.arctan2(R_nb[2, 1], R_nb[2, 2])
    theta = -np.arcsin(np.clip(R_nb[2, 0], -1.0, 1.0))
    psi = np.arctan2(R_nb[1, 0], R_nb[0, 0])
    return np.array([phi, theta, psi])


def quat_from_rotation(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix (Shepperd's method)."""
    tr = np.trace(R)
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion [w, x, y, z] (Fossen 2011, eq. 2.72)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def R_mj_from_R_nb(R_nb: np.ndarray) -> np.ndarray:
    """MuJoCo body orientation (FLU in NWU) from Fossen's R_nb (FRD in NED)."""
    return S3[:, None] * R_nb * S3[None, :]


R_nb_from_R_mj = R_mj_from_R_nb  # S R S is an involution
"""Fossen's R_nb from MuJoCo's body orientation: the same map as its inverse."""


def quat_mj_from_heading(psi: float) -> tuple[float, float, float, float]:
    """MuJoCo's quaternion [w, x, y, z] (w >= 0) of a body turned by heading psi alone (rad, about
    NED's down): quat_from_rotation(R_mj_from_R_nb(R_z(psi))) in closed form. R_mj_from_R_nb of
    R_z(psi) (eq. 2.18 with phi = theta = 0) is a turn by -psi about NWU's up, whose quaternion is
    [cos(psi/2), 0, 0, -sin(psi/2)], negated when w < 0 (e.g. a ship placed every control step)."""
    w, z = math.cos(0.5 * psi), -math.sin(0.5 * psi)
    return (w, 0.0, 0.0, z) if w >= 0.0 else (-w, 0.0, 0.0, -z)


def qpos_from_eta(eta_n: np.ndarray) -> np.ndarray:
    """Free-joint qpos [p_mj (3), quat_mj (4)] from eta = [x, y, z, phi, theta, psi]."""
    eta_n = np.asarray(eta_n, dtype=float)
    R_mj = R_mj_from_R_nb(rotation_from_euler(*eta_n[3:]))
    return np.concatenate([S3 * eta_n[:3], quat_from_rotation(R_mj)])


def eta_from_pose(p_mj: np.ndarray, R_mj: np.ndarray) -> np.ndarray:
    """eta (NED, ZYX Euler) from a MuJoCo position and orientation matrix."""
    return np.concatenate([S3 * p_mj, euler_from_rotation(R_nb_from_R_mj(R_mj))])


def nu_from_qvel(qvel: np.ndarray, R_mj: np.ndarray) -> np.ndarray:
    """Fossen's nu (FRD body frame) from a free joint's qvel: nu = S6 T qvel."""
    return S6 * np.concatenate([R_mj.T @ qvel[:3], qvel[3:6]])


def qvel_from_nu(nu_b: np.ndarray, R_mj: np.ndarray) -> np.ndarray:
    """A free joint's qvel from Fossen's nu: the inverse of :func:`nu_from_qvel`."""
    nu_flu = S6 * np.asarray(nu_b, dtype=float)
    return np.concatenate([R_mj @ nu_flu[:3], nu_flu[3:]])


def qfrc_from_body_wrench(tau_b: np.ndarray, R_mj: np.ndarray) -> np.ndarray:
    """Free-joint generalized force T^T S6 tau for a wrench tau (FRD, about the origin).

    Power is preserved: tau . nu == qfrc . qvel.
    """
    tau_flu = S6 * np.asarray(tau_b, dtype=float)
    return np.concatenate([R_mj @ tau_flu[:3], tau_flu[3:]])


def matrix6_flu_from_frd(A_frd: np.ndarray) -> np.ndarray:
    """A 6x6 matrix acting on body 6-vectors, moved from FRD to FLU: S6 A S6."""
    return S6[:, None] * A_frd * S6[None, :]


def vector_flu_from_frd(a_frd: np.ndarray) -> np.ndarray:
    """A body-frame 3-vector moved from FRD to FLU (also NED -> NWU for world vectors)."""
    return S3 * np.asarray(a_frd, dtype=float)


vector_frd_from_flu = vector_flu_from_frd  # S is its own inverse
"""A body-frame 3-vector moved from FLU to FRD (also NWU -> NED)."""


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """T_Theta with Theta' = T_Theta omega_b (Fossen 2011, eq. 2.41); singular at theta = +-pi/2."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    return np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])


def wrap_angle(a):
    """Wrap angles (rad) to (-pi, pi]."""
    return -((-np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi)
