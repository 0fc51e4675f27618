"""Fossen's 6DOF equations as a plain ODE, independent of MuJoCo.

Used as the reference the MuJoCo-stepped vehicle is checked against, and as
the plant model anywhere a numpy model is handy. State

    x = [p_n (3, NED, m), q_nb (4, unit quaternion [w, x, y, z] of R_nb), nu (6, FRD)],

quaternion kinematics (Fossen 2011, eqs. 2.83-2.86) so no Euler singularity.
"""

from __future__ import annotations

import numpy as np

from . import frames, hydro
from .currents import CurrentModel, as_current
from .params import VehicleParams


def body_state_derivative(p: VehicleParams, t: float, p_n, R_nb, nu_b, tau_b, current: CurrentModel):
    """nu' from (M_RB + M_A) nu' = tau + tau_hyd + tau_W - C_RB(nu) nu (Fossen 2011, eq. 10.2).

    tau_hyd (hydro.hydrodynamic_wrench) holds -C_A(nu_r) nu_r - D(nu_r) nu_r,
    buoyancy, the Froude-Krylov force and M_A nu_c'; tau_W is the weight at the CG.
    """
    omega_b = nu_b[3:]
    v_c_b = R_nb.T @ current.velocity(t, p_n)
    a_c_n = current.acceleration(t, p_n)
    nu_r = nu_b - np.concatenate([v_c_b, np.zeros(3)])
    nu_c_dot = hydro.current_rate_body(a_c_n, v_c_b, omega_b, R_nb)
    rhs = (
        tau_b
        + hydro.hydrodynamic_wrench(p, nu_r, R_nb, R_nb.T @ a_c_n, nu_c_dot)
        + hydro.gravity_wrench(p.W, p.r_g, R_nb)
        - hydro.coriolis_force(p.M_RB, nu_b)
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
