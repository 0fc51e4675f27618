"""Error-state extended Kalman filter for an AUV: IMU mechanization aided by heading, depth,
DVL bottom-track velocity and acoustic or GPS position fixes.

Following Sola, *Quaternion kinematics for the error-state Kalman filter* (2017), sec. 5 and 7
(local, body-frame attitude error), and Farrell, *Aided Navigation* (2008), ch. 11-12:

* nominal state: p_n, v_n (NED), q_nb (body FRD -> NED), accelerometer and gyro biases b_a, b_g;
* error state dx = [dp, dv, dtheta, db_a, db_g] (15), true = nominal (+) dx with
  R = R_hat Exp(dtheta);
* propagation with each IMU reading (Sola eqs. 260 and 269-270), trapezoidal between two
  readings; process noise from the IMU's own densities: Q = blockdiag(N_a^2 dt, N_g^2 dt,
  sigma_aw^2 dt, sigma_gw^2 dt) I3 (Sola eq. 262, with sigma^2 dt^2 = N^2 dt for a reading
  averaged over dt);
* updates in Joseph form, then injection and the reset Jacobian G = I - [dtheta / 2]x
  (Sola eqs. 282-287); measurement noise from the sensors' specifications (white noise plus
  an uncompensated turn-on bias, taken as white: conservative).

A reading valid at t_valid reaches the filter at filter time t_f > t_valid: position and depth
are compared with the estimate carried back by the velocity, p(t_valid) = p - v (t_f - t_valid),
and heading with psi - psi_dot (t_f - t_valid); velocity readings are taken as valid at t_f.
Water-track DVL readings are not fused (they are over the water, whose current the filter
does not estimate): while the DVL has no bottom lock the filter dead-reckons on the IMU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dynamics import frames
from .sensors import Measurement, gravity_n
from .specs import SensorSuiteSpec

I3 = np.eye(3)
P_, V_, TH, BA, BG = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15))
"""Blocks of the error state: position, velocity, attitude, accelerometer bias, gyro bias."""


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


@dataclass(frozen=True)
class FilterNoise:
    """The filter's noise model, all from the sensors' specifications (SI)."""

    accel_density: float
    gyro_density: float
    accel_bias_rw: float
    gyro_bias_rw: float
    accel_bias_sigma: float
    gyro_bias_sigma: float
    heading_var: float
    depth_var: float
    dvl_var: float

    @classmethod
    def from_specs(cls, spec: SensorSuiteSpec, rho: float, g: float) -> "FilterNoise":
        imu, c, pr, dvl = spec.imu, spec.compass, spec.pressure, spec.dvl
        to_depth = 1.0 / (rho * g)
        return cls(accel_density=imu.accel_noise_density, gyro_density=imu.gyro_noise_density,
                   accel_bias_rw=imu.accel_bias_random_walk, gyro_bias_rw=imu.gyro_bias_random_walk,
                   accel_bias_sigma=imu.accel_bias_sigma, gyro_bias_sigma=imu.gyro_bias_sigma,
                   heading_var=c.noise_sigma ** 2 + c.bias_sigma ** 2,
                   depth_var=(pr.noise_sigma ** 2 + pr.bias_sigma ** 2) * to_depth ** 2,
                   dvl_var=dvl.noise_sigma ** 2 + dvl.bias_sigma ** 2)


class ErrorStateEkf:
    """The filter. Start it with :meth:`initialize`, feed it readings with :meth:`process`."""

    def __init__(self, noise: FilterNoise, g: float):
        self.noise = noise
        self.g_n = gravity_n(g)
        self.t: float | None = None
        self.p_n = np.zeros(3)
        self.v_n = np.zeros(3)
        self.R_nb = I3.copy()
        self.b_a = np.zeros(3)
        self.b_g = np.zeros(3)
        self.P = np.eye(15)
        self._imu_last: np.ndarray | None = None  # [f_b, omega_b] of the last IMU reading
        self.updates = {"compass": 0, "pressure": 0, "dvl": 0, "usbl": 0, "gps": 0}
        self._q_rate = np.diag(np.repeat([0.0, noise.accel_density ** 2, noise.gyro_density ** 2,
                                          noise.accel_bias_rw ** 2, noise.gyro_bias_rw ** 2], 3))
        """Process noise per second: Q = q_rate dt."""

    def initialize(self, t: float, p_n, v_n, R_nb, sigma_p: float, sigma_v: float, sigma_att) -> None:
        """Start at time t with the given estimate and standard deviations (m, m/s, rad per axis);
        biases start at zero with their turn-on standard deviations."""
        self.t = t
        self.p_n, self.v_n, self.R_nb = np.array(p_n, float), np.array(v_n, float), np.array(R_nb, float)
        self.b_a, self.b_g = np.zeros(3), np.zeros(3)
        n = self.noise
        self.P = np.diag(np.concatenate([np.full(3, sigma_p ** 2), np.full(3, sigma_v ** 2),
                                         np.square(np.broadcast_to(sigma_att, 3)),
                                         np.full(3, n.accel_bias_sigma ** 2), np.full(3, n.gyro_bias_sigma ** 2)]))
        self._imu_last = None

    # ---------------------------------------------------------------- propagation
    def propagate(self, t: float, imu: np.ndarray) -> None:
        """Mechanize from self.t to t with the IMU reading at t (and the previous one)."""
        prev = imu if self._imu_last is None else self._imu_last
        self._imu_last = np.asarray(imu, float)
        dt = t - self.t
        self.t = t
        if dt <= 0.0:
            return
        f_mean = 0.5 * (prev[:3] + imu[:3]) - self.b_a
        w_mean = 0.5 * (prev[3:] + imu[3:]) - self.b_g
        R0 = self.R_nb
        R1 = orthonormalize(R0 @ exp_so3(w_mean * dt))
        a0 = R0 @ (prev[:3] - self.b_a) + self.g_n
        a1 = R1 @ (imu[:3] - self.b_a) + self.g_n
        a_mean = 0.5 * (a0 + a1)
        self.p_n = self.p_n + self.v_n * dt + 0.5 * a_mean * dt ** 2
        self.v_n = self.v_n + a_mean * dt
        self.R_nb = R1
        F = np.eye(15)
        F[P_, V_] = I3 * dt
        F[V_, TH] = -R0 @ frames.skew(f_mean) * dt
        F[V_, BA] = -R0 * dt
        F[TH, TH] = exp_so3(w_mean * dt).T
        F[TH, BG] = -I3 * dt
        self.P = F @ self.P @ F.T + self._q_rate * dt

    # -------------------------------------------------------------------- updates
    def update(self, innovation: np.ndarray, H: np.ndarray, R: np.ndarray) -> float:
        """One Kalman update on the error state, injected into the nominal state; returns the
        innovation's normalized squared value (its chi-square statistic)."""
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        dx = K @ innovation
        IKH = np.eye(15) - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T
        self._inject(dx)
        return float(innovation @ np.linalg.solve(S, innovation))

    def _inject(self, dx: np.ndarray) -> None:
        self.p_n = self.p_n + dx[P_]
        self.v_n = self.v_n + dx[V_]
        self.R_nb = self.R_nb @ exp_so3(dx[TH])  # re-orthonormalized at each propagation
        self.b_a = self.b_a + dx[BA]
        self.b_g = self.b_g + dx[BG]
        G = np.eye(15)
        G[TH, TH] = I3 - frames.skew(0.5 * dx[TH])
        self.P = G @ self.P @ G.T

    def process(self, m: Measurement) -> None:
        """Take one reading (IMU: propagate; others: update)."""
        if m.sensor == "imu":
            self.propagate(m.t_valid, m.value)
            return
        lag = self.t - m.t_valid
        H = np.zeros((3, 15))
        if m.sensor == "compass":
            psi_dot = (frames.euler_rate_matrix(*frames.euler_from_rotation(self.R_nb)[:2]) @ self.omega_b)[2]
            psi_hat = frames.euler_from_rotation(self.R_nb)[2] - psi_dot * lag
            H = np.zeros((1, 15))
            H[0, TH] = heading_jacobian(self.R_nb)
            innovation = np.array([frames.wrap_angle(m.value[0] - psi_hat)])
            self.update(innovation, H, np.array([[self.noise.heading_var]]))
        elif m.sensor == "pressure":
            H = np.zeros((1, 15))
            H[0, 2], H[0, 5] = 1.0, -lag
            innovation = np.array([m.value[1] - (self.p_n[2] - self.v_n[2] * lag)])
            self.update(innovation, H, np.array([[self.noise.depth_var]]))
        elif m.sensor == "dvl":
            if m.mode != "bottom":
                return
            v_b = self.R_nb.T @ self.v_n
            H[:, V_] = self.R_nb.T
            H[:, TH] = frames.skew(v_b)
            self.update(m.value - v_b, H, np.eye(3) * self.noise.dvl_var)
        elif m.sensor in ("usbl", "gps"):
            k = 3 if m.sensor == "usbl" else 2
            H = np.zeros((k, 15))
            H[:, 0:k] = np.eye(k)
            H[:, 3:3 + k] = -lag * np.eye(k)
            innovation = m.value - (self.p_n[:k] - self.v_n[:k] * lag)
            self.update(innovation, H, np.diag(np.square(m.sigma)))
        else:
            raise ValueError(f"unknown sensor {m.sensor!r}")
        self.updates[m.sensor] += 1

    # -------------------------------------------------------------------- outputs
    @property
    def omega_b(self) -> np.ndarray:
        """Angular rate (FRD, rad/s): the last gyro reading less the estimated bias."""
        return np.zeros(3) if self._imu_last is None else self._imu_last[3:] - self.b_g

    def eta_nu(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """eta = [p_n, ZYX Euler] and nu = [R^T v_n, omega_b], carried forward from the filter
        time to t (s) at constant velocity and rate when t is later (readings still in flight)."""
        dt = 0.0 if t is None else max(0.0, t - self.t)
        R = self.R_nb @ exp_so3(self.omega_b * dt)
        p = self.p_n + self.v_n * dt
        eta = np.concatenate([p, frames.euler_from_rotation(R)])
        nu = np.concatenate([R.T @ self.v_n, self.omega_b])
        return eta, nu

    def eta_nu_covariance(self) -> np.ndarray:
        """12x12 covariance of [eta, nu] by first order: eta's angles T_Theta dtheta
        (Fossen eq. 2.41), v_b = R^T v: R^T dv + [v_b]x dtheta, omega: -db_g plus the gyro's noise."""
        euler = frames.euler_from_rotation(self.R_nb)
        v_b = self.R_nb.T @ self.v_n
        J = np.zeros((12, 15))
        J[0:3, P_] = I3
        J[3:6, TH] = frames.euler_rate_matrix(euler[0], euler[1])
        J[6:9, V_] = self.R_nb.T
        J[6:9, TH] = frames.skew(v_b)
        J[9:12, BG] = -I3
        C = J @ self.P @ J.T
        return C

    def error_state(self, p_n, v_n, R_nb) -> np.ndarray:
        """[dp, dv, dtheta] (9) of the truth from the estimate: truth = estimate (+) dx."""
        return np.concatenate([np.asarray(p_n) - self.p_n, np.asarray(v_n) - self.v_n,
                               log_so3(self.R_nb.T @ np.asarray(R_nb))])

    def nees(self, p_n, v_n, R_nb) -> float:
        """Normalized estimation error squared of position, velocity and attitude (9 dof)."""
        e = self.error_state(p_n, v_n, R_nb)
        return float(e @ np.linalg.solve(self.P[:9, :9], e))
