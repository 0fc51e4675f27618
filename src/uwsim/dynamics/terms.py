"""Fossen's hydrodynamic force terms, written once (Fossen 2011, *Handbook of Marine
Craft Hydrodynamics and Motion Control*).

This module is the one definition of the water forces. Every function is written in
CasADi and takes numbers (numpy arrays, floats) or CasADi symbols alike, so that

* the MPCs' prediction model (:mod:`uwsim.dynamics.prediction`) calls them on its symbols with
  the vehicle's numbers baked in;
* the water callback (:mod:`uwsim.plant.water_kernel`) calls them on symbols for the state
  *and* the parameters, and that one CasADi function is both compiled to C (the
  compiled callback, :mod:`uwsim.plant.native`) and evaluated in place on numpy buffers
  (the Python callback);
* the PID's restoring feed-forward evaluates :func:`restoring_wrench` numerically.

**A new force term is added here, and only here**: write it as a function below, add
it to :func:`hydrodynamic_wrench`, and name any new coefficient of
:class:`uwsim.dynamics.params.VehicleParams` in :data:`WATER_PARAMETERS`. The C, the Python
path and the prediction model all follow. (The test oracles do not: the DOP853
reference :mod:`uwsim.dynamics.fossen` and the hand-computed force tests are written apart.)

All quantities are in the body frame FRD (world vectors in NED), SI units; wrenches
are ``[X, Y, Z, K, M, N]`` about the body origin, as forces *on* the vehicle. The
equations of motion these terms complete are (Fossen 2011, eqs. 10.1-10.2, with the
fluid-acceleration force of seed 000, eqs. 5-7):

    M_RB nu' + C_RB(nu) nu + M_A nu_r' + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta)
        = tau + tau_FK,

with ``nu_r = nu - nu_c`` the velocity relative to the water.
"""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np

WATER_PARAMETERS = {
    "M_A": (6, 6),
    "D_l": (6, 6),
    "D_q": (6, 6),
    "B": (),
    "r_b": (3,),
    "rho": (),
    "volume": (),
}
"""The :class:`uwsim.dynamics.params.VehicleParams` fields :func:`hydrodynamic_wrench` reads, with
their shapes: the parameters of the compiled callback, packed by :func:`pack_parameters`."""


def cross(a, b):
    """a x b of two 3-vectors (CasADi column)."""
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def wrench_at(f_b, r_b):
    """[f, r x f]: the wrench about the origin of a force f_b (N, FRD) acting at r_b (m)."""
    return ca.vertcat(f_b, cross(r_b, f_b))


def relative_velocity(nu_b, v_c_b):
    """nu_r = nu - [v_c_b, 0]: the body velocity relative to the water (Fossen 2011, eq. 10.5)."""
    return ca.vertcat(nu_b[0:3] - v_c_b, nu_b[3:6])


def current_rate_body(a_c_b, v_c_b, omega_b):
    """nu_c' (6): the body-frame rate of the current's body-frame velocity nu_c = [R_nb^T v_c_n, 0].

    nu_c' = [R_nb^T a_c_n - omega_b x v_c_b, 0] (Fossen 2011, eq. 10.8 for a constant
    current, with the fluid's material acceleration a_c_b = R_nb^T a_c_n added).
    """
    return ca.vertcat(a_c_b - cross(omega_b, v_c_b), 0.0, 0.0, 0.0)


def coriolis_force(M, nu):
    """C(nu) nu of a symmetric 6x6 inertia M in Kirchhoff form (Fossen 2011, Thm 3.2, eq. 3.46).

    With p = M nu split into (p1, p2) and nu into (v, w): C(nu) nu = [w x p1, v x p1 + w x p2];
    used for C_RB (eq. 3.46) and C_A (eq. 6.43) alike.
    """
    p = ca.mtimes(M, nu)
    v, w = nu[0:3], nu[3:6]
    return ca.vertcat(cross(w, p[0:3]), cross(v, p[0:3]) + cross(w, p[3:6]))


def damping_force(D_l, D_q, nu_r):
    """-D(nu_r) nu_r with full linear and quadratic matrices (Fossen 2011, eqs. 6.59-6.61).

    D(nu_r) nu_r = D_l nu_r + D_q (|nu_r| o nu_r): entry D_q[i, j] multiplies
    |nu_r_j| nu_r_j, so off-diagonal (coupling) terms are honoured. Both matrices are in
    the positive convention, D_l = -[X_u, X_v, ...].
    """
    return -ca.mtimes(D_l, nu_r) - ca.mtimes(D_q, ca.fabs(nu_r) * nu_r)


def gravity_wrench(W, r_g, down_b):
    """The weight W (N) at the CG r_g: the W part of -g(eta) (Fossen 2011, eq. 4.6).

    ``down_b = R_nb^T [0, 0, 1]``, the NED down axis in the body frame (the last row of R_nb).
    """
    return wrench_at(W * down_b, r_g)


def buoyancy_wrench(B, r_b, down_b):
    """Buoyancy B (N) at the CB r_b: the B part of -g(eta) (Fossen 2011, eq. 4.6)."""
    return wrench_at(-B * down_b, r_b)


def restoring_wrench(W, B, r_g, r_b, down_b):
    """-g(eta): weight at the CG and buoyancy at the CB (Fossen 2011, eq. 4.6)."""
    return gravity_wrench(W, r_g, down_b) + buoyancy_wrench(B, r_b, down_b)


def fluid_acceleration_wrench(rho_V, r_b, M_A, a_c_b, nu_c_dot_b):
    """Force of an accelerating fluid: Froude-Krylov plus added mass (seed 000, eqs. 5-7).

    The pressure gradient that accelerates the fluid pushes the body with rho V a_c at
    the CB; the added-mass term -M_A nu_r' = -M_A nu' + M_A nu_c' contributes + M_A nu_c'.
    A body of density rho (m = rho V, CG = CB) with nu = nu_c then accelerates exactly
    with the fluid.
    """
    return wrench_at(rho_V * a_c_b, r_b) + ca.mtimes(M_A, nu_c_dot_b)


def hydrodynamic_wrench(p, nu_r_b, down_b, a_c_b, nu_c_dot_b):
    """All water forces on the vehicle except the M_A nu' inertia term (which stays on the left).

    tau_hyd = -C_A(nu_r) nu_r - D(nu_r) nu_r + buoyancy + tau_FK + M_A nu_c'.
    ``p`` holds the :data:`WATER_PARAMETERS` as attributes (a
    :class:`uwsim.dynamics.params.VehicleParams`, or :func:`symbolic_parameters`); gravity is not
    included (MuJoCo applies it to the rigid body).
    """
    return (
        -coriolis_force(p.M_A, nu_r_b)
        + damping_force(p.D_l, p.D_q, nu_r_b)
        + buoyancy_wrench(p.B, p.r_b, down_b)
        + fluid_acceleration_wrench(p.rho * p.volume, p.r_b, p.M_A, a_c_b, nu_c_dot_b)
    )


def symbolic_parameters() -> tuple[ca.SX, SimpleNamespace]:
    """(theta, p): a symbol vector of all :data:`WATER_PARAMETERS` and the same entries as
    attributes of ``p`` in their shapes (matrices row-major in theta, as :func:`pack_parameters`)."""
    theta = ca.SX.sym("theta", parameter_count())
    fields, at = {}, 0
    for name, shape in WATER_PARAMETERS.items():
        n = int(np.prod(shape, dtype=int))
        block = theta[at:at + n]
        if len(shape) == 2:
            block = ca.reshape(block, shape[1], shape[0]).T  # row-major
        fields[name] = block if shape else block[0]
        at += n
    return theta, SimpleNamespace(**fields)


def parameter_count() -> int:
    """Length of the packed parameter vector."""
    return sum(int(np.prod(shape, dtype=int)) for shape in WATER_PARAMETERS.values())


def pack_parameters(params) -> np.ndarray:
    """The :data:`WATER_PARAMETERS` of ``params`` as one float vector (matrices row-major)."""
    parts = []
    for name, shape in WATER_PARAMETERS.items():
        value = np.asarray(getattr(params, name), dtype=float)
        if value.shape != shape:
            raise ValueError(f"parameter {name} has shape {value.shape}, expected {shape}")
        parts.append(value.ravel())
    return np.concatenate(parts)
