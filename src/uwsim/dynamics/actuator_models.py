"""Actuator force models, written once: thruster saturation, dead band, lag and rate limit,
rotor thrust, fin lift and drag from the flow over them, and the wrench of forces at points.

This module is the one definition of the actuators' physics, as :mod:`uwsim.dynamics.terms` is
of the water's. The model functions are written in CasADi and take numbers or CasADi
symbols alike, so that

* the plant's actuator step (:mod:`uwsim.plant.actuator_kernel`) builds CasADi Functions of
  them that are both compiled to C (the compiled loop of :mod:`uwsim.plant.native`) and
  evaluated in place on numpy buffers (:class:`uwsim.plant.actuators.ActuatorSet`, the
  Python path);
* the MPCs' :class:`uwsim.dynamics.prediction.ActuatorInput` calls :func:`fin_wrench` and
  :func:`thruster_wrench` on its symbols, with a smoothing width (:func:`fin_plane_forces`);
* the fin-force linearization of the controllers evaluates the plant's Function.

**A new actuator force term is added here, and only here**: write it below and call it
from :func:`fin_wrench` (or :func:`thrust_of_state`, :func:`thruster_wrench`, or the servo's
:func:`servo_step`); a new per-actuator coefficient is named in
:data:`uwsim.plant.actuator_kernel.THRUSTER_PARAMETERS` or ``FIN_PARAMETERS``. The C, the
Python path and the prediction model (which calls :func:`fin_wrench` and
:func:`thruster_wrench`; its inputs are thrusts) follow. (The test oracles do not: the hand-computed
forces of ``tests/actuator_reference.py`` are written apart.)

Body frame FRD, SI units, radians; wrenches ``[X, Y, Z, K, M, N]`` about the body origin.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

FAULT_TIME_TOLERANCE = 1e-12
"""A fault scheduled at time T holds from t on when t + this >= T (s): steps of dt
accumulate round-off in t."""


# ------------------------------------------------------------------ servo dynamics
def saturate(x, lo, hi):
    """x clipped into [lo, hi] (a command's range, a stall angle; NaN kept).

    Written with comparisons rather than fmin/fmax: their generated C calls libm's fmin and
    fmax, which the compiler cannot inline (about 5 ns each, most of a thruster's step).
    """
    return ca.if_else(x < lo, lo, ca.if_else(x > hi, hi, x))


def dead_band(u, width):
    """A command inside the dead band (|u| < width) asks for nothing: 0; outside it, u unchanged."""
    return ca.if_else(ca.fabs(u) < width, 0.0, u)


def lag_gain(dt: float, tau):
    """1 - exp(-dt / tau): the exact zero-order-hold step of the lag x' = (target - x) / tau.

    x(t + dt) = x + (1 - exp(-dt / tau)) (target - x) with the target held; after a step
    command the state reaches 1 - 1/e = 63.2 % of the step at t = tau. Numbers (numpy):
    the gain is a per-step constant, computed once per dt.
    """
    return 1.0 - np.exp(-dt / np.asarray(tau, dtype=float))


def servo_step(x, command, gain, max_step, lo, hi, width=0.0):
    """The state after one step: saturation and dead band of the command, the lag's step
    (gain :func:`lag_gain`), the rate limit |change| <= max_step (= rate_limit dt; inf: none),
    and the state kept within [lo, hi]."""
    target = dead_band(saturate(command, lo, hi), width)
    return saturate(x + saturate(gain * (target - x), -max_step, max_step), lo, hi)


def stuck(x, t, fault_time, fault_value):
    """A failed actuator is stuck at fault_value from fault_time on (inf: never fails)."""
    return ca.if_else(t + FAULT_TIME_TOLERANCE >= fault_time, fault_value, x)


# ------------------------------------------------------------------ thrusters
def rotor_thrust(omega, k):
    """Propeller thrust T = k omega |omega| (N) of rotor speed omega (rad/s).

    The quadratic thrust law of a fixed-pitch propeller at low advance speed,
    T = rho D^4 K_T |n| n with K_T constant (Fossen 2011, Ch. 12, thruster
    models), lumped into one rotor constant k (N s^2/rad^2); UUV Simulator's
    "Basic" thruster conversion (source A of ``models/lauv/README.md``).
    """
    return k * omega * ca.fabs(omega)


def rotor_speed_for_thrust(thrust, k):
    """Inverse of :func:`rotor_thrust`: omega = sign(T) sqrt(|T| / k) (rad/s)."""
    return ca.sign(thrust) * ca.sqrt(ca.fabs(thrust) / k)


def thrust_of_state(x, linear, k, thrust_min, thrust_max):
    """Thrust (N) of a thruster at its state x: T = clip(linear x + k x |x|, T_min, T_max).

    A thruster commanded in thrust has linear = 1, k = 0 (its state is its thrust, already
    within the range); a rotor has linear = 0 and the rotor law :func:`rotor_thrust` of its
    speed x. One expression for both (no branch: the generated C stays short).
    """
    return saturate(linear * x + rotor_thrust(x, k), thrust_min, thrust_max)


def thruster_wrench(thrust, B):
    """tau = B T: the wrench of thrusts T (N) of thrusters whose columns of B (6 x n) are
    [e; r x e] (Fossen 2011, Ch. 12, the thrust configuration matrix)."""
    return ca.mtimes(B, thrust)


# ------------------------------------------------------------------ fins
def fold_angle(a):
    """a folded into [-pi/2, pi/2) (a flat fin is symmetric fore and aft): as numpy's
    np.mod(a + pi/2, pi) - pi/2."""
    r = ca.fmod(a + 0.5 * math.pi, math.pi)
    return ca.if_else(r < 0, r + math.pi, r) - 0.5 * math.pi


def flow_angle(v_x, v_n, V, smoothing):
    """atan2(v_n, v_x) (smoothing 0); for smoothing > 0 its half-angle form
    2 atan(v_n / (V + v_x)), equal for v_x > -V and smooth through V = 0."""
    if smoothing == 0:
        return ca.atan2(v_n, v_x)
    return 2.0 * ca.atan(v_n / (V + v_x))


def fin_plane_forces(v_x, v_n, delta, lift_constant, drag_constant, stall_angle, smoothing: float = 0.0):
    """Lift plus drag of fins in their flow plane: (F_x, F_n, alpha).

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
    into [-pi/2, pi/2) (:func:`fold_angle`). Lift acts along h x v_hat = (v_x n - v_n x) / V,
    drag along -v_hat, so F_x = -(L v_n + D v_x) / V and F_n = (L v_x - D v_n) / V. Beyond the
    stall angle the lift is held at its stall value (a stall limit; the lift loss of a real
    stall is not modelled); the drag keeps growing as alpha^2.

    ``smoothing`` (m^2/s^2): 0 is the plant's exact law. The MPC's smooth variant takes
    V = sqrt(V^2 + smoothing) and the half-angle form of the flow angle (:func:`flow_angle`),
    both smooth through V = 0 (at rest: no fin force and finite derivatives); it differs
    from the exact law by about smoothing / V^2 relative.

    For a fin moving forward (v_n = 0, v_x = U > 0) the lift is lift_constant delta U^2
    along n: toward the side its leading edge is turned to.
    """
    V = ca.sqrt(v_x * v_x + v_n * v_n + smoothing)
    alpha = fold_angle(delta - flow_angle(v_x, v_n, V, smoothing))
    lift = lift_constant * saturate(alpha, -stall_angle, stall_angle)
    drag = drag_constant * alpha * alpha
    F_x = -(lift * v_n + drag * v_x) * V
    F_n = (lift * v_x - drag * v_n) * V
    return F_x, F_n, alpha


def fin_wrench(nu_r_b, delta, B_x, B_n, lift_constant, drag_constant, stall_angle, smoothing: float = 0.0):
    """(tau, alpha): the wrench (FRD, about the origin) of the fins' lift and drag at the body
    velocity through the water nu_r_b, and their angles of attack.

    B_x, B_n (6 x n): the wrench [e; r x e] of a unit force along each fin's chord x and along
    n = hinge x chord, at the fin's centre r. Their transposes give the fin's velocity in its
    flow plane, v_x = B_x^T nu_r and v_n = B_n^T nu_r (the velocity of r is v_r + omega x r,
    the current taken uniform over the vehicle); the forces are :func:`fin_plane_forces`, and
    tau = B_x F_x + B_n F_n.
    """
    F_x, F_n, alpha = fin_plane_forces(ca.mtimes(B_x.T, nu_r_b), ca.mtimes(B_n.T, nu_r_b), delta,
                                       lift_constant, drag_constant, stall_angle, smoothing)
    return ca.mtimes(B_x, F_x) + ca.mtimes(B_n, F_n), alpha


# ------------------------------------------------------------------ geometry (numbers)
def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (n, 3) arrays."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def wrench_columns(r_b: np.ndarray, e_b: np.ndarray) -> np.ndarray:
    """6 x n matrix whose column j is the wrench [e_j; r_j x e_j] of a unit force along e_j at r_j.

    r_b, e_b: (n, 3) positions and unit directions, FRD, about the body origin. This is
    the thrust configuration matrix of Fossen 2011, Ch. 12 (tau = T u for forces u).
    """
    r_b = np.asarray(r_b, dtype=float).reshape(-1, 3)
    e_b = np.asarray(e_b, dtype=float).reshape(-1, 3)
    return np.vstack([e_b.T, cross_rows(r_b, e_b).T])
