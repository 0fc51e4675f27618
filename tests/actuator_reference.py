"""Hand-written numpy actuator models: the tests' oracle, kept apart from the one definition
(uwsim.dynamics.actuator_models, CasADi) so that checks against it stay independent.

The fin law is written here in vector form, not through the definition's flow-plane
decomposition: with v the fin's velocity relative to the water, v_p = v - (v . h) h its part
in the plane normal to the hinge h, V = |v_p| and alpha = delta - atan2(v_p . n, v_p . c)
folded into [-pi/2, pi/2) (c the chord at zero angle, n = h x c),

    F = k_L clip(alpha, +-stall) V (h x v_p) - k_D alpha^2 V v_p,

lift normal to the flow, drag against it (UUV Simulator's LiftDragQuadratic with a stall
limit; source A of models/lauv/README.md).
"""

from __future__ import annotations

import numpy as np


def first_order_lag(x, target, dt, tau):
    """x' = (target - x) / tau solved over dt with the target held."""
    return target + (x - target) * np.exp(-dt / np.asarray(tau, float))


def rate_limited(x_prev, x_new, max_rate, dt):
    """x_new moved back toward x_prev so that |x_new - x_prev| <= max_rate dt."""
    step = np.asarray(max_rate, float) * dt
    return x_prev + np.clip(x_new - x_prev, -step, step)


def dead_band(u, width):
    """0 where |u| < width, else u."""
    u = np.asarray(u, float)
    return np.where(np.abs(u) < width, 0.0, u)


def fin_flow_velocity(nu_r_b, r_fin_b):
    """(n, 3): v_r + omega x r at each fin centre."""
    nu_r_b = np.asarray(nu_r_b, float)
    return nu_r_b[:3] + np.cross(nu_r_b[3:6], np.atleast_2d(r_fin_b))


def fin_forces(v_fin_b, hinge_b, chord0_b, delta, lift_constant, drag_constant, stall_angle):
    """(F (n, 3), alpha (n,)) of fins in vector form (module docstring)."""
    v = np.atleast_2d(np.asarray(v_fin_b, float))
    h = np.atleast_2d(np.asarray(hinge_b, float))
    c = np.atleast_2d(np.asarray(chord0_b, float))
    v_p = v - np.sum(v * h, axis=1, keepdims=True) * h
    V = np.linalg.norm(v_p, axis=1)
    n = np.cross(h, c)
    alpha = np.asarray(delta, float) - np.arctan2(np.sum(v_p * n, axis=1), np.sum(v_p * c, axis=1))
    alpha = (alpha + 0.5 * np.pi) % np.pi - 0.5 * np.pi
    lift = np.asarray(lift_constant, float) * np.clip(alpha, -np.asarray(stall_angle), np.asarray(stall_angle))
    drag = np.asarray(drag_constant, float) * alpha ** 2
    F = (lift * V)[:, None] * np.cross(h, v_p) - (drag * V)[:, None] * v_p
    return F, alpha


def forces_wrench(F_b, r_b):
    """[sum F; sum r x F] of forces F_b (n, 3) at points r_b (n, 3)."""
    F_b, r_b = np.atleast_2d(F_b), np.atleast_2d(r_b)
    return np.concatenate([F_b.sum(axis=0), np.cross(r_b, F_b).sum(axis=0)])
