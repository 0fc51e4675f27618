"""Pure hydrodynamic force functions (Fossen 2011, *Handbook of Marine Craft
Hydrodynamics and Motion Control*).

Every function takes arrays in the body frame FRD (or NED for world vectors),
SI units, and returns a body-frame quantity; none touches MuJoCo. Wrenches are
``[X, Y, Z, K, M, N]`` about the body-frame origin, as forces *on* the vehicle.

The equations of motion these terms complete are (Fossen 2011, eq. 10.1-10.2,
with the fluid-acceleration force of seed 000, eqs. 5-7):

    M_RB nu' + C_RB(nu) nu + M_A nu_r' + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta)
        = tau + tau_FK,

with ``nu_r = nu - nu_c`` the velocity relative to the water.
"""

from __future__ import annotations

import numpy as np

from .frames import cross3, skew


def coriolis_matrix(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) of a symmetric 6x6 inertia matrix M (Fossen 2011, Thm 3.2, eq. 3.46).

    C = [[0, -S(M11 v + M12 w)], [-S(M11 v + M12 w), -S(M21 v + M22 w)]], used
    for C_RB (eq. 3.46) and for C_A (eq. 6.43) alike. C is skew-symmetric.
    """
    p = M @ nu
    S1 = skew(p[:3])
    S2 = skew(p[3:])
    Z = np.zeros((3, 3))
    return np.block([[Z, -S1], [-S1, -S2]])


def coriolis_force(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) nu for a symmetric M, in Kirchhoff form (equals coriolis_matrix(M, nu) @ nu).

    With p = M nu split into (p1, p2) and nu into (v, w):
    C(nu) nu = [w x p1, v x p1 + w x p2].
    """
    p = M @ nu
    v, w = nu[:3], nu[3:]
    p1, p2 = p[:3], p[3:]
    return np.concatenate([cross3(w, p1), cross3(v, p1) + cross3(w, p2)])


def damping_force(D_l: np.ndarray, D_q: np.ndarray, nu_r: np.ndarray) -> np.ndarray:
    """-D(nu_r) nu_r with full linear and quadratic matrices (Fossen 2011, eqs. 6.59-6.61).

    D(nu_r) nu_r = D_l nu_r + D_q (|nu_r| o nu_r): entry D_q[i, j] multiplies
    |nu_r_j| nu_r_j, so off-diagonal (coupling) terms are honoured. Both
    matrices are in the positive convention, D_l = -[X_u, X_v, ...].
    """
    return -(D_l @ nu_r) - D_q @ (np.abs(nu_r) * nu_r)


def gravity_wrench(W: float, r_g_b: np.ndarray, R_nb: np.ndarray) -> np.ndarray:
    """Weight W (N) acting at the CG r_g_b: the W part of -g(eta) (Fossen 2011, eq. 4.6)."""
    f_g_b = W * R_nb[2, :]  # R_nb^T [0, 0, W]
    return np.concatenate([f_g_b, cross3(r_g_b, f_g_b)])


def buoyancy_wrench(B: float, r_b_b: np.ndarray, R_nb: np.ndarray) -> np.ndarray:
    """Buoyancy B (N) acting at the CB r_b_b: the B part of -g(eta) (Fossen 2011, eq. 4.6)."""
    f_b_b = -B * R_nb[2, :]  # R_nb^T [0, 0, -B]
    return np.concatenate([f_b_b, cross3(r_b_b, f_b_b)])


def restoring_wrench(W, B, r_g_b, r_b_b, R_nb) -> np.ndarray:
    """-g(eta): gravity and buoyancy with CG and CB apart (Fossen 2011, eq. 4.6)."""
    return gravity_wrench(W, r_g_b, R_nb) + buoyancy_wrench(B, r_b_b, R_nb)


def current_rate_body(a_c_n: np.ndarray, v_c_b: np.ndarray, omega_b: np.ndarray, R_nb) -> np.ndarray:
    """nu_c' (6-vector): the body-frame rate of the current's body-frame velocity.

    nu_c = [R_nb^T v_c_n, 0] gives nu_c' = [R_nb^T a_c_n - omega x v_c_b, 0]
    (Fossen 2011, eq. 10.8 for a constant current, with a_c_n added).
    a_c_n is the fluid acceleration in NED (material derivative).
    """
    return np.concatenate([R_nb.T @ a_c_n - cross3(omega_b, v_c_b), np.zeros(3)])


def fluid_acceleration_wrench(rho_V: float, r_b_b, M_A, a_c_b, nu_c_dot_b) -> np.ndarray:
    """Force of an accelerating fluid: Froude-Krylov plus added mass (seed 000, eqs. 5-7).

    The pressure gradient that accelerates the fluid pushes the body with
    rho V a_c at the CB; the added-mass term -M_A nu_r' = -M_A nu' + M_A nu_c'
    contributes + M_A nu_c'. A body of density rho (m = rho V, CG = CB) with
    nu = nu_c then accelerates exactly with the fluid.
    """
    f_fk_b = rho_V * a_c_b
    return np.concatenate([f_fk_b, cross3(r_b_b, f_fk_b)]) + M_A @ nu_c_dot_b


def hydrodynamic_wrench(p, nu_r_b, R_nb, a_c_b, nu_c_dot_b) -> np.ndarray:
    """All water forces except the M_A nu' inertia term (which stays on the left).

    tau_hyd = -C_A(nu_r) nu_r - D(nu_r) nu_r + buoyancy + tau_FK + M_A nu_c'.
    ``p`` is a :class:`uwsim.params.VehicleParams`; gravity is not included
    (MuJoCo applies it to the rigid body).
    """
    return (
        -coriolis_force(p.M_A, nu_r_b)
        + damping_force(p.D_l, p.D_q, nu_r_b)
        + buoyancy_wrench(p.B, p.r_b, R_nb)
        + fluid_acceleration_wrench(p.rho * p.volume, p.r_b, p.M_A, a_c_b, nu_c_dot_b)
    )


def kinetic_energy(M: np.ndarray, nu: np.ndarray) -> float:
    """0.5 nu^T M nu (J), e.g. with M = M_RB + M_A and nu relative to the water."""
    return 0.5 * float(nu @ M @ nu)

