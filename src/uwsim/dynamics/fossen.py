"""Fossen's 6DOF equations as a plain numpy ODE: the independent reference.

The tests check the MuJoCo-stepped vehicle (whose water forces come from
:mod:`uwsim.dynamics.terms`) against a DOP853 integration of this module, so it is written
apart from that definition, from the textbook's matrix forms (Fossen 2011, *Handbook
of Marine Craft Hydrodynamics and Motion Control*): C(nu) as a matrix (Thm 3.2),
D(nu_r) as a matrix, g(eta) from the gravity and buoyancy vectors (eq. 4.6), in numpy.
Do not import :mod:`uwsim.dynamics.terms` here. State

    x = [p_n (3, NED, m), q_nb (4, unit quaternion [w, x, y, z] of R_nb), nu (6, FRD)],

quaternion kinematics (Fossen 2011, eqs. 2.83-2.86) so no Euler singularity.
"""

from __future__ import annotations

import numpy as np

from . import frames
from .currents import CurrentModel, as_current
from .params import VehicleParams


def coriolis_matrix(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) of a symmetric 6x6 inertia M (Fossen 2011, Thm 3.2, eq. 3.46; for C_A eq. 6.43).

    C = [[0, -S(M11 v + M12 w)], [-S(M11 v + M12 w), -S(M21 v + M22 w)]], skew-symmetric.
    """
    v, w = nu[:3], nu[3:]
    S1 = frames.skew(M[:3, :3] @ v + M[:3, 3:] @ w)
    S2 = frames.skew(M[3:, :3] @ v + M[3:, 3:] @ w)
    return np.block([[np.zeros((3, 3)), -S1], [-S1, -S2]])


def damping_matrix(D_l: np.ndarray, D_q: np.ndarray, nu_r: np.ndarray) -> np.ndarray:
    """D(nu_r) = D_l + D_q diag(|nu_r|) (Fossen 2011, eqs. 6.59-6.61, positive convention)."""
    return D_l + D_q * np.abs(nu_r)[None, :]


def restoring_forces(W: float, B: float, r_g: np.ndarray, r_b: np.ndarray, R_nb: np.ndarray) -> np.ndarray:
    """g(eta) = -[f_g + f_b, r_g x f_g + r_b x f_b] with f_g = R_nb^T [0, 0, W] and
    f_b = -R_nb^T [0, 0, B] (Fossen 2011, eq. 4.6)."""
    f_g = R_nb.T @ np.array([0.0, 0.0, W])
    f_b = R_nb.T @ np.array([0.0, 0.0, -B])
    return -np.concatenate([f_g + f_b, frames.skew(r_g) @ f_g + frames.skew(r_b) @ f_b])


def body_state_derivative(p: VehicleParams, t: float, p_n, R_nb, nu_b, tau_b, current: CurrentModel):
    """nu' from (Fossen 2011, eq. 10.2, with the fluid-acceleration force of seed 000, eqs. 5-7)

        (M_RB + M_A) nu' = tau - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r - g(eta)
                           + M_A nu_c' + [rho V a_c_b, r_b x rho V a_c_b],

    with nu_r = nu - [R_nb^T v_c_n, 0] and nu_c' = [R_nb^T a_c_n - omega x R_nb^T v_c_n, 0]
    (eq. 10.8 with the current's material acceleration a_c_n).
    """
    omega_b = nu_b[3:]
    v_c_b = R_nb.T @ np.asarray(current.velocity(t, p_n), dtype=float)
    a_c_b = R_nb.T @ np.asarray(current.acceleration(t, p_n), dtype=float)
    nu_r = nu_b - np.concatenate([v_c_b, np.zeros(3)])
    nu_c_dot = np.concatenate([a_c_b - frames.skew(omega_b) @ v_c_b, np.zeros(3)])
    f_fk = p.rho * p.volume * a_c_b
    rhs = (
        tau_b
        - coriolis_matrix(p.M_RB, nu_b) @ nu_b
        - coriolis_matrix(p.M_A, nu_r) @ nu_r
        - damping_matrix(p.D_l, p.D_q, nu_r) @ nu_r
        - restoring_forces(p.W, p.B, p.r_g, p.r_b, R_nb)
        + p.M_A @ nu_c_dot
        + np.concatenate([f_fk, frames.skew(p.r_b) @ f_fk])
    )
    return np.linalg.solve(p.M, rhs)


def quaternion_derivative(q_nb: np.ndarray, omega_b: np.ndarray) -> np.ndarray:
    """q' = 0.5 q (x) [0, omega_b] (Fossen 2011, eq. 2.86)."""
    w, x, y, z = q_nb
    p, q, r = omega_b
    return 0.5 * np.array(
        [-x * p - y * q - z * r, w * p + y * r - z * q, w * q + z * p - x * r, w * r + x * q - y * p]
    )


class FossenModel:
    """The 6DOF vehicle as an ODE ``f(t, x)`` for scipy's ``solve_ivp``.

    ``tau_b`` (FRD wrench about the origin) is held constant; ``current`` as in
    :class:`uwsim.Simulator`.
    """

    def __init__(self, params: VehicleParams, tau_b=np.zeros(6), current=None):
        self.p = params
        self.tau_b = np.asarray(tau_b, dtype=float)
        self.current = as_current(current)

    @staticmethod
    def state_from(eta_n, nu_b) -> np.ndarray:
        eta_n = np.asarray(eta_n, dtype=float)
        q = frames.quat_from_rotation(frames.rotation_from_euler(*eta_n[3:]))
        return np.concatenate([eta_n[:3], q, np.asarray(nu_b, dtype=float)])

    def __call__(self, t, x):
        p_n, q_nb, nu_b = x[:3], x[3:7], x[7:13]
        R_nb = frames.rotation_from_quat(q_nb)
        nu_dot = body_state_derivative(self.p, t, p_n, R_nb, nu_b, self.tau_b, self.current)
        return np.concatenate([R_nb @ nu_b[:3], quaternion_derivative(q_nb, nu_b[3:]), nu_dot])
