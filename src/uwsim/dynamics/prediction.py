"""The MPCs' prediction model: Fossen's 6DOF equations in CasADi.

Built from the same :class:`uwsim.dynamics.params.VehicleParams` as the plant and from the
same force terms (:mod:`uwsim.dynamics.terms`, the one definition the plant's water callback
is generated from), the equations of :func:`uwsim.dynamics.fossen.body_state_derivative`
(Fossen 2011, eq. 10.2, with the fluid-acceleration force of seed 000, eqs. 5-7):

    (M_RB + M_A) nu' = tau(u, nu_r) + d_b - C_RB(nu) nu - C_A(nu_r) nu_r
                       - D_l nu_r - D_q (|nu_r| o nu_r) + W and B at CG and CB
                       + rho V a_c at the CB + M_A nu_c',

    eta' = J(eta) nu = [R_nb(Theta) nu_1, T_Theta(Theta) nu_2]      (Fossen 2011, eq. 2.40)

State ``x = [eta (6, NED, ZYX Euler), nu (6, FRD)]`` (12). Euler kinematics are
singular at theta = +-90 deg: bound pitch in every MPC that uses this model.

Actuator dynamics (``input_lag``): inputs with a time constant T_i > 0 are
first-order lags, a_i' = (u_i - a_i) / T_i, whose outputs a_i join the state,
``x = [eta, nu, a]`` (12 + n_lag); the wrench comes from the outputs, and the
inputs u are the commands (e.g. the LAUV's fin servos, T = 0.2 s).

Parameters ``p = [v_c_n (3), a_c_n (3), d_b (6)]`` (12): the water velocity and
its material acceleration in NED, taken constant over the horizon (the
current estimate of the MPCs), and an additive body-wrench disturbance (for
offset-free control). ``nu_r = nu - [R_nb^T v_c_n, 0]`` and
``nu_c' = [R_nb^T a_c_n - omega x v_c_b, 0]`` (Fossen 2011, eq. 10.8).

Inputs go through an :class:`InputMap` ``u -> tau(u, nu_r)`` (the hook for
actuator models): :class:`BodyWrenchInput` (``tau = u``, 6 inputs) and
:class:`LinearThrustInput` (``tau = B u``, e.g. ODIN's eight thrusters with an
allocation matrix computed from the model's thruster sites) and
:class:`ActuatorInput` (a vehicle's real actuators from its
:class:`uwsim.plant.actuators.ActuatorSet`: thrusts in N and fin angles in rad, the fin
forces depending on ``nu_r``; e.g. the LAUV's propeller and four fins).

Provided: the continuous dynamics ``f(x, u, p)``, RK4 discretization (with a
step length input for free-final-time problems), CasADi Jacobians, and the
exact zero-order-hold discretization of a linearization (:func:`discretize_zoh`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from . import frames, terms
from .actuator_models import fin_wrench, thruster_wrench
from .params import VehicleParams

NX = 12
"""State size: eta (6) and nu (6)."""
NP = 12
"""Model parameter size: v_c_n (3), a_c_n (3), d_b (6)."""
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
"""Names of the state entries, in order (Fossen's symbols)."""

P_CURRENT = slice(0, 3)
P_CURRENT_ACCEL = slice(3, 6)
P_WRENCH = slice(6, 12)


def model_parameters(v_c_n=(0.0, 0.0, 0.0), a_c_n=(0.0, 0.0, 0.0), d_b=(0.0,) * 6) -> np.ndarray:
    """The parameter vector p = [v_c_n, a_c_n, d_b] of :class:`PredictionModel`."""
    return np.concatenate([np.asarray(v_c_n, float), np.asarray(a_c_n, float), np.asarray(d_b, float)])


# ---------------------------------------------------------------- input maps
class InputMap:
    """``u -> tau_b(u, nu_r)``: how the MPC's inputs make a body wrench (FRD, about the origin).

    Subclasses give ``n_u``, ``names``, :meth:`wrench` (symbolic, CasADi SX) and
    :meth:`steady_input_sym`, which inverts the map for a wanted wrench (least squares;
    symbolic in CasADi MX, which has pivoting linear solvers); :meth:`steady_input` is
    its numerical value.
    """

    n_u: int = 6
    names: tuple[str, ...] = ()
    uses_flow: bool = True
    """Whether the wrench depends on nu_r (False: callers may pass None for it)."""

    def wrench(self, u, nu_r):
        raise NotImplementedError

    def wrench_numpy(self, u, nu_r) -> np.ndarray:
        raise NotImplementedError

    def steady_input_sym(self, tau_b, nu_r):
        raise NotImplementedError

    def steady_input(self, tau_b: np.ndarray, nu_r: np.ndarray) -> np.ndarray:
        if getattr(self, "_steady_fn", None) is None:
            t, n = ca.MX.sym("tau_b", 6), ca.MX.sym("nu_r", 6)
            self._steady_fn = ca.Function("steady_input", [t, n], [self.steady_input_sym(t, n)])
        return np.asarray(self._steady_fn(np.asarray(tau_b, float), np.asarray(nu_r, float))).ravel()


class BodyWrenchInput(InputMap):
    """The body wrench itself is the input: tau = u (6)."""

    n_u = 6
    names = ("X", "Y", "Z", "K", "M", "N")
    uses_flow = False

    def wrench(self, u, nu_r):
        return u

    def wrench_numpy(self, u, nu_r):
        return np.asarray(u, float)

    def steady_input_sym(self, tau_b, nu_r):
        return tau_b

    def steady_input(self, tau_b, nu_r):
        return np.asarray(tau_b, float).copy()


class LinearThrustInput(InputMap):
    """Thrusters with fixed directions: tau = B u, B the 6 x n allocation matrix (N -> N, N m)."""

    uses_flow = False

    def __init__(self, B, names=None):
        B = np.array(B, dtype=float)
        if B.ndim != 2 or B.shape[0] != 6:
            raise ValueError(f"allocation matrix must be 6 x n, found shape {B.shape}")
        self.B = B
        self.n_u = B.shape[1]
        self.names = tuple(names) if names is not None else tuple(f"thruster_{i}" for i in range(self.n_u))
        self._pinv = np.linalg.pinv(B)

    def wrench(self, u, nu_r):
        return ca.DM(self.B) @ u

    def wrench_numpy(self, u, nu_r):
        return self.B @ np.asarray(u, float)

    def steady_input_sym(self, tau_b, nu_r):
        """The least-norm thrusts giving tau_b (exact when tau_b is in the range of B)."""
        return ca.DM(self._pinv) @ tau_b

    def steady_input(self, tau_b, nu_r):
        return self._pinv @ np.asarray(tau_b, float)


class ActuatorInput(InputMap):
    """A vehicle's own actuators: u = [thrust of each thruster (N), angle of each fin (rad)].

    Built from an :class:`uwsim.plant.actuators.ActuatorSet` (order: its :attr:`names`, thrusters
    then fins). The wrench is the plant's own definition,
    :func:`uwsim.dynamics.actuator_models.thruster_wrench` of the thrusts plus
    :func:`uwsim.dynamics.actuator_models.fin_wrench` of the fin angles (lift and drag from the
    flow over each fin), with two of its parameters set so that the map is smooth for the NLP
    solvers:

    * no stall clip of the lift (stall angle inf): the MPC bounds each fin angle by
      min(angle_limit, stall_angle), so for forward flow within a few degrees of the chord
      the angle of attack stays in the linear lift region where the plant's clip is inactive;
    * smoothing :attr:`EPS` = 1e-12 m^2/s^2 (:func:`uwsim.dynamics.actuator_models.fin_plane_forces`):
      V = sqrt(V^2 + eps) and the half-angle form of atan2, both smooth through V = 0 (at
      rest: no fin force and finite derivatives). The difference from the plant is below
      1e-11 N for V of order 1 m/s. (For reverse flow over a fin the angle of attack folds as
      in the plant: a jump at |alpha| = pi/2 that forward motion never reaches.)

    Thrusts are the inputs whatever a thruster's command type; a "rotor" thruster
    (T = k w|w|) is commanded through :meth:`commands` (Thruster.command_for_thrust).
    """

    EPS = 1e-12
    """V^2 smoothing of the fin model (m^2/s^2)."""

    def __init__(self, actuators):
        self.actuators = actuators
        self.n_thrusters = actuators.n_thrusters
        self.n_fins = actuators.n_fins
        self.n_u = self.n_thrusters + self.n_fins
        if self.n_u == 0:
            raise ValueError(f"no actuators in {actuators.source}")
        self.names = tuple(actuators.names)
        th, fi = actuators.thrusters, actuators.fins
        self.B_thrusters = actuators.B_thrusters
        # wrench of a unit force along the chord (along hinge x chord) at each fin
        self.Bx, self.Bn = actuators.B_fin_chord, actuators.B_fin_normal
        self.k_lift = np.array([f.lift_constant for f in fi])
        self.k_drag = np.array([f.drag_constant for f in fi])
        self.u_min = np.array([t.thrust_min for t in th] + [-min(f.angle_limit, f.stall_angle) for f in fi])
        """Input bounds: thrust limits (N), fin angles within min(angle_limit, stall_angle) (rad)."""
        self.u_max = np.array([t.thrust_max for t in th] + [min(f.angle_limit, f.stall_angle) for f in fi])
        self.rate_max = np.array([t.rate_limit if t.type == "thrust" else math.inf for t in th]
                                 + [f.rate_limit for f in fi])
        """Rate limits (N/s, rad/s; inf where none). A rotor's rate limit is on its speed, not
        its thrust, so it is not carried over (inf)."""
        w = np.asarray(actuators.allocation.weights, float)
        self._weights = w
        uu, nr = ca.SX.sym("u", self.n_u), ca.SX.sym("nu_r", 6)
        tau = self.wrench(uu, nr)
        self._fn = ca.Function("actuator_wrench", [uu, nr], [tau, ca.jacobian(tau, uu)])

    def wrench(self, u, nu_r):
        nt = self.n_thrusters
        tau = thruster_wrench(u[:nt], ca.DM(self.B_thrusters)) if nt else ca.DM.zeros(6)
        if self.n_fins:
            tau_fins, _ = fin_wrench(nu_r, u[nt:], ca.DM(self.Bx), ca.DM(self.Bn), ca.DM(self.k_lift),
                                     ca.DM(self.k_drag), math.inf, smoothing=self.EPS)
            tau = tau + tau_fins
        return tau

    def wrench_numpy(self, u, nu_r):
        return self._fn(np.asarray(u, float), np.asarray(nu_r, float))[0].full().ravel()

    STEADY_ITERATIONS = 2
    """Thrust corrections in :meth:`steady_input_sym`."""
    RIDGE = 1e-4
    """Ridge of the least squares in :meth:`steady_input_sym` (per N or rad of input): small
    against the wrench columns (1 N per N of thrust, ~10 N m per rad of fin at 1.5 m/s), large
    enough that the normal equations stay well conditioned (condition number ~1e10)."""

    def steady_input_sym(self, tau_b, nu_r):
        """Inputs giving tau_b at nu_r as nearly as the actuators can, in the allocation's
        weighted least squares (actuators.toml ``[allocation] weights``: the LAUV meets X, K,
        M, N), within the input bounds.

        One least-squares solve on the map linearized at u = 0 (thrust columns and the fins'
        lift slopes at this flow; a small ridge keeps it defined at rest and where the
        weighted map has a null space), clipped to the
        bounds; then the thrusts alone (the wrench is linear in them) are corrected for what
        the full map gives, the fin drag included. (Full Gauss-Newton steps on all inputs
        oscillate: the drag's curvature is large against the lift's slope at the fin limits.)
        """
        n, nt = self.n_u, self.n_thrusters
        W = ca.DM(np.sqrt(self._weights))
        tau0, J = self._fn(ca.DM.zeros(n), nu_r)
        A = ca.vertcat(ca.diag(W) @ J, self.RIDGE * ca.DM.eye(n))
        b = ca.vertcat(W * (tau_b - tau0), ca.DM.zeros(n))
        u = ca.solve(A.T @ A, A.T @ b, "qr")  # the normal equations: A has full column rank (ridge)
        u = ca.fmin(ca.fmax(u, ca.DM(self.u_min)), ca.DM(self.u_max))
        if nt:
            correction = ca.DM(np.linalg.pinv(np.sqrt(self._weights)[:, None] * self.B_thrusters))
            lo, hi = ca.DM(self.u_min[:nt]), ca.DM(self.u_max[:nt])
            for _ in range(self.STEADY_ITERATIONS):
                du = correction @ (W * (tau_b - self._fn(u, nu_r)[0]))
                u = ca.vertcat(ca.fmin(ca.fmax(u[:nt] + du, lo), hi), u[nt:])
        return u

    def commands(self, u) -> np.ndarray:
        """Actuator commands (ActuatorSet order and units) for inputs u: a rotor's speed for its
        thrust (Thruster.command_for_thrust), a thrust thruster's thrust, the fin angles."""
        u = np.asarray(u, float)
        out = u.copy()
        for i, t in enumerate(self.actuators.thrusters):
            out[i] = t.command_for_thrust(u[i])
        return out


# ------------------------------------------------------- symbolic dynamics
def rotation_sym(phi, theta, psi):
    """R_nb(Theta) for ZYX Euler angles (Fossen 2011, eq. 2.18), CasADi."""
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, st = ca.cos(theta), ca.sin(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st),
        ca.horzcat(sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf),
        ca.horzcat(-st, ct * sf, ct * cf),
    )


def euler_rate_sym(phi, theta):
    """T_Theta (Fossen 2011, eq. 2.41), CasADi; singular at theta = +-pi/2."""
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, tt = ca.cos(theta), ca.tan(theta)
    return ca.vertcat(ca.horzcat(1, sf * tt, cf * tt), ca.horzcat(0, cf, -sf), ca.horzcat(0, sf / ct, cf / ct))


def rk4_step(f, x, u, p, h, steps: int = 1):
    """``steps`` classical RK4 steps of length h / steps for x' = f(x, u, p), u held (zero-order hold)."""
    dt = h / steps
    for _ in range(steps):
        k1 = f(x, u, p)
        k2 = f(x + 0.5 * dt * k1, u, p)
        k3 = f(x + 0.5 * dt * k2, u, p)
        k4 = f(x + dt * k3, u, p)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def discretize_zoh(A: np.ndarray, B: np.ndarray, c: np.ndarray | None, dt: float):
    """Exact zero-order-hold discretization of x' = A x + B u + c over dt.

    exp(dt [[A, B, c], [0, 0, 0], [0, 0, 0]]) = [[Ad, Bd, cd], [0, I, 0], [0, 0, 1]]
    (Van Loan's augmented matrix): Ad = e^{A dt}, Bd = int_0^dt e^{A s} ds B, cd likewise
    with c. Returns (Ad, Bd, cd).
    """
    nx, nu = B.shape
    if c is None:
        c = np.zeros(nx)
    n = nx + nu + 1
    Maug = np.zeros((n, n))
    Maug[:nx, :nx] = A
    Maug[:nx, nx:nx + nu] = B
    Maug[:nx, -1] = c
    E = scipy.linalg.expm(Maug * dt)
    return E[:nx, :nx], E[:nx, nx:nx + nu], E[:nx, -1]


ZOH_SQUARINGS = 5
"""Squarings in :func:`discretize_zoh_sym`: its Taylor series is exact to rounding for
|A dt|_1 <= 2^(ZOH_SQUARINGS - 1) (16; the LAUV's |A dt|_1 is 1-4 at dt = 0.1 s)."""
ZOH_ORDER = 15
"""Taylor order in :func:`discretize_zoh_sym`: truncation below 1e-18 relative for |X|_1 <= 1/2."""


def discretize_zoh_sym(A, B, c, dt: float, squarings: int = ZOH_SQUARINGS):
    """:func:`discretize_zoh` in CasADi (for code generation): (Ad, Bd, cd, |A dt|_1).

    Scaling and squaring on the state block alone: with X = A h, h = dt / 2^s, Taylor
    series give E = e^X = I + X G and G = sum_{k <= 15} X^k / (k + 1)! (Paterson-Stockmeyer
    in X^4: six matrix products), so that Gamma(h) = int_0^h e^{A t} dt = h G; then s times
    E(2h) = E(h)^2 and Gamma(2h) = (I + E(h)) Gamma(h). Ad = E(dt), Bd = Gamma(dt) B,
    cd = Gamma(dt) c. Accurate to rounding while |A dt|_1 <= 2^(s - 1) (the last output,
    for the caller to check).
    """
    eye = ca.DM.eye(A.shape[0])
    h = float(dt) / 2**squarings
    X = A * h
    powers = [eye, X, X @ X]
    powers.append(powers[2] @ X)
    X4 = powers[2] @ powers[2]
    coefficient = [1.0 / math.factorial(k + 1) for k in range(ZOH_ORDER + 1)]
    G = 0
    for block in range((ZOH_ORDER + 1) // 4 - 1, -1, -1):  # G = B_0 + X^4 (B_1 + X^4 (B_2 + X^4 B_3))
        B_i = sum(coefficient[4 * block + j] * powers[j] for j in range(4))
        G = B_i if block == (ZOH_ORDER + 1) // 4 - 1 else B_i + X4 @ G
    E, Gamma = eye + X @ G, G * h
    for _ in range(squarings):
        E, Gamma = E @ E, (eye + E) @ Gamma
    norm = ca.mmax(ca.sum1(ca.fabs(A))) * float(dt)
    return E, Gamma @ B, Gamma @ c, norm


@dataclass(frozen=True)
class Linearization:
    """x' ~ A x + B u + c about (x0, u0): A = df/dx, B = df/du, c = f(x0, u0) - A x0 - B u0."""

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    f0: np.ndarray


class PredictionModel:
    """Fossen's 6DOF vehicle in CasADi (see the module docstring for the equations).

    Args:
        params: the vehicle (``uwsim.load_params(name)``), the plant's own parameters.
        input_map: ``u -> tau``; default :class:`BodyWrenchInput`.

        input_lag: time constant (s) of each input's first-order lag, 0 = none; the lagged
            inputs' outputs are states (module docstring). Default: no lag.

    Attributes (CasADi Functions; SX, so ``expand`` is free, except the two with a steady input):
        f(x, u, p) -> x': continuous dynamics (``nx`` = 12 + number of lagged inputs).
        rest(x, p) -> (everything on the right of M nu' except tau(u) (6), nu_r), x the 12
            vehicle states.
        jac(x, u, p) -> (f, df/dx, df/du): one call for a linearization.
        steady(x_ref, p) -> u_ss, and jac_and_steady(x, u, p, x_ref) -> (f, A, B, u_ss) (MX).
        lagged: indices of the lagged inputs (their outputs are x[12:], in this order).
    """

    def __init__(self, params: VehicleParams, input_map: InputMap | None = None, input_lag=None):
        self.params = params
        self.input_map = input_map if input_map is not None else BodyWrenchInput()
        self.nu = self.input_map.n_u
        lag = np.zeros(self.nu) if input_lag is None else np.asarray(input_lag, float).reshape(-1)
        if lag.size != self.nu or np.any(~np.isfinite(lag)) or np.any(lag < 0):
            raise ValueError(f"input_lag needs {self.nu} finite time constants >= 0, found {lag.tolist()}")
        self.lagged = np.flatnonzero(lag > 0)
        self.time_constants = lag[self.lagged]
        self.nx, self.np_ = NX + self.lagged.size, NP
        self.M_inv = np.linalg.inv(params.M)
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        p = ca.SX.sym("p", NP)
        rest, nu_r = self._rest(x, p)
        tau = self.input_map.wrench(self._outputs_sym(x, u), nu_r)
        nu_dot = ca.DM(self.M_inv) @ (tau + rest)
        eta_dot = self._kinematics(x)
        a_dot = (u[list(self.lagged)] - x[NX:]) / ca.DM(self.time_constants) if self.lagged.size else ca.SX(0, 1)
        xdot = ca.vertcat(eta_dot, nu_dot, a_dot)
        self._x, self._u, self._p, self._xdot = x, u, p, xdot
        self.f = ca.Function("f", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])
        xv = ca.SX.sym("x", NX)
        rest_v, nu_r_v = self._rest(xv, p)
        self.rest = ca.Function("rest", [xv, p], [rest_v, nu_r_v], ["x", "p"], ["rest", "nu_r"])
        self.jac = ca.Function("linearization", [x, u, p], [xdot, ca.jacobian(xdot, x), ca.jacobian(xdot, u)],
                               ["x", "u", "p"], ["f", "A", "B"])
        xm, um, pm, xrm = (ca.MX.sym(n, k) for n, k in (("x", self.nx), ("u", self.nu), ("p", NP), ("x_ref", NX)))
        rest_r, nu_r_r = self.rest(xrm, pm)
        u_ss = self.input_map.steady_input_sym(-rest_r, nu_r_r)
        self.steady = ca.Function("steady_input", [xrm, pm], [u_ss], ["x_ref", "p"], ["u_ss"])
        self.jac_and_steady = ca.Function("linearization_and_steady_input", [xm, um, pm, xrm],
                                          [*self.jac(xm, um, pm), u_ss], ["x", "u", "p", "x_ref"],
                                          ["f", "A", "B", "u_ss"])
        """One call per linear-MPC step: the linearization about (x, u) and the steady input
        of the reference x_ref (12 vehicle states)."""

    # ----------------------------------------------------------- equations
    def _outputs_sym(self, x, u):
        """What acts on the vehicle: the inputs, the lagged ones replaced by their outputs x[12:]."""
        if not self.lagged.size:
            return u
        parts = [u[i] for i in range(self.nu)]
        for j, i in enumerate(self.lagged):
            parts[i] = x[NX + j]
        return ca.vertcat(*parts)

    def _kinematics(self, x):
        phi, theta, psi = x[3], x[4], x[5]
        R = rotation_sym(phi, theta, psi)
        return ca.vertcat(R @ x[6:9], euler_rate_sym(phi, theta) @ x[9:12])

    def _rest(self, x, p):
        """(M nu' - tau(u), nu_r): all forces but the inputs (Fossen 2011, eq. 10.2)."""
        prm = self.params
        R = rotation_sym(x[3], x[4], x[5])
        nu = x[6:12]
        omega = nu[3:6]
        v_c_n, a_c_n, d_b = p[P_CURRENT], p[P_CURRENT_ACCEL], p[P_WRENCH]
        v_c_b, a_c_b = R.T @ v_c_n, R.T @ a_c_n
        nu_r = terms.relative_velocity(nu, v_c_b)
        nu_c_dot = terms.current_rate_body(a_c_b, v_c_b, omega)
        down_b = R[2, :].T  # R_nb^T [0, 0, 1]
        rest = (d_b + terms.hydrodynamic_wrench(prm, nu_r, down_b, a_c_b, nu_c_dot)
                + terms.gravity_wrench(prm.W, prm.r_g, down_b) - terms.coriolis_force(prm.M_RB, nu))
        return rest, nu_r

    # ------------------------------------------------------ discretization
    def rk4(self, dt: float | None = None, steps: int = 1, name: str = "F") -> ca.Function:
        """Discrete model F(x, u, p) = RK4 over dt in ``steps`` substeps; with dt None,
        F(x, u, p, h) takes the step length h as a fourth input (free final time)."""
        x, u, p = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu), ca.SX.sym("p", NP)
        if dt is None:
            h = ca.SX.sym("h")
            return ca.Function(name, [x, u, p, h], [rk4_step(self.f, x, u, p, h, steps)],
                               ["x", "u", "p", "h"], ["x_next"])
        return ca.Function(name, [x, u, p], [rk4_step(self.f, x, u, p, float(dt), steps)],
                           ["x", "u", "p"], ["x_next"])

    def linearize(self, x0, u0, p) -> Linearization:
        """A, B, c of the continuous dynamics about (x0, u0) (one CasADi call)."""
        f0, A, B = self.jac(x0, u0, p)
        f0 = np.asarray(f0).ravel()
        A, B = np.asarray(A), np.asarray(B)
        c = f0 - A @ np.asarray(x0, float) - B @ np.asarray(u0, float)
        return Linearization(A, B, c, f0)

    def linearize_with_steady_input(self, x0, u0, p, x_ref) -> tuple[Linearization, np.ndarray]:
        """:meth:`linearize` about (x0, u0) and :meth:`steady_input` of x_ref, in one CasADi call."""
        f0, A, B, u_ss = (v.full() for v in self.jac_and_steady(x0, u0, p, np.asarray(x_ref, float)[:NX]))
        f0 = f0.ravel()
        c = f0 - A @ np.asarray(x0, float) - B @ np.asarray(u0, float)
        return Linearization(A, B, c, f0), u_ss.ravel()

    def discrete_linearization(self, x0, u0, p, dt: float):
        """(Ad, Bd, cd): exact ZOH discretization of the linearization about (x0, u0)."""
        lin = self.linearize(x0, u0, p)
        return discretize_zoh(lin.A, lin.B, lin.c, dt)

    def discrete_linearization_function(self, dt: float) -> ca.Function:
        """(x, u, p, x_ref) -> (Ad, Bd, cd, u_ss, |A dt|_1): the linear MPC's model in one
        Function for code generation: :attr:`jac_and_steady` about (x, u), discretized by
        :func:`discretize_zoh_sym` (exact ZOH), and the steady input of x_ref (12 states)."""
        x, u, p, x_ref = (ca.MX.sym(n, k) for n, k in (("x", self.nx), ("u", self.nu), ("p", NP), ("x_ref", NX)))
        f0, A, B, u_ss = self.jac_and_steady(x, u, p, x_ref)
        A, B = ca.densify(A), ca.densify(B)  # dense products are faster in the generated C
        Ad, Bd, cd, norm = discretize_zoh_sym(A, B, f0 - A @ x - B @ u, dt)
        return ca.Function("linear_mpc_model", [x, u, p, x_ref], [Ad, Bd, cd, u_ss, norm],
                           ["x", "u", "p", "x_ref"], ["Ad", "Bd", "cd", "u_ss", "norm"])

    # ------------------------------------------------------------ numerics
    def f_numpy(self, x, u, p) -> np.ndarray:
        return np.asarray(self.f(x, u, p)).ravel()

    def steady_input(self, x_ref, p) -> np.ndarray:
        """The input that holds nu' = 0 at x_ref: tau = -rest(x_ref, p), through the input map.

        Exact for full-rank maps (body wrench, ODIN's thrusters); least squares otherwise.
        x_ref: the 12 vehicle states (further entries, actuator outputs, are ignored).
        """
        return np.asarray(self.steady(np.asarray(x_ref, float)[:NX], np.asarray(p, float))).ravel()

    def parameter_jacobian_rk4(self, dt: float, steps: int = 1, index=None) -> ca.Function:
        """G(x, u, p) -> (F, dF_nu/dp[index]): the RK4 step and the sensitivity of its velocity
        part to some parameters (all by default), for the disturbance estimator."""
        x, u, p = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu), ca.SX.sym("p", NP)
        xn = rk4_step(self.f, x, u, p, float(dt), steps)
        index = list(range(NP)) if index is None else [int(i) for i in index]
        return ca.Function("G", [x, u, p], [xn, ca.jacobian(xn[6:12], p[index])], ["x", "u", "p"],
                           ["x_next", "dF_nu_dp"])

    # ------------------------------------------------------ actuator states
    def augment(self, x, a=()) -> np.ndarray:
        """The model state [x, a] for vehicle state x (12) and the lagged inputs' outputs a
        (in the order of :attr:`lagged`; e.g. measured, or a reference's steady input)."""
        a = np.asarray(a, float).reshape(-1)
        if a.size != self.lagged.size:
            raise ValueError(f"expected {self.lagged.size} actuator outputs, found {a.size}")
        return np.concatenate([np.asarray(x, float)[:NX], a])

    def lag_step(self, a, u, dt: float) -> np.ndarray:
        """The lagged outputs after dt with the commands u held: u + (a - u) e^{-dt/T} (exact)."""
        c = np.asarray(u, float)[self.lagged]
        return c + (np.asarray(a, float) - c) * np.exp(-dt / self.time_constants)

    def mean_applied_input(self, a, u, dt: float) -> np.ndarray:
        """What acts on the vehicle on average over dt from outputs a with commands u held:
        u, the lagged entries replaced by their mean c + (a - c) (T / dt)(1 - e^{-dt/T})."""
        out = np.array(u, float)
        if self.lagged.size:
            c, T = out[self.lagged], self.time_constants
            out[self.lagged] = c + (np.asarray(a, float) - c) * (T / dt) * (1.0 - np.exp(-dt / T))
        return out


def state_from(eta, nu) -> np.ndarray:
    """x = [eta, nu] (12)."""
    return np.concatenate([np.asarray(eta, float), np.asarray(nu, float)])


def unwrap_reference(x_ref, x) -> np.ndarray:
    """x_ref with its angles moved by multiples of 2 pi to lie within pi of x's (for quadratic costs)."""
    r = np.array(x_ref, float)
    r[3:6] = np.asarray(x, float)[3:6] + frames.wrap_angle(r[3:6] - np.asarray(x, float)[3:6])
    return r
