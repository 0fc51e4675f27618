"""The wrench of a vehicle's actuators linearized about a trim, through the plant's own
actuator model: the allocator that turns a desired body wrench into commands
(:class:`uwsim.plant.allocation.ActuatorAllocator`) and the fins' lift and drag from the flow
over them (:func:`uwsim.dynamics.actuator_models.fin_wrench`).

About a trim (nu_r0, tau0) the actuators' wrench is

    tau_act(nu_r, tau_d) ~ tau_act0 + J_nu (nu_r - nu_r0) + J_tau (tau_d - tau0),

J_nu = d tau_act / d nu_r at the trim commands (the fins' lift from the angle of attack that
sway and yaw rate make: alpha = delta - atan2(v_n, v_x), a force even at zero fin angle),
J_tau = d tau_act / d tau_d at the trim flow (what the allocation of a desired wrench
delivers). Both by central differences of the nonlinear model; the actuators' lags are
not in it (a static map: the states at their commands).
"""

from __future__ import annotations

import numpy as np


def actuator_wrench(actuators, commands: np.ndarray, nu_r_b: np.ndarray) -> np.ndarray:
    """Body wrench (FRD, about the origin) of actuators held at ``commands`` (their outputs at
    the commands: thrust from rotor speed, fin angles) at relative velocity nu_r_b: the plant's
    own model (:meth:`uwsim.plant.actuators.ActuatorSet.outputs_at`)."""
    nt = actuators.n_thrusters
    commands = np.asarray(commands, float)
    return actuators.outputs_at(commands[:nt], commands[nt:], np.asarray(nu_r_b, float))[2]


def actuator_jacobians(actuators, allocator, nu_r0: np.ndarray, tau0: np.ndarray,
                       h_nu: float = 1e-4, h_tau: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """(J_nu, J_tau), each 6 x 6, of the actuators' wrench about the trim (module docstring).

    allocator: an ``ActuatorAllocator`` on these actuators (its ``allocate(tau, nu_r)``);
    h_nu (m/s, rad/s), h_tau (N, N m): central-difference steps, small against the fins'
    stall (alpha ~ h_nu / U) and the allocator's bounds.
    """
    nu_r0, tau0 = np.asarray(nu_r0, float), np.asarray(tau0, float)
    u0 = allocator.allocate(tau0, nu_r0).commands
    J_nu, J_tau = np.zeros((6, 6)), np.zeros((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h_nu
        J_nu[:, j] = (actuator_wrench(actuators, u0, nu_r0 + e) - actuator_wrench(actuators, u0, nu_r0 - e)) / (2 * h_nu)
        e[j] = h_tau
        up = allocator.allocate(tau0 + e, nu_r0).commands
        um = allocator.allocate(tau0 - e, nu_r0).commands
        J_tau[:, j] = (actuator_wrench(actuators, up, nu_r0) - actuator_wrench(actuators, um, nu_r0)) / (2 * h_tau)
    return J_nu, J_tau
