"""Control vector fields and decoupling vector fields of a submerged rigid body (seed 002, §4).

The affine-connection control system of seed 002 (eq. 28, ideal fluid, CG = CB, neutral
buoyancy) is ``nabla_{gamma'} gamma' = sum_i sigma_i I^-1_i``: the geometric acceleration of
eq. 18 driven by the input vector fields ``I^-1_i = G^-1 e_i`` (eq. 23), the columns of the
inverse kinetic-energy metric G (eq. 17, here the 6x6 system inertia M_RB + M_A about the
body origin). A thruster j pushing with the body wrench ``b_j`` (a column of the thrust
control matrices, eqs. 29-30) is the input vector field ``G^-1 b_j``.

All vector fields here are left-invariant: a body twist ``V = (nu, Omega)`` (FRD, m/s and
rad/s at unit parameter speed). For such fields eq. 18 gives the covariant derivative

    nabla_V V = G^-1 C(V) V = (M^-1 (Omega x M nu), J^-1 (Omega x J Omega + nu x M nu))

(the second form for G = diag(M, J)); ``uwsim.dynamics.terms.coriolis_force`` computes ``C(V) V``
for any symmetric G (Kirchhoff's form). V is a decoupling vector field (Definition 4.1)
if and only if V and nabla_V V both lie in the span of the input vector fields (Bullo and
Lewis 2005, quoted in §4.1), i.e. G V and C(V) V both lie in the span of the wrenches
the available thrusters make.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics.terms import coriolis_force

AXES = ("surge", "sway", "heave", "roll", "pitch", "yaw")
"""Names of the six pure motions I^-1_1 .. I^-1_6 (body axes, FRD)."""


def input_vector_fields(G: np.ndarray, B_wrench: np.ndarray) -> np.ndarray:
    """The input vector fields G^-1 b_j (6 x n) of thrusters with wrench columns ``B_wrench`` (eq. 23)."""
    return np.linalg.solve(G, B_wrench)


def covariant_derivative(G: np.ndarray, V_b: np.ndarray) -> np.ndarray:
    """nabla_V V of the left-invariant vector field V (a body twist), seed 002 eq. 18."""
    return np.linalg.solve(G, np.asarray(coriolis_force(G, np.asarray(V_b, float)), dtype=float).ravel())


def span_residual(basis: np.ndarray, v: np.ndarray) -> float:
    """Distance of ``v`` from the column span of ``basis``, relative to |v| (0 when v = 0)."""
    v = np.asarray(v, float)
    norm = np.linalg.norm(v)
    if norm == 0.0:
        return 0.0
    coef, *_ = np.linalg.lstsq(basis, v, rcond=None)
    return float(np.linalg.norm(basis @ coef - v) / norm)


@dataclass(frozen=True)
class DecouplingCheck:
    """Relative distances of V and of nabla_V V from the span of the input vector fields."""

    field_residual: float
    derivative_residual: float

    def holds(self, tol: float = 1e-9) -> bool:
        return self.field_residual <= tol and self.derivative_residual <= tol


def decoupling_check(G: np.ndarray, B_wrench: np.ndarray, V_b: np.ndarray) -> DecouplingCheck:
    """Seed 002's condition for a decoupling vector field (§4.1): V and nabla_V V in span I^-1."""
    fields = input_vector_fields(G, B_wrench)
    return DecouplingCheck(span_residual(fields, V_b), span_residual(fields, covariant_derivative(G, V_b)))


def pure_motion(axis: int, h: float) -> np.ndarray:
    """h I^-1_i written as a body twist: motion along or about one body axis (Definition 4.4).

    The coefficient is the body velocity component itself (m/s or rad/s at unit parameter
    speed), so the integral curve over s in [0, 1] moves by h along (about) that axis."""
    V = np.zeros(6)
    V[axis] = h
    return V


def axial_motion(axis: int, h_translation: float, h_rotation: float) -> np.ndarray:
    """h_i I^-1_i + h_{i+3} I^-1_{i+3}: translation along and rotation about one axis (Definition 4.5)."""
    return pure_motion(axis, h_translation) + pure_motion(axis + 3, h_rotation)


def coordinate_motion(h: dict[int, float]) -> np.ndarray:
    """h_i I^-1_i + h_j I^-1_j + h_k I^-1_k with i in {1, 4}, j in {2, 5}, k in {3, 6} (Definition 4.6).

    ``h`` maps 0-based axes (0 or 3, 1 or 4, 2 or 5) to coefficients."""
    groups = [{0, 3}, {1, 4}, {2, 5}]
    if len(h) != 3 or any(len(set(h) & g) != 1 for g in groups):
        raise ValueError(f"a coordinate motion takes one axis from each of {groups}, found {sorted(h)}")
    V = np.zeros(6)
    for axis, value in h.items():
        V[axis] = value
    return V
