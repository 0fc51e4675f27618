"""Error-state extended Kalman filter for an AUV: IMU mechanization aided by heading, depth,
DVL bottom- and water-track velocity and acoustic or GPS position fixes.

Following Sola, *Quaternion kinematics for the error-state Kalman filter* (2017), sec. 5 and 7
(local, body-frame attitude error), and Farrell, *Aided Navigation* (2008), ch. 11-12:

* nominal state, of the IMU's point (the ``imu`` site): p_n, v_n (NED), R_nb (body FRD -> NED),
  accelerometer and gyro biases b_a, b_g, the horizontal water current v_c = [north, east]
  (NED, m/s) and the compass's heading bias b_psi (rad);
* error state dx = [dp, dv, dtheta, db_a, db_g, dv_c, db_psi] (18), true = nominal (+) dx with
  R = R_hat Exp(dtheta);
* propagation with each IMU reading (Sola eqs. 260 and 269-270), trapezoidal between two
  readings; process noise from the IMU's own densities: Q = blockdiag(N_a^2 dt, N_g^2 dt,
  sigma_aw^2 dt, sigma_gw^2 dt) I3 (Sola eq. 262, with sigma^2 dt^2 = N^2 dt for a reading
  averaged over dt); the current and the heading bias are random walks, Q = q_c dt I2 and
  sigma_psi_rw^2 dt (q_c from the scenario's current, :func:`current_random_walk`);
* updates in Joseph form, then injection and the reset Jacobian G = I - [dtheta / 2]x
  (Sola eqs. 282-287); measurement noise from the sensors' specifications (white noise plus
  an uncompensated turn-on bias, taken as white: conservative); the compass's bias is a state.

Measurement models, each sensor at its mounting position r (body FRD) and r_i = r - r_imu its
lever arm from the IMU (Farrell 2008, sec. 11.6): heading psi(R) + b_psi; depth p_z + (R r_i)_z;
fix p + R r_i; DVL bottom track R^T v + omega x r_i (over ground), water track
R^T (v - v_c) + omega x r_i (through the water), omega = omega_gyro - b_g.

Latency: a reading valid at t_valid reaches the filter at t_f > t_valid. The filter keeps its
nominal states of the last ``history_s`` seconds (one per IMU reading); the reading is predicted
from the stored state at t_j (the latest at or before t_valid) and its Jacobian carried to the
present, H_f = H Phi(t_f, t_j)^-1 (dx(t_j) = Phi^-1 dx(t_f) when the process noise over the lag
is neglected: over the DVL's 0.1 s it adds 1.4e-7 (m/s)^2 to the velocity variance against the
DVL's 1e-4). Each later correction dx_u (made at t_u) is also carried back to the stored states,
c_j = sum_u Phi(t_u, t_j)^-1 dx_u, and injected when the state is used (first order, as the
filter itself), so a delayed reading sees the corrections made since its time. With
``compensate_latency=False`` every reading is taken as valid at t_f.

Neither Phi^-1 nor c_j is kept per entry (that costs a 18x18 product per entry at every IMU
step and update); both are formed from running products only when :meth:`state_at` needs them.
With F_k the transition of step k and an anchor step a (a time t_a):

* the filter keeps, at step k, C = F_{a+1}^-1 ... F_k^-1 = Phi(t_k, t_a)^-1 and the forward
  product A = F_k ... F_{a+1} = Phi(t_k, t_a) (one product each per step), and
  S = sum over the updates u since t_a of C_u dx_u (C_u: C at the update; one matrix-vector
  product per update);
* each entry j stores A_j = Phi(t_j, t_a) (A when it is made; for an entry older than the
  anchor, set at re-anchoring, below), S_j (S when it is made, or 0) and b_j (its correction
  up to the anchor; zero for an entry made after it);
* then Phi(t_k, t_j)^-1 = Phi(t_j, t_k) = Phi(t_j, t_a) Phi(t_a, t_k) = A_j C, and since
  Phi(t_u, t_j)^-1 = A_j C_u for every later update u, c_j = b_j + A_j (S - S_j).

Re-anchoring: products spanning a whole run lose precision (position integrates velocity and
the attitude error, so ||Phi(t, t_a)|| grows like g (t - t_a)^2 / 2, and A_j C cancels two such
factors: its rounding is ~eps ||A_j|| ||C||). Once t - t_a >= history_s the filter moves the
anchor to the present step n: each entry's b_j <- b_j + A_j (S - S_j) (its c_j so far),
A_j <- A_j C = Phi(t_j, t_n) (the new anchor's A_j), S_j <- 0; then C, A <- I and S <- 0. The
formulas above then hold with a = n: A_j C' = Phi(t_j, t_n) Phi(t_n, t_k) = Phi(t_k, t_j)^-1, and
each update after t_n adds Phi(t_j, t_n) C'_u dx_u = Phi(t_u, t_j)^-1 dx_u to A_j (S' - S'_j).
That is O(history) work once per history_s seconds, O(history) readings: O(1) per step
amortized, and every product then spans at most 2 history_s (A_j, C: one window each).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from ..dynamics import frames
from ..errors import ConfigError
from .sensors import Measurement, gravity_n
from .specs import SensorSuiteSpec

I3 = np.eye(3)
N_ERR = 18
P_, V_, TH, BA, BG, VC, BPSI = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15),
                                slice(15, 17), slice(17, 18))
"""Blocks of the error state: position, velocity, attitude, accelerometer bias, gyro bias,
horizontal current, compass heading bias."""
_ZERO_ERROR = np.zeros(N_ERR)
_ZERO_ERROR.flags.writeable = False  # shared by the history entries: a zero error state, never written
E_NE = np.eye(3)[:, :2]
"""[north, east] -> NED (the current has no vertical component in the filter)."""


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix Exp(phi) of a rotation vector (Rodrigues; Sola eq. 77)."""
    angle = float(np.linalg.norm(phi))
    K = frames.skew(phi)
    if angle < 1e-9:
        return I3 + K
    return I3 + math.sin(angle) / angle * K + (1.0 - math.cos(angle)) / angle ** 2 * (K @ K)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector Log(R) (Sola eq. 78), for angles below pi."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    return angle / (2.0 * math.sin(angle)) * w


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """The rotation nearest to R (SVD), against round-off drift."""
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def heading_jacobian(R_nb: np.ndarray) -> np.ndarray:
    """d psi / d dtheta for R = R_hat Exp(dtheta), psi = atan2(R10, R00) (Fossen eq. 2.65):
    dR_i0 = R_i1 dtheta_z - R_i2 dtheta_y."""
    r00, r10 = R_nb[0, 0], R_nb[1, 0]
    d00 = np.array([0.0, -R_nb[0, 2], R_nb[0, 1]])
    d10 = np.array([0.0, -R_nb[1, 2], R_nb[1, 1]])
    return (r00 * d10 - r10 * d00) / (r00 ** 2 + r10 ** 2)


def current_random_walk(current) -> float:
    """Random-walk density q_c (m^2/s^3 per horizontal axis) of the filter's current state, from
    what the scenario's current (its ``[current]`` table: a ``CurrentSpec``) can do.

    * "none", "constant": the current does not change, q_c = 0.
    * "gauss_markov": speed V and direction beta are first-order Gauss-Markov processes, each
      driven by white noise of density 2 sigma^2 / tau (Farrell 2008, sec. 4.9); since
      dv = [cos b, sin b] dV + V [-sin b, cos b] d beta, each axis's velocity walks at most at
      q_c = 2 sigma_V^2 / tau_V + (mean_V^2 + sigma_V^2) 2 sigma_beta^2 / tau_beta.
    * "tidal": its horizontal rate is at most a = 2 pi |A_ne| / T and keeps its sign for half a
      period; a random walk whose std over T/2 matches the drift a T/2 has q_c = a^2 T / 2.

    ConfigError for a "jet": its velocity varies in space, which a uniform current state cannot
    follow."""
    kind = current.type
    if kind in ("none", "constant"):
        return 0.0
    if kind == "gauss_markov":
        s, d = current.speed, current.direction_deg
        sigma_beta = math.radians(d.sigma)
        return 2.0 * s.sigma ** 2 / s.tau + (s.mean ** 2 + s.sigma ** 2) * 2.0 * sigma_beta ** 2 / d.tau
    if kind == "tidal":
        a = 2.0 * math.pi * float(np.linalg.norm(current.amplitude[:2])) / current.period
        return a ** 2 * current.period / 2.0
    raise ConfigError(f"found {kind!r}: the navigation filter models a uniform current ('none', 'constant', "
                      f"'gauss_markov' or 'tidal'), not one varying in space", field="current.type")


@dataclass(frozen=True)
class LeverArms:
    """Mounting positions (m, body FRD, from the body origin) of the IMU and the aiding sensors."""

    imu: tuple = (0.0, 0.0, 0.0)
    pressure: tuple = (0.0, 0.0, 0.0)
    dvl: tuple = (0.0, 0.0, 0.0)
    usbl: tuple = (0.0, 0.0, 0.0)
    gps: tuple = (0.0, 0.0, 0.0)

    @classmethod
    def from_specs(cls, spec: SensorSuiteSpec, imu_b) -> "LeverArms":
        """The aiding sensors' positions from ``sensors.toml``, the IMU's from its MJCF site."""
        return cls(tuple(map(float, imu_b)), *(tuple(getattr(spec, k).position)
                                               for k in ("pressure", "dvl", "usbl", "gps")))

    def from_imu(self, sensor: str) -> np.ndarray:
        """r_i = r_sensor - r_imu (m, body FRD): the sensor's lever arm from the IMU."""
        return np.subtract(getattr(self, sensor), self.imu)


@dataclass(frozen=True)
class FilterNoise:
    """The filter's noise model, all from the sensors' specifications and the scenario's
    current (SI)."""

    accel_density: float
    gyro_density: float
    accel_bias_rw: float
    gyro_bias_rw: float
    accel_bias_sigma: float
    gyro_bias_sigma: float
    heading_var: float
    heading_bias_sigma: float
    heading_bias_rw: float
    depth_var: float
    dvl_var: float
    current_q: float
    current_sigma: float

    @classmethod
    def from_specs(cls, spec: SensorSuiteSpec, rho: float, g: float, current_q: float = 0.0,
                   current_sigma: float = 0.5) -> "FilterNoise":
        """current_q: :func:`current_random_walk` (m^2/s^3); current_sigma: the prior std of each
        horizontal current component (m/s)."""
        imu, c, pr, dvl = spec.imu, spec.compass, spec.pressure, spec.dvl
        to_depth = 1.0 / (rho * g)
        return cls(accel_density=imu.accel_noise_density, gyro_density=imu.gyro_noise_density,
                   accel_bias_rw=imu.accel_bias_random_walk, gyro_bias_rw=imu.gyro_bias_random_walk,
                   accel_bias_sigma=imu.accel_bias_sigma, gyro_bias_sigma=imu.gyro_bias_sigma,
                   heading_var=c.noise_sigma ** 2, heading_bias_sigma=c.bias_sigma,
                   heading_bias_rw=c.bias_random_walk,
                   depth_var=(pr.noise_sigma ** 2 + pr.bias_sigma ** 2) * to_depth ** 2,
                   dvl_var=dvl.noise_sigma ** 2 + dvl.bias_sigma ** 2,
                   current_q=current_q, current_sigma=current_sigma)


@dataclass(frozen=True)
class Nominal:
    """The nominal state at one time (see the module doc); omega_b: the gyro rate less b_g then."""

    p_n: np.ndarray
    v_n: np.ndarray
    R_nb: np.ndarray
    b_a: np.ndarray
    b_g: np.ndarray
    v_c_ne: np.ndarray
    b_psi: float
    omega_b: np.ndarray

    def injected(self, dx: np.ndarray) -> "Nominal":
        """true = nominal (+) dx (Sola eq. 283; R Exp(dtheta), re-orthonormalized at propagation)."""
        return Nominal(self.p_n + dx[P_], self.v_n + dx[V_], self.R_nb @ exp_so3(dx[TH]), self.b_a + dx[BA],
                       self.b_g + dx[BG], self.v_c_ne + dx[VC], self.b_psi + float(dx[BPSI][0]), self.omega_b - dx[BG])

    @property
    def v_c_n(self) -> np.ndarray:
        return E_NE @ self.v_c_ne


def strapdown_step(x: Nominal, prev: np.ndarray, imu: np.ndarray, dt: float, g_n: np.ndarray) -> tuple[Nominal, np.ndarray]:
    """(the nominal state after dt > 0, the error-state transition F over it) from the IMU readings
    [f_b, omega_b] at the step's start (``prev``) and end (``imu``): the mean specific force and
    rate over the step, R_1 = R_0 Exp(w dt) (module doc's mechanization)."""
    f_mean = 0.5 * (prev[:3] + imu[:3]) - x.b_a
    w_mean = 0.5 * (prev[3:] + imu[3:]) - x.b_g
    R0 = x.R_nb
    turn = exp_so3(w_mean * dt)
    R1 = orthonormalize(R0 @ turn)
    a_mean = 0.5 * ((R0 @ (prev[:3] - x.b_a) + g_n) + (R1 @ (imu[:3] - x.b_a) + g_n))
    F = np.eye(N_ERR)
    F[P_, V_] = I3 * dt
    F[V_, TH] = -R0 @ frames.skew(f_mean) * dt
    F[V_, BA] = -R0 * dt
    F[TH, TH] = turn.T
    F[TH, BG] = -I3 * dt
    x_next = replace(x, p_n=x.p_n + x.v_n * dt + 0.5 * a_mean * dt ** 2, v_n=x.v_n + a_mean * dt, R_nb=R1,
                     omega_b=imu[3:] - x.b_g)
    return x_next, F


class ErrorStateEkf:
    """The filter. Start it with :meth:`initialize`, feed it readings with :meth:`process`.

    levers: the sensors' mounting positions; history_s: how far back (s) delayed readings can
    be fused at their own time; compensate_latency: False fuses every reading as valid now;
    fuse_water_track: False leaves water-track DVL readings out (the filter then dead-reckons
    on the IMU without bottom lock)."""

    def __init__(self, noise: FilterNoise, g: float, levers: LeverArms = LeverArms(), *, history_s: float = 2.0,
                 compensate_latency: bool = True, fuse_water_track: bool = True):
        self.noise, self.levers = noise, levers
        self.history_s = history_s if compensate_latency else 0.0  # only the present kept without compensation
        self.compensate_latency, self.fuse_water_track = compensate_latency, fuse_water_track
        self.g_n = gravity_n(g)
        self.t: float | None = None
        self.x: Nominal | None = None
        self.P = np.eye(N_ERR)
        self._imu_last: np.ndarray | None = None  # [f_b, omega_b] of the last IMU reading
        self._history: deque = deque()  # [t_j, Nominal at t_j, A_j, S_j, b_j], oldest first (module doc)
        self._C = np.eye(N_ERR)  # Phi(t, t_anchor)^-1
        self._A = np.eye(N_ERR)  # Phi(t, t_anchor)
        self._S = np.zeros(N_ERR)  # sum over the updates since the anchor of C_u dx_u
        self._t_anchor: float | None = None
        self.updates = {"compass": 0, "pressure": 0, "dvl": 0, "dvl_water": 0, "usbl": 0, "gps": 0}
        self._q_rate = np.diag(np.concatenate([
            np.repeat([0.0, noise.accel_density ** 2, noise.gyro_density ** 2, noise.accel_bias_rw ** 2,
                       noise.gyro_bias_rw ** 2], 3), np.full(2, noise.current_q), [noise.heading_bias_rw ** 2]]))
        """Process noise per second: Q = q_rate dt."""

    def initialize(self, t: float, p_n, v_n, R_nb, sigma_p: float, sigma_v: float, sigma_att) -> None:
        """Start at time t with the given estimate of the IMU point and standard deviations (m, m/s,
        rad per axis); biases and current start at zero with their prior standard deviations."""
        self.t = t
        self.x = Nominal(np.array(p_n, float), np.array(v_n, float), np.array(R_nb, float), np.zeros(3),
                         np.zeros(3), np.zeros(2), 0.0, np.zeros(3))
        n = self.noise
        self.P = np.diag(np.concatenate([np.full(3, sigma_p ** 2), np.full(3, sigma_v ** 2),
                                         np.square(np.broadcast_to(sigma_att, 3)),
                                         np.full(3, n.accel_bias_sigma ** 2), np.full(3, n.gyro_bias_sigma ** 2),
                                         np.full(2, n.current_sigma ** 2), [n.heading_bias_sigma ** 2]]))
        self._imu_last = None
        self._C, self._A, self._S, self._t_anchor = np.eye(N_ERR), np.eye(N_ERR), np.zeros(N_ERR), t
        self._history = deque([self._entry()])

    # ---------------------------------------------------------------- propagation
    def propagate(self, t: float, imu: np.ndarray) -> None:
        """Mechanize from self.t to t with the IMU reading at t (and the previous one)."""
        prev = imu if self._imu_last is None else self._imu_last
        self._imu_last = np.asarray(imu, float)
        dt = t - self.t
        self.t = t
        x = self.x
        if dt <= 0.0:
            self._set_now(replace(x, omega_b=self._imu_last[3:] - x.b_g))
            return
        self.x, F = strapdown_step(x, prev, self._imu_last, dt, self.g_n)
        self.P = F @ self.P @ F.T + self._q_rate * dt
        if self.compensate_latency:  # without it no past entry is ever used
            self._carry_transition(F)
        self._history.append(self._entry())
        while len(self._history) > 1 and self._history[1][0] <= t - self.history_s:
            self._history.popleft()
        if self.compensate_latency and t - self._t_anchor >= self.history_s:
            self._reanchor()

    def _carry_transition(self, F: np.ndarray) -> None:
        """One step's transition into the running products: C <- C F^-1, A <- F A (module doc)."""
        self._C = self._C @ np.linalg.inv(F)
        self._A = F @ self._A

    def _carry_correction(self, dx: np.ndarray) -> None:
        """An update's correction carried back to the stored states: S <- S + C dx (module doc)."""
        self._S = self._S + self._C @ dx

    def _entry(self) -> list:
        """A history entry of the present: [t, nominal, A_j = A, S_j = S, b_j = 0]; its Phi^-1 =
        A_j C = I and correction b_j + A_j (S - S_j) = 0 until the filter moves on."""
        return [self.t, self.x, self._A, self._S, _ZERO_ERROR]

    def _correction(self, entry: list) -> np.ndarray:
        """c_j = b_j + A_j (S - S_j) (module doc)."""
        return entry[4] + entry[2] @ (self._S - entry[3])

    def _reanchor(self) -> None:
        """Move the anchor to the present (module doc): b_j <- c_j, A_j <- A_j C, S_j <- 0; C, A <- I,
        S <- 0."""
        for entry in self._history:
            entry[4] = self._correction(entry)
            entry[2] = entry[2] @ self._C
            entry[3] = _ZERO_ERROR
        self._C, self._A, self._S, self._t_anchor = np.eye(N_ERR), np.eye(N_ERR), _ZERO_ERROR, self.t

    def _set_now(self, x: Nominal) -> None:
        self.x = x
        self._history[-1] = self._entry()

    # -------------------------------------------------------------------- updates
    def update(self, innovation: np.ndarray, H: np.ndarray, R: np.ndarray) -> float:
        """One Kalman update on the error state now, injected into the nominal state (and the
        stored ones); returns the innovation's normalized squared value (chi-square statistic)."""
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        dx = K @ innovation
        IKH = np.eye(N_ERR) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T
        if self.compensate_latency:
            self._carry_correction(dx)
        self.x = self.x.injected(dx)
        G = np.eye(N_ERR)
        G[TH, TH] = I3 - frames.skew(0.5 * dx[TH])
        self.P = G @ self.P @ G.T
        return float(innovation @ np.linalg.solve(S, innovation))

    def state_at(self, t_valid: float) -> tuple[Nominal, np.ndarray]:
        """The nominal state at the latest stored time t_j at or before t_valid, with the
        corrections made since, and Phi(t, t_j)^-1 (the present state and I without latency
        compensation); ValueError if t_valid is older than the history kept."""
        if not self.compensate_latency or t_valid >= self.t - 1e-9:
            return self.x, np.eye(N_ERR)
        for entry in reversed(self._history):
            if entry[0] <= t_valid + 1e-9:
                return entry[1].injected(self._correction(entry)), entry[2] @ self._C
        raise ValueError(f"a reading valid at t = {t_valid:.3f} s came {self.t - t_valid:.3f} s late, beyond the "
                         f"filter's history of {self.history_s:.3f} s (raise history_s)")

    def process(self, m: Measurement) -> None:
        """Take one reading (IMU: propagate; others: update at the reading's own time)."""
        if m.sensor == "imu":
            self.propagate(m.t_valid, m.value)
            return
        if m.sensor == "dvl" and m.mode != "bottom" and not self.fuse_water_track:
            return
        x, phi_inv = self.state_at(m.t_valid)
        innovation, H, R = self.measurement_model(m, x)
        self.update(innovation, H @ phi_inv, R)
        self.updates["dvl_water" if m.sensor == "dvl" and m.mode != "bottom" else m.sensor] += 1

    def measurement_model(self, m: Measurement, x: Nominal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(innovation z - h(x), H = dh/ddx, R) of one aiding reading at the nominal state x (module
        doc's measurement models)."""
        if m.sensor == "compass":
            H = np.zeros((1, N_ERR))
            H[0, TH], H[0, BPSI] = heading_jacobian(x.R_nb), 1.0
            psi = frames.euler_from_rotation(x.R_nb)[2] + x.b_psi
            return np.array([frames.wrap_angle(m.value[0] - psi)]), H, np.array([[self.noise.heading_var]])
        if m.sensor == "pressure":
            r = self.levers.from_imu("pressure")
            H = np.zeros((1, N_ERR))
            H[0, 2] = 1.0
            H[0, TH] = -(x.R_nb @ frames.skew(r))[2]
            return np.array([m.value[1] - (x.p_n[2] + x.R_nb[2] @ r)]), H, np.array([[self.noise.depth_var]])
        if m.sensor == "dvl":
            r = self.levers.from_imu("dvl")
            water = m.mode != "bottom"
            v_rel_n = x.v_n - x.v_c_n if water else x.v_n
            H = np.zeros((3, N_ERR))
            H[:, V_] = x.R_nb.T
            H[:, TH] = frames.skew(x.R_nb.T @ v_rel_n)
            H[:, BG] = frames.skew(r)  # d(omega x r)/d b_g with omega = omega_gyro - b_g
            if water:
                H[:, VC] = -x.R_nb.T @ E_NE
            predicted = x.R_nb.T @ v_rel_n + frames.cross3(x.omega_b, r)
            return m.value - predicted, H, np.eye(3) * self.noise.dvl_var
        if m.sensor in ("usbl", "gps"):
            k = 3 if m.sensor == "usbl" else 2
            r = self.levers.from_imu(m.sensor)
            H = np.zeros((k, N_ERR))
            H[:, P_] = I3[:k]
            H[:, TH] = -(x.R_nb @ frames.skew(r))[:k]
            return m.value - (x.p_n + x.R_nb @ r)[:k], H, np.diag(np.square(m.sigma))
        raise ValueError(f"unknown sensor {m.sensor!r}")

    # -------------------------------------------------------------------- outputs
    @property
    def omega_b(self) -> np.ndarray:
        """Angular rate (FRD, rad/s): the last gyro reading less the estimated bias."""
        return np.zeros(3) if self._imu_last is None else self._imu_last[3:] - self.x.b_g

    def eta_nu(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """eta = [p_o, ZYX Euler] and nu = [v_o_b, omega_b] of the body origin,
        p_o = p - R r_imu, v_o_b = R^T v - omega x r_imu, carried forward from the filter time to
        t (s) at constant velocity and rate when t is later (readings still in flight)."""
        dt = 0.0 if t is None else max(0.0, t - self.t)
        w, r = self.omega_b, np.asarray(self.levers.imu, float)
        R = self.x.R_nb @ exp_so3(w * dt)
        p = self.x.p_n + self.x.v_n * dt - R @ r
        eta = np.concatenate([p, frames.euler_from_rotation(R)])
        nu = np.concatenate([R.T @ self.x.v_n - frames.cross3(w, r), w])
        return eta, nu

    def eta_nu_covariance(self) -> np.ndarray:
        """12x12 covariance of the body origin's [eta, nu] by first order: p_o: dp + R [r_imu]x dtheta;
        eta's angles T_Theta dtheta (Fossen eq. 2.41); v_o_b: R^T dv + [R^T v]x dtheta - [r_imu]x db_g;
        omega: -db_g."""
        R, r = self.x.R_nb, np.asarray(self.levers.imu, float)
        euler = frames.euler_from_rotation(R)
        J = np.zeros((12, N_ERR))
        J[0:3, P_] = I3
        J[0:3, TH] = R @ frames.skew(r)
        J[3:6, TH] = frames.euler_rate_matrix(euler[0], euler[1])
        J[6:9, V_] = R.T
        J[6:9, TH] = frames.skew(R.T @ self.x.v_n)
        J[6:9, BG] = -frames.skew(r)
        J[9:12, BG] = -I3
        return J @ self.P @ J.T

    def error_state(self, p_n, v_n, R_nb, v_c_ne, b_psi: float) -> np.ndarray:
        """[dp, dv, dtheta, dv_c, db_psi] (12) of the truth (IMU point) from the estimate:
        truth = estimate (+) dx."""
        x = self.x
        return np.concatenate([np.asarray(p_n) - x.p_n, np.asarray(v_n) - x.v_n, log_so3(x.R_nb.T @ np.asarray(R_nb)),
                               np.asarray(v_c_ne) - x.v_c_ne, [b_psi - x.b_psi]])

    def nees(self, p_n, v_n, R_nb, v_c_ne, b_psi: float) -> float:
        """Normalized estimation error squared of position, velocity, attitude, current and heading
        bias (12 dof; the IMU biases are left out)."""
        e = self.error_state(p_n, v_n, R_nb, v_c_ne, b_psi)
        keep = np.r_[0:9, 15:18]
        return float(e @ np.linalg.solve(self.P[np.ix_(keep, keep)], e))
