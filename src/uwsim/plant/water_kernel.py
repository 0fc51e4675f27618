"""The water callback's arithmetic in MuJoCo's coordinates, as CasADi Functions.

Built from the force terms of :mod:`uwsim.dynamics.terms` (the one definition) with the
vehicle's parameters as an input vector (:func:`uwsim.dynamics.terms.pack_parameters`), so one
Function serves every vehicle and every parameter change. The same Function is

* compiled to C for the compiled callback (:func:`functions`, generated and built by
  :mod:`uwsim.plant.native`), and
* evaluated in place on numpy buffers for the Python callback (:mod:`uwsim.plant.water`).

Inputs of :func:`water_function` (MuJoCo's free joint and body; world NWU, body FLU):

    qvel (6)     [v_world, omega_body] of the free joint,
    xmat (9)     R_mj, row-major (MjData.xmat of the body),
    v_c_n (3)    the water velocity at the body origin (m/s, NED),
    a_c_n (3)    its material acceleration (m/s^2, NED; ignored by the still variant),
    tau_cmd (6)  the commanded wrench (FRD, about the origin),
    theta        the packed water parameters,

outputs ``qfrc`` (6), to add to the joint's ``qfrc_passive``, and ``K`` (21), the lower
triangle (row by row) of T^T M_A T to add to the joint's 6x6 block of ``d.M`` before
``mj_factorM``. With T = blockdiag(R_mj^T, I) the map from qvel to the body velocity
(FLU), nu = S6 T qvel, and

    tau     = tau_hyd(nu_r) + M_A[:, :3] (omega_b x v_b) + tau_cmd        (FRD)
    qfrc    = T^T S6 tau                    (power preserving: tau . nu = qfrc . qvel)
    K       = T^T (S6 M_A S6) T,

where ``M_A [omega x v, 0]`` is what writing M_A nu' in the joint's coordinates leaves
on the right (nu' = S6 (T qacc + [-omega x v, 0])). MuJoCo then integrates
(M_RB + M_A) nu' exactly (see the README, "How the water enters MuJoCo").
"""

from __future__ import annotations

import functools

import casadi as ca

from ..dynamics import terms
from ..dynamics.currents import gauss_markov_function, gauss_markov_segment_function

S3 = ca.DM([1.0, -1.0, -1.0])
S6 = ca.vertcat(S3, S3)

INPUTS = ("qvel", "xmat", "v_c_n", "a_c_n", "tau_cmd", "theta")
OUTPUTS = ("qfrc", "K")


def _body_velocity(qvel, R_mj):
    """(v_b, omega_b) in FRD from a free joint's qvel: nu = S6 T qvel."""
    return S3 * ca.mtimes(R_mj.T, qvel[0:3]), S3 * qvel[3:6]


def _rotation(xmat):
    """(R_mj, R_nb) from MuJoCo's row-major xmat: R_nb = S R_mj S (FRD in NED)."""
    R_mj = ca.reshape(xmat, 3, 3).T
    return R_mj, ca.diag(S3) @ R_mj @ ca.diag(S3)


@functools.cache
def water_function(accelerating: bool = True) -> ca.Function:
    """The water callback's (qfrc, K) (module docstring). ``accelerating=False``: a steady
    uniform current, a_c_n = 0 substituted (the Froude-Krylov terms drop out of the code)."""
    qvel, xmat = ca.SX.sym("qvel", 6), ca.SX.sym("xmat", 9)
    v_c_n, a_c_in, tau_cmd = ca.SX.sym("v_c_n", 3), ca.SX.sym("a_c_n", 3), ca.SX.sym("tau_cmd", 6)
    theta, p = terms.symbolic_parameters()
    a_c_n = a_c_in if accelerating else ca.DM.zeros(3)
    R_mj, R_nb = _rotation(xmat)
    v_b, omega_b = _body_velocity(qvel, R_mj)
    v_c_b, a_c_b = ca.mtimes(R_nb.T, v_c_n), ca.mtimes(R_nb.T, a_c_n)
    nu_r = terms.relative_velocity(ca.vertcat(v_b, omega_b), v_c_b)
    nu_c_dot = terms.current_rate_body(a_c_b, v_c_b, omega_b)
    down_b = R_nb[2, :].T
    tau = (terms.hydrodynamic_wrench(p, nu_r, down_b, a_c_b, nu_c_dot)
           + ca.mtimes(p.M_A[:, 0:3], terms.cross(omega_b, v_b)) + tau_cmd)
    tau_flu = S6 * tau
    qfrc = ca.vertcat(ca.mtimes(R_mj, tau_flu[0:3]), tau_flu[3:6])
    T = ca.diagcat(R_mj.T, ca.DM.eye(3))
    K = T.T @ (ca.diag(S6) @ p.M_A @ ca.diag(S6)) @ T
    K_lower = ca.vertcat(*[K[i, j] for i in range(6) for j in range(i + 1)])
    name = "uwsim_water_accelerating" if accelerating else "uwsim_water_still"
    return ca.Function(name, [qvel, xmat, v_c_n, a_c_in, tau_cmd, theta],
                       [ca.densify(qfrc), ca.densify(K_lower)], list(INPUTS), list(OUTPUTS))


@functools.cache
def relative_velocity_function() -> ca.Function:
    """nu_r (FRD) from (qvel, xmat, v_c_n): the body velocity through the water now."""
    qvel, xmat, v_c_n = ca.SX.sym("qvel", 6), ca.SX.sym("xmat", 9), ca.SX.sym("v_c_n", 3)
    R_mj, R_nb = _rotation(xmat)
    v_b, omega_b = _body_velocity(qvel, R_mj)
    nu_r = terms.relative_velocity(ca.vertcat(v_b, omega_b), ca.mtimes(R_nb.T, v_c_n))
    return ca.Function("uwsim_relative_velocity", [qvel, xmat, v_c_n], [ca.densify(nu_r)],
                       ["qvel", "xmat", "v_c_n"], ["nu_r"])


def functions() -> list[ca.Function]:
    """The callback's Functions compiled to C for :mod:`uwsim.plant.native`: ``uwsim_water_still``,
    ``uwsim_water_accelerating``, ``uwsim_gauss_markov`` and ``uwsim_gauss_markov_segment``
    (:mod:`uwsim.dynamics.currents`) and ``uwsim_relative_velocity`` (the actuators' flow)."""
    return [water_function(False), water_function(True), gauss_markov_function(), gauss_markov_segment_function(),
            relative_velocity_function()]
