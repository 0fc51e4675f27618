"""The actuator step's arithmetic as CasADi Functions, from :mod:`uwsim.dynamics.actuator_models`.

One Function per actuator kind, with that actuator's coefficients as an input vector
(:data:`THRUSTER_PARAMETERS`, :data:`FIN_PARAMETERS`; one row per actuator in the
:class:`uwsim.plant.actuators.ActuatorSet`'s packed arrays), so one Function serves every
actuator of every vehicle. The same Functions are

* compiled to C (``uwsim_thruster_step``, ``uwsim_fin_step``; :mod:`uwsim.plant.native`),
  which ``native/actuators.c`` calls for each actuator, summing their wrenches, and
* inlined, one call per actuator, into the Functions of a whole set (:func:`set_step_function`,
  :func:`set_output_function`, and :func:`set_thrust_function` for the thrusts alone) that the
  Python path evaluates in place on numpy buffers.

For a step of dt from time t each actuator (:func:`uwsim.dynamics.actuator_models.servo_step`)
saturates its command and applies its dead band, moves toward it with the lag's exact
zero-order-hold step, is rate limited and kept within its range, and is stuck at its fault
value from the fault's time on; its wrench then comes from its new state (and, for a fin,
the body velocity through the water nu_r at t). FRD, about the body origin, SI units.
"""

from __future__ import annotations

import functools

import casadi as ca

from ..dynamics import actuator_models as am

THRUSTER_PARAMETERS = ("gain", "max_step", "command_min", "command_max", "dead_band", "linear",
                       "rotor_constant", "thrust_min", "thrust_max", "fault_time", "fault_value",
                       "B0", "B1", "B2", "B3", "B4", "B5")
"""One thruster's coefficients, in order: the lag gain 1 - exp(-dt / tau), the largest change
per step rate_limit dt (inf: none), the command range (N or rad/s), the dead band (command
units), the thrust law's linear term (1: the state is a thrust, 0: a rotor speed) and rotor
constant k (N s^2/rad^2; 0 for a thrust), the thrust range
(N), the fault time (s; inf: none) and stuck value, and its wrench column [e; r x e]."""
FIN_PARAMETERS = ("gain", "max_step", "angle_limit", "lift_constant", "drag_constant", "stall_angle",
                  "fault_time", "fault_value", "Bx0", "Bx1", "Bx2", "Bx3", "Bx4", "Bx5",
                  "Bn0", "Bn1", "Bn2", "Bn3", "Bn4", "Bn5")
"""One fin's coefficients, in order: the servo's lag gain and largest change per step, its angle
limit (rad, symmetric), 0.5 rho A C_L (per rad), 0.5 rho A C_D (per rad^2), the stall angle
(rad), the fault time and stuck angle, and the wrench columns of a unit force along the chord
(B_x) and along hinge x chord (B_n)."""

THRUSTER_B = slice(THRUSTER_PARAMETERS.index("B0"), THRUSTER_PARAMETERS.index("B5") + 1)
FIN_BX = slice(FIN_PARAMETERS.index("Bx0"), FIN_PARAMETERS.index("Bx5") + 1)
FIN_BN = slice(FIN_PARAMETERS.index("Bn0"), FIN_PARAMETERS.index("Bn5") + 1)
"""Where the wrench columns sit in a coefficient row."""


def _named(theta, names):
    return {name: theta[i] for i, name in enumerate(names)}


def thruster_output(x, theta):
    """(thrust, tau) of one thruster at state x with coefficients theta (THRUSTER_PARAMETERS)."""
    c = _named(theta, THRUSTER_PARAMETERS)
    thrust = am.thrust_of_state(x, c["linear"], c["rotor_constant"], c["thrust_min"], c["thrust_max"])
    return thrust, am.thruster_wrench(thrust, theta[THRUSTER_B])


def fin_output(delta, nu_r, theta):
    """(alpha, tau) of one fin at angle delta and body velocity through the water nu_r (FIN_PARAMETERS)."""
    c = _named(theta, FIN_PARAMETERS)
    tau, alpha = am.fin_wrench(nu_r, delta, theta[FIN_BX], theta[FIN_BN], c["lift_constant"], c["drag_constant"],
                               c["stall_angle"])
    return alpha, tau


def thruster_next(command, x, t, theta):
    """One thruster's state after the step from t (THRUSTER_PARAMETERS)."""
    c = _named(theta, THRUSTER_PARAMETERS)
    x_next = am.servo_step(x, command, c["gain"], c["max_step"], c["command_min"], c["command_max"],
                           c["dead_band"])
    return am.stuck(x_next, t, c["fault_time"], c["fault_value"])


def fin_next(command, delta, t, theta):
    """One fin's angle after the step from t (FIN_PARAMETERS)."""
    c = _named(theta, FIN_PARAMETERS)
    lim = c["angle_limit"]
    delta_next = am.servo_step(delta, command, c["gain"], c["max_step"], -lim, lim)
    return am.stuck(delta_next, t, c["fault_time"], c["fault_value"])


@functools.cache
def thruster_step_function() -> ca.Function:
    """(command, x, t, theta, tau) -> (x_next, tau_next): one thruster over a step; tau_next is tau
    (the wrench of the actuators before it in the set) plus its wrench after the step."""
    command, x, t, tau = ca.SX.sym("command"), ca.SX.sym("x"), ca.SX.sym("t"), ca.SX.sym("tau", 6)
    theta = ca.SX.sym("theta", len(THRUSTER_PARAMETERS))
    x_next = thruster_next(command, x, t, theta)
    _, tau_j = thruster_output(x_next, theta)
    return ca.Function("uwsim_thruster_step", [command, x, t, theta, tau], [x_next, ca.densify(tau + tau_j)],
                       ["command", "x", "t", "theta", "tau"], ["x_next", "tau_next"])


@functools.cache
def fin_step_function() -> ca.Function:
    """(command, delta, t, nu_r, theta, tau) -> (delta_next, alpha, tau_next): one fin over a step
    (tau_next as in :func:`thruster_step_function`)."""
    command, delta, t, nu_r = ca.SX.sym("command"), ca.SX.sym("delta"), ca.SX.sym("t"), ca.SX.sym("nu_r", 6)
    theta, tau = ca.SX.sym("theta", len(FIN_PARAMETERS)), ca.SX.sym("tau", 6)
    delta_next = fin_next(command, delta, t, theta)
    alpha, tau_j = fin_output(delta_next, nu_r, theta)
    return ca.Function("uwsim_fin_step", [command, delta, t, nu_r, theta, tau],
                       [delta_next, alpha, ca.densify(tau + tau_j)],
                       ["command", "delta", "t", "nu_r", "theta", "tau"], ["delta_next", "alpha", "tau_next"])


def _set_symbols(n_thrusters: int, n_fins: int):
    return (ca.SX.sym("x", n_thrusters), ca.SX.sym("delta", n_fins), ca.SX.sym("nu_r", 6),
            ca.SX.sym("theta_t", len(THRUSTER_PARAMETERS), n_thrusters),
            ca.SX.sym("theta_f", len(FIN_PARAMETERS), n_fins))


@functools.cache
def set_step_function(n_thrusters: int, n_fins: int) -> ca.Function:
    """(command, x, delta, t, nu_r, theta_t, theta_f) -> (x_next, delta_next, alpha, tau): a whole
    set over a step, each actuator through :func:`thruster_step_function` or
    :func:`fin_step_function` (theta_t, theta_f: one column of coefficients per actuator)."""
    x, delta, nu_r, theta_t, theta_f = _set_symbols(n_thrusters, n_fins)
    command, t = ca.SX.sym("command", n_thrusters + n_fins), ca.SX.sym("t")
    x_next, delta_next, alpha, tau = [], [], [], ca.SX.zeros(6)
    for j in range(n_thrusters):
        x_j, tau = thruster_step_function()(command[j], x[j], t, theta_t[:, j], tau)
        x_next.append(x_j)
    for j in range(n_fins):
        d_j, a_j, tau = fin_step_function()(command[n_thrusters + j], delta[j], t, nu_r, theta_f[:, j], tau)
        delta_next.append(d_j)
        alpha.append(a_j)
    return ca.Function("actuator_set_step", [command, x, delta, t, nu_r, theta_t, theta_f],
                       [ca.densify(ca.vertcat(*x_next)), ca.densify(ca.vertcat(*delta_next)),
                        ca.densify(ca.vertcat(*alpha)), ca.densify(tau)],
                       ["command", "x", "delta", "t", "nu_r", "theta_t", "theta_f"],
                       ["x_next", "delta_next", "alpha", "tau"])


@functools.cache
def set_output_function(n_thrusters: int, n_fins: int) -> ca.Function:
    """(x, delta, nu_r, theta_t, theta_f) -> (thrust, alpha, tau): a set's thrusts, angles of
    attack and wrench at given states (no step)."""
    x, delta, nu_r, theta_t, theta_f = _set_symbols(n_thrusters, n_fins)
    thrust, alpha, tau = [], [], ca.SX.zeros(6)
    for j in range(n_thrusters):
        T_j, tau_j = thruster_output(x[j], theta_t[:, j])
        thrust.append(T_j)
        tau = tau + tau_j
    for j in range(n_fins):
        a_j, tau_j = fin_output(delta[j], nu_r, theta_f[:, j])
        alpha.append(a_j)
        tau = tau + tau_j
    return ca.Function("actuator_set_output", [x, delta, nu_r, theta_t, theta_f],
                       [ca.densify(ca.vertcat(*thrust)), ca.densify(ca.vertcat(*alpha)), ca.densify(tau)],
                       ["x", "delta", "nu_r", "theta_t", "theta_f"], ["thrust", "alpha", "tau"])


@functools.cache
def set_thrust_function(n_thrusters: int) -> ca.Function:
    """(x, theta_t) -> thrust: a set's thrusts (N) at given states, the first output of
    :func:`set_output_function` alone (no fin flow, so it needs no nu_r)."""
    x, _, _, theta_t, _ = _set_symbols(n_thrusters, 0)
    thrust = [thruster_output(x[j], theta_t[:, j])[0] for j in range(n_thrusters)]
    return ca.Function("actuator_set_thrust", [x, theta_t], [ca.densify(ca.vertcat(*thrust))],
                       ["x", "theta_t"], ["thrust"])


def functions() -> list[ca.Function]:
    """The per-actuator Functions compiled to C for :mod:`uwsim.plant.native`."""
    return [thruster_step_function(), fin_step_function()]
