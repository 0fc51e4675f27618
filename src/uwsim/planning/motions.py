"""Seed 002's motion plans from eta_init at rest to eta_final at rest, found from eta_final alone.

- Fully actuated: pure motions (§4.2: "any two configurations can be connected simply
  through the use of a concatenation of pure motions"): surge, sway, heave in the start
  frame, then yaw, pitch, roll.
- V set only (heave, roll, pitch; §4.2, first example): pitch and roll point the body z axis
  at the target, a pure heave covers the distance, then pitch-roll-pitch (a Y-X-Y Euler
  decomposition) realize the final attitude, e.g. the -90 deg yaw.
- H set only (surge, sway, yaw) plus a buoyancy control (§4.2, second example): the
  coordinate motion h1 I1 + h2 I2 + h6 I6 whose integral curve ends at (x_f, y_f, psi_f)
  (the SE(2) logarithm of the displacement), then a pure heave by the buoyancy control.
"""

from __future__ import annotations

import math

import numpy as np

from ..dynamics.frames import rotation_from_euler
from ..dynamics.params import VehicleParams
from .dynamics import Actuation
from .segments import DecouplingPlan, Limits, PlanInfeasible, plan_segments
from .vector_fields import coordinate_motion, pure_motion

SURGE, SWAY, HEAVE, ROLL, PITCH, YAW = range(6)


def _rot_x(a):
    return rotation_from_euler(a, 0.0, 0.0)


def _rot_y(a):
    return rotation_from_euler(0.0, a, 0.0)


def yxy_angles(R: np.ndarray) -> tuple[float, float, float]:
    """(alpha, beta, gamma) with R = Ry(alpha) Rx(beta) Ry(gamma): body pitch, roll, pitch.

    From R[:, 1] = (sin a sin b, cos b, cos a sin b) and R[1, :] = (sin b sin g, cos b, -sin b cos g)."""
    beta = math.acos(float(np.clip(R[1, 1], -1.0, 1.0)))
    if abs(math.sin(beta)) < 1e-9:  # a rotation about y only (or a half turn about x and one about y)
        alpha = math.atan2(R[0, 2], R[0, 0]) if R[1, 1] > 0 else math.atan2(R[0, 2], -R[0, 0])
        return alpha, beta, 0.0
    return math.atan2(R[0, 1], R[2, 1]), beta, math.atan2(R[1, 0], -R[1, 2])


def _rotation_specs(R_rel: np.ndarray, label: str) -> list[tuple[str, str, np.ndarray]]:
    """Pure pitch, roll, pitch segments realizing the body-frame rotation R_rel (zero ones skipped)."""
    a, b, g = yxy_angles(R_rel)
    if not np.allclose(_rot_y(a) @ _rot_x(b) @ _rot_y(g), R_rel, atol=1e-9):
        raise AssertionError("Y-X-Y decomposition failed")  # cannot happen for a rotation matrix
    out = []
    for axis, angle in ((PITCH, a), (ROLL, b), (PITCH, g)):
        if abs(angle) > 1e-9:
            out.append((f"{label}: pure {'pitch' if axis == PITCH else 'roll'} by {math.degrees(angle):.1f} deg",
                        "pure", pure_motion(axis, angle)))
    return out


def vertical_only_specs(eta0_n, eta_f_n) -> list[tuple[str, str, np.ndarray]]:
    """Seed 002 §4.2, first example: V thrusters only, from eta0 (level) to eta_f."""
    eta0_n, eta_f_n = np.asarray(eta0_n, float), np.asarray(eta_f_n, float)
    R0 = rotation_from_euler(*eta0_n[3:])
    d_b = R0.T @ (eta_f_n[:3] - eta0_n[:3])  # displacement in the start body frame
    dist = float(np.linalg.norm(d_b))
    specs = []
    R_tilt = np.eye(3)
    if dist > 1e-9:
        # body z along d: Ry(theta) Rx(phi) e_z = (cos phi sin theta, -sin phi, cos phi cos theta)
        theta = math.atan2(d_b[0], d_b[2])
        phi = -math.asin(d_b[1] / dist)
        for axis, angle, what in ((PITCH, theta, "pitch"), (ROLL, phi, "roll")):
            if abs(angle) > 1e-9:
                specs.append((f"aim: pure {what} to {math.degrees(angle):.1f} deg", "pure", pure_motion(axis, angle)))
        R_tilt = _rot_y(theta) @ _rot_x(phi)
        specs.append((f"pure heave {dist:.3f} m", "pure", pure_motion(HEAVE, dist)))
    R_rel = R_tilt.T @ R0.T @ rotation_from_euler(*eta_f_n[3:])
    return specs + _rotation_specs(R_rel, "attitude")


def se2_log(dx_b: float, dy_b: float, dpsi: float) -> tuple[float, float, float]:
    """The body twist (u, v, r) whose integral curve over s in [0, 1] moves by (dx_b, dy_b) in the start
    body frame while turning by dpsi (planar SE(2) logarithm)."""
    if abs(dpsi) < 1e-12:
        return dx_b, dy_b, 0.0
    a, b = math.sin(dpsi) / dpsi, (1 - math.cos(dpsi)) / dpsi
    Vmat = np.array([[a, -b], [b, a]])
    u, v = np.linalg.solve(Vmat, [dx_b, dy_b])
    return float(u), float(v), dpsi


def horizontal_only_specs(eta0_n, eta_f_n, has_buoyancy: bool) -> list[tuple[str, str, np.ndarray]]:
    """Seed 002 §4.2, second example: H thrusters (and a buoyancy control for depth)."""
    eta0_n, eta_f_n = np.asarray(eta0_n, float), np.asarray(eta_f_n, float)
    if np.any(np.abs(eta_f_n[3:5]) > 1e-9) or np.any(np.abs(eta0_n[3:5]) > 1e-9):
        raise PlanInfeasible(f"the H set cannot roll or pitch (it acts on X, Y, N only): start roll/pitch "
                             f"{np.degrees(eta0_n[3:5]).round(2).tolist()} deg, final "
                             f"{np.degrees(eta_f_n[3:5]).round(2).tolist()} deg must be 0")
    psi0 = eta0_n[5]
    dpsi = math.remainder(eta_f_n[5] - psi0, 2 * math.pi)
    c, s = math.cos(psi0), math.sin(psi0)
    dx, dy = eta_f_n[0] - eta0_n[0], eta_f_n[1] - eta0_n[1]
    u, v, r = se2_log(c * dx + s * dy, -s * dx + c * dy, dpsi)
    specs = [(f"coordinate motion h1 = {u:.3f}, h2 = {v:.3f}, h6 = {math.degrees(r):.1f} deg", "coordinate",
              coordinate_motion({SURGE: u, SWAY: v, YAW: r}))]
    dz = eta_f_n[2] - eta0_n[2]
    if abs(dz) > 1e-9:
        if not has_buoyancy:
            raise PlanInfeasible(f"the H set cannot heave (it acts on X, Y, N only) and there is no buoyancy "
                                 f"control: the depth change of {dz:.3f} m cannot be planned (set buoyancy_max)")
        specs.append((f"pure heave {dz:.3f} m (buoyancy control)", "pure", pure_motion(HEAVE, dz)))
    return specs


def full_actuation_specs(eta0_n, eta_f_n) -> list[tuple[str, str, np.ndarray]]:
    """Pure motions: translations in the start body frame, then yaw, pitch, roll (ZYX, body-fixed)."""
    eta0_n, eta_f_n = np.asarray(eta0_n, float), np.asarray(eta_f_n, float)
    R0 = rotation_from_euler(*eta0_n[3:])
    d_b = R0.T @ (eta_f_n[:3] - eta0_n[:3])
    specs = [(f"pure {name} {d:.3f} m", "pure", pure_motion(axis, d))
             for axis, name, d in zip((SURGE, SWAY, HEAVE), ("surge", "sway", "heave"), d_b) if abs(d) > 1e-9]
    R_rel = R0.T @ rotation_from_euler(*eta_f_n[3:])
    phi = math.atan2(R_rel[2, 1], R_rel[2, 2])
    theta = -math.asin(float(np.clip(R_rel[2, 0], -1, 1)))
    psi = math.atan2(R_rel[1, 0], R_rel[0, 0])
    specs += [(f"pure {name} by {math.degrees(a):.1f} deg", "pure", pure_motion(axis, a))
              for axis, name, a in ((YAW, "yaw", psi), (PITCH, "pitch", theta), (ROLL, "roll", phi)) if abs(a) > 1e-9]
    return specs


STRATEGIES = {"vertical_only": ("thruster_v",), "horizontal_only": ("thruster_h",), "pure_motions": None}
"""Decoupling strategies and the thrusters (name prefixes) each may use."""


def plan_motion(strategy: str, eta0_n, eta_f_n, p: VehicleParams, actuators, *, buoyancy_max: float = 0.0,
                limits: Limits | None = None) -> DecouplingPlan:
    """Plan ``strategy`` ("vertical_only", "horizontal_only" or "pure_motions") from eta0 to eta_f, both at rest.

    ``buoyancy_max`` (N): the separate buoyancy control of the horizontal-only case (ignored otherwise)."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy '{strategy}'; expected one of {list(STRATEGIES)}")
    act = Actuation.from_actuators(actuators, STRATEGIES[strategy],
                                   buoyancy_max if strategy == "horizontal_only" else 0.0)
    if strategy == "vertical_only":
        specs = vertical_only_specs(eta0_n, eta_f_n)
    elif strategy == "horizontal_only":
        specs = horizontal_only_specs(eta0_n, eta_f_n, buoyancy_max > 0)
    else:
        specs = full_actuation_specs(eta0_n, eta_f_n)
    if limits is None:  # the H set leans on the righting moment for the roll/pitch it cannot make
        limits = Limits(max_parasitic_tilt_deg=3.0 if strategy == "horizontal_only" else 0.0)
    return plan_segments(specs, np.asarray(eta0_n, float), p, act, limits)
