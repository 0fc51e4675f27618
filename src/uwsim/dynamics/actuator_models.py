"""Actuator physics as pure functions: thruster lag, rate limit and dead band, rotor
thrust, fin lift and drag from the flow over them, and the wrench of forces at points.

The plant (:mod:`uwsim.plant.actuators`) steps them; controllers and the planner linearize
or invert them without loading MuJoCo. Body frame FRD, SI units.
"""

from __future__ import annotations

import numpy as np


def first_order_lag(x, target, dt: float, tau):
    """State of x' = (target - x) / tau after dt with target held: exact (zero-order hold).

    x(t + dt) = x + (1 - exp(-dt / tau)) (target - x). After a step command the
    state reaches 1 - 1/e = 63.2 % of the step at t = tau.
    """
    return x + (1.0 - np.exp(-dt / np.asarray(tau, dtype=float))) * (target - x)


def rate_limited(x_prev, x_new, max_rate, dt: float):
    """x_new moved back toward x_prev so that |x_new - x_prev| <= max_rate dt (max_rate may be inf)."""
    step = np.asarray(max_rate, dtype=float) * dt
    return x_prev + np.clip(x_new - x_prev, -step, step)


def dead_band(u, width):
    """A command inside the dead band (|u| < width) asks for nothing: 0; outside it, u unchanged."""
    u = np.asarray(u, dtype=float)
    return np.where(np.abs(u) < width, 0.0, u)


def rotor_thrust(omega, k):
    """Propeller thrust T = k omega |omega| (N) of rotor speed omega (rad/s).

    The quadratic thrust law of a fixed-pitch propeller at low advance speed,
    T = rho D^4 K_T |n| n with K_T constant (Fossen 2011, Ch. 12, thruster
    models), lumped into one rotor constant k (N s^2/rad^2); UUV Simulator's
    "Basic" thruster conversion (source A of ``models/lauv/README.md``).
    """
    omega = np.asarray(omega, dtype=float)
    return k * omega * np.abs(omega)


def rotor_speed_for_thrust(thrust, k):
    """Inverse of :func:`rotor_thrust`: omega = sign(T) sqrt(|T| / k) (rad/s)."""
    thrust = np.asarray(thrust, dtype=float)
    return np.sign(thrust) * np.sqrt(np.abs(thrust) / k)


def wrench_columns(r_b: np.ndarray, e_b: np.ndarray) -> np.ndarray:
    """6 x n matrix whose column j is the wrench [e_j; r_j x e_j] of a unit force along e_j at r_j.

    r_b, e_b: (n, 3) positions and unit directions, FRD, about the body origin. This is
    the thrust configuration matrix of Fossen 2011, Ch. 12 (tau = T u for forces u).
    """
    r_b = np.atleast_2d(np.asarray(r_b, dtype=float))
    e_b = np.atleast_2d(np.asarray(e_b, dtype=float))
    return np.vstack([e_b.T, cross_rows(r_b, e_b).T])


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (n, 3) arrays (written out: np.cross is slow on small arrays)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def fin_flow_velocity(nu_r_b: np.ndarray, r_fin_b: np.ndarray) -> np.ndarray:
    """Velocity of each fin relative to the water (n, 3), FRD: v_r + omega x r_fin.

    nu_r_b = [v_r, omega] is the body velocity relative to the water (the current is
    taken as uniform over the vehicle); r_fin_b (n, 3) are the fin centres.
    """
    v_r, w = nu_r_b[:3], nu_r_b[3:6]
    return v_r + np.stack([w[1] * r_fin_b[:, 2] - w[2] * r_fin_b[:, 1],
                           w[2] * r_fin_b[:, 0] - w[0] * r_fin_b[:, 2],
                           w[0] * r_fin_b[:, 1] - w[1] * r_fin_b[:, 0]], axis=1)


def fin_plane_forces(v_x, v_n, delta, lift_constant, drag_constant, stall_angle):
    """Lift plus drag of fins in their flow plane: (F_x, F_n, alpha), arrays of n.

    Quadratic lift/drag model of a control fin (UUV Simulator's ``LiftDragQuadratic``,
    source A of ``models/lauv/README.md``, with a stall limit added):

        L = 0.5 rho A C_L alpha_L V^2,   alpha_L = clip(alpha, -alpha_stall, alpha_stall),
        D = 0.5 rho A C_D alpha^2  V^2,

    with ``lift_constant = 0.5 rho A C_L`` (N s^2/m^2 per rad) and ``drag_constant =
    0.5 rho A C_D`` (per rad^2). The plane is the one normal to the hinge h (flow along
    the span makes no lift), spanned by the chord at zero angle x and n = h x x;
    (v_x, v_n) is the fin's velocity relative to the water in it, V^2 = v_x^2 + v_n^2.
    The chord at angle delta is cos(delta) x + sin(delta) n, so the angle of attack,
    from the velocity to the chord about h, is alpha = delta - atan2(v_n, v_x), folded
    into [-pi/2, pi/2] (a flat fin is symmetric fore and aft). Lift acts along
    h x v_hat = (v_x n - v_n x) / V, drag along -v_hat. Beyond the stall angle the lift
    is held at its stall value (a stall limit; the lift loss of a real stall is not
    modelled); the drag keeps growing as alpha^2.

    For a fin moving forward (v_n = 0, v_x = U > 0) the lift is lift_constant delta U^2
    along n: toward the side its leading edge is turned to.
    """
    v_x = np.asarray(v_x, dtype=float)
    v_n = np.asarray(v_n, dtype=float)
    V2 = v_x * v_x + v_n * v_n
    alpha = delta - np.arctan2(v_n, v_x)
    alpha = np.mod(alpha + 0.5 * np.pi, np.pi) - 0.5 * np.pi  # fold into [-pi/2, pi/2)
    lift = lift_constant * np.minimum(np.maximum(alpha, -stall_angle), stall_angle)
    drag = drag_constant * alpha * alpha
    V = np.sqrt(V2)  # L / V and D / V: forces (L v_x - D v_n) V etc.
    F_x = -(lift * v_n + drag * v_x) * V
    F_n = (lift * v_x - drag * v_n) * V
    return F_x, F_n, alpha


def fin_forces(v_fin_b, hinge_b, chord0_b, delta, lift_constant, drag_constant, stall_angle):
    """Lift plus drag on each fin as FRD forces (n, 3), and the angles of attack (n,).

    v_fin_b: fin velocities relative to the water (n, 3, :func:`fin_flow_velocity`);
    hinge_b, chord0_b: hinge axes and chords at zero angle (n, 3, orthonormal pairs);
    delta: fin angles (rad, right-hand about the hinge). The model is
    :func:`fin_plane_forces` in the plane normal to the hinge.
    """
    v = np.asarray(v_fin_b, dtype=float)
    c0 = np.asarray(chord0_b, dtype=float)
    n_b = cross_rows(np.asarray(hinge_b, dtype=float), c0)
    F_x, F_n, alpha = fin_plane_forces(np.sum(v * c0, axis=1), np.sum(v * n_b, axis=1), np.asarray(delta),
                                       lift_constant, drag_constant, stall_angle)
    return F_x[:, None] * c0 + F_n[:, None] * n_b, alpha


def forces_wrench(F_b: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """Body wrench [sum F; sum r x F] (FRD, about the origin) of forces F_b (n, 3) at points r_b (n, 3)."""
    return np.concatenate([F_b.sum(axis=0), cross_rows(r_b, F_b).sum(axis=0)])
