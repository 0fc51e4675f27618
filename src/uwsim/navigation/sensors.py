"""Sensor models: what each instrument reads, given the true motion, with its noise.

Frames and units (Fossen): NED world, FRD body, SI. Each aiding sensor sits at its mounting
position r_b (body FRD, m, ``position`` in ``sensors.toml``): it reads the motion of that point,
p_n + R_nb r_b and v_b + omega_b x r_b (rigid-body kinematics, Fossen eq. 2.24 / Farrell 2008,
sec. 11.6). The IMU reads MuJoCo's accelerometer and gyro at its MJCF site, which include the
lever-arm terms of that site (omega' x r + omega x (omega x r)) themselves.

Each output is ``truth + bias + white noise``, clipped to the instrument's range, where the
bias is drawn at switch-on from N(0, bias_sigma^2) and then walks,
``b_k+1 = b_k + sigma_rw sqrt(dt) n_k`` (Farrell, *Aided Navigation*, 2008, sec. 4.9 and
app. B: random walk, white noise). The IMU's white noise is a density N: a reading averaged
over dt has standard deviation N / sqrt(dt). Every random number comes from a generator
seeded with the scenario's seed and the sensor's own index: same seed, same readings.

Each reading is stamped with the time it is valid for (``t_valid``) and the time it reaches
the vehicle (``t_delivered = t_valid + latency``; for acoustic fixes plus the two-way travel
time), and a run hands it over at the first control step at or after ``t_delivered``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dynamics import frames
from .specs import DvlSpec, GpsSpec, ImuSpec, ScalarSpec, SensorSuiteSpec, UsblSpec

def gravity_n(g: float) -> np.ndarray:
    """Gravity in NED (m/s^2) of magnitude g (the vehicle's, from its MJCF option)."""
    return np.array([0.0, 0.0, g])
SENSOR_INDEX = {"imu": 1, "compass": 2, "pressure": 3, "dvl": 4, "usbl": 5, "gps": 6, "dvl_water": 8}
"""Stable stream index of each sensor's random generator: default_rng([seed, index]) (7 draws the
filter's initial error). "dvl_water" is the water-track output of a dual-mode DVL's ping while it
has bottom lock (its readings are sensor "dvl", mode "water")."""


@dataclass(frozen=True)
class TruthSample:
    """The true motion at time t (s).

    eta_n: [x, y, z, phi, theta, psi] (m, rad); nu_b: [u, v, w, p, q, r] (FRD, m/s, rad/s);
    f_b: specific force at the IMU (FRD, m/s^2): a - g, the acceleration relative to free fall;
    v_c_n: water velocity (NED, m/s); seabed_depth: NED depth of the seabed (m) or None.
    """

    t: float
    eta_n: np.ndarray
    nu_b: np.ndarray
    f_b: np.ndarray
    v_c_n: np.ndarray
    seabed_depth: float | None

    @property
    def R_nb(self) -> np.ndarray:
        return frames.rotation_from_euler(*self.eta_n[3:])


@dataclass(frozen=True)
class Measurement:
    """One reading. sensor: "imu" (value [f_b (3), omega_b (3)]), "compass" ([psi]), "pressure"
    ([gauge pressure Pa, depth m] at the sensor), "dvl" ([vx, vy, vz] FRD at the DVL; mode "bottom":
    over ground, or "water": through the water), "usbl" ([x, y, z] NED of the transponder), "gps"
    ([x, y] NED of the antenna). sigma: the noise std per component it was made with."""

    sensor: str
    t_valid: float
    t_delivered: float
    value: np.ndarray
    sigma: np.ndarray
    mode: str = ""


def specific_force_b(R_nb: np.ndarray, nu_b: np.ndarray, nu_dot_b: np.ndarray, g: float) -> np.ndarray:
    """What an accelerometer at the body origin reads (FRD, m/s^2):
    f_b = v_dot_b + omega_b x v_b - R_nb^T g_n (Farrell 2008, eq. 11.22 with the transport
    terms of a flat, non-rotating Earth). At rest f_b = -R_nb^T g_n: the reaction to gravity."""
    return nu_dot_b[:3] + frames.cross3(nu_b[3:], nu_b[:3]) - R_nb.T @ gravity_n(g)


def pressure_from_depth(depth_m: float, rho_kg_m3: float, g: float) -> float:
    """Gauge pressure (Pa) of the water column: p = rho g z (hydrostatics)."""
    return rho_kg_m3 * g * depth_m


def depth_from_pressure(p_pa: float, rho_kg_m3: float, g: float) -> float:
    """Depth (m) from gauge pressure with the scenario's water density: z = p / (rho g)."""
    return p_pa / (rho_kg_m3 * g)


def point_position_n(eta_n: np.ndarray, r_b) -> np.ndarray:
    """NED position (m) of the body point r_b (FRD, m): p_n + R_nb r_b."""
    return eta_n[:3] + frames.rotation_from_euler(*eta_n[3:]) @ np.asarray(r_b, float)


def point_velocity_b(nu_b: np.ndarray, r_b) -> np.ndarray:
    """Body-frame velocity (m/s, FRD) of the body point r_b: v_b + omega_b x r_b (Fossen eq. 2.24)."""
    return nu_b[:3] + frames.cross3(nu_b[3:], np.asarray(r_b, float))


def dvl_velocity_b(truth: TruthSample, bottom_lock: bool, r_b=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Velocity the DVL at r_b measures (FRD): over ground, v_b + omega_b x r_b, with bottom lock;
    relative to the water, v_b + omega_b x r_b - R_nb^T v_c_n, in water-track mode."""
    v_b = point_velocity_b(truth.nu_b, r_b)
    return v_b if bottom_lock else v_b - truth.R_nb.T @ truth.v_c_n


def bottom_lock(truth: TruthSample, spec: DvlSpec, outage: bool) -> bool:
    """Bottom lock: the seabed within [altitude_min, altitude_max] below the DVL (vertical
    distance) and no scripted outage."""
    if outage or truth.seabed_depth is None:
        return False
    altitude = truth.seabed_depth - point_position_n(truth.eta_n, spec.position)[2]
    return spec.altitude_min <= altitude <= spec.altitude_max


def usbl_latency(slant_range_m: float, spec: UsblSpec) -> float:
    """Time (s) from a USBL fix's t_valid to its reading: the processing latency plus the ping's
    round trip, 2 x slant range / sound speed."""
    return spec.latency + 2.0 * slant_range_m / spec.sound_speed


def usbl_sigma(slant_range_m: float, spec: UsblSpec) -> float:
    """USBL position noise std per axis (m): max(floor, fraction x slant range)."""
    return max(spec.noise_floor, spec.noise_fraction * slant_range_m)


class _Noise:
    """White noise plus a random-walk bias on ``n`` channels, from one generator."""

    def __init__(self, rng: np.random.Generator, n: int, bias_sigma, bias_random_walk):
        self.rng = rng
        self.rw = np.broadcast_to(np.asarray(bias_random_walk, dtype=float), (n,))
        self.bias = self.rng.normal(0.0, 1.0, n) * np.asarray(bias_sigma, dtype=float)

    def apply(self, truth: np.ndarray, white_sigma: np.ndarray, dt: float) -> np.ndarray:
        """truth + bias + white noise; the bias first walks over dt (s)."""
        self.bias = self.bias + self.rw * math.sqrt(dt) * self.rng.normal(0.0, 1.0, self.bias.shape)
        return truth + self.bias + white_sigma * self.rng.normal(0.0, 1.0, self.bias.shape)


class _Schedule:
    """Sample times at ``rate`` (Hz), at most once per call (per control step)."""

    def __init__(self, rate: float):
        self.period = 1.0 / rate
        self.next = 0.0
        self.last: float | None = None

    def due(self, t: float) -> float | None:
        """The interval since the last sample (s) when a sample is due at t, else None."""
        if t < self.next - 1e-9:
            return None
        dt = self.period if self.last is None else t - self.last
        self.last = t
        while self.next <= t + 1e-9:
            self.next += self.period
        return dt


class SensorSuite:
    """All of a vehicle's sensors, sampled at each control step from a :class:`TruthSample`.

    rho: water density (kg/m^3) and g: gravity (m/s^2) for the pressure sensor; fix_period: overrides the USBL rate
    (s between fixes); dvl_outages: ((start, end), ...) sim-time windows without bottom lock;
    noiseless: every noise and bias zero (for checks against the analytic values).
    """

    def __init__(self, spec: SensorSuiteSpec, *, seed: int, rho: float, g: float, fix_period: float | None = None,
                 dvl_outages: tuple = (), noiseless: bool = False):
        self.spec, self.rho, self.g, self.noiseless = spec, rho, g, noiseless
        self.dvl_outages = tuple(dvl_outages)
        k = 0.0 if noiseless else 1.0
        rng = {name: np.random.default_rng([seed, idx]) for name, idx in SENSOR_INDEX.items()}
        imu = spec.imu
        self._imu = _Noise(rng["imu"], 6, k * np.repeat([imu.accel_bias_sigma, imu.gyro_bias_sigma], 3),
                           k * np.repeat([imu.accel_bias_random_walk, imu.gyro_bias_random_walk], 3))
        self._imu_density = k * np.repeat([imu.accel_noise_density, imu.gyro_noise_density], 3)
        self._imu_range = np.repeat([imu.accel_range, imu.gyro_range], 3)
        self._compass = self._scalar_noise(rng["compass"], spec.compass, 1, k)
        self._pressure = self._scalar_noise(rng["pressure"], spec.pressure, 1, k)
        self._dvl = _Noise(rng["dvl"], 3, k * spec.dvl.bias_sigma, k * spec.dvl.bias_random_walk)
        self._dvl_water = _Noise(rng["dvl_water"], 3, k * spec.dvl.bias_sigma, k * spec.dvl.bias_random_walk)
        self._usbl = _Noise(rng["usbl"], 3, 0.0, 0.0)
        self._gps = _Noise(rng["gps"], 2, 0.0, 0.0)
        usbl_rate = spec.usbl.rate if fix_period is None else 1.0 / fix_period
        self._schedules = {"imu": _Schedule(imu.rate), "compass": _Schedule(spec.compass.rate),
                           "pressure": _Schedule(spec.pressure.rate), "dvl": _Schedule(spec.dvl.rate),
                           "usbl": _Schedule(usbl_rate), "gps": _Schedule(spec.gps.rate),
                           "dvl_water": _Schedule(spec.dvl.rate)}
        self._k = k
        self._pending: list[Measurement] = []

    @staticmethod
    def _scalar_noise(rng, spec: ScalarSpec, n: int, k: float) -> _Noise:
        return _Noise(rng, n, k * spec.bias_sigma, k * spec.bias_random_walk)

    @property
    def compass_bias(self) -> float:
        """The compass's present heading bias (rad): the truth the filter's b_psi estimates."""
        return float(self._compass.bias[0])

    def in_outage(self, t: float) -> bool:
        """True within one of the scripted DVL outage windows."""
        return any(a <= t < b for a, b in self.dvl_outages)

    def sample(self, truth: TruthSample) -> list[Measurement]:
        """Sample every sensor due at truth.t; return the readings delivered by then, oldest first."""
        for name in SENSOR_INDEX:
            dt = self._schedules[name].due(truth.t)
            if dt is not None:
                m = self.read(name, truth, dt)
                if m is not None:
                    self._pending.append(m)
        ready = [m for m in self._pending if m.t_delivered <= truth.t + 1e-9]
        self._pending = [m for m in self._pending if m.t_delivered > truth.t + 1e-9]
        return sorted(ready, key=lambda m: m.t_valid)

    def read(self, name: str, truth: TruthSample, dt: float) -> Measurement | None:
        """One reading of sensor ``name`` now, ``dt`` (s) after its last, whatever its schedule
        (None where it gives none: a dropped DVL ping, a GPS under water, a USBL out of range)."""
        return {"imu": self._read_imu, "compass": self._read_compass, "pressure": self._read_pressure,
                "dvl": self._read_dvl, "usbl": self._read_usbl, "gps": self._read_gps,
                "dvl_water": self._read_dvl_water}[name](truth, dt)

    def _read_imu(self, truth: TruthSample, dt: float) -> Measurement:
        s: ImuSpec = self.spec.imu
        sigma = self._imu_density / math.sqrt(dt)
        value = np.clip(self._imu.apply(np.concatenate([truth.f_b, truth.nu_b[3:]]), sigma, dt),
                        -self._imu_range, self._imu_range)
        return Measurement("imu", truth.t, truth.t + s.latency, value, sigma)

    def _read_compass(self, truth: TruthSample, dt: float) -> Measurement:
        s = self.spec.compass
        sigma = np.array([self._k * s.noise_sigma])
        psi = frames.wrap_angle(self._compass.apply(truth.eta_n[5:6], sigma, dt))
        return Measurement("compass", truth.t, truth.t + s.latency, np.asarray(psi, dtype=float), sigma)

    def _read_pressure(self, truth: TruthSample, dt: float) -> Measurement:
        s = self.spec.pressure
        sigma = np.array([self._k * s.noise_sigma])
        z = point_position_n(truth.eta_n, s.position)[2]
        p = self._pressure.apply(np.array([pressure_from_depth(z, self.rho, self.g)]), sigma, dt)
        p = np.clip(p, s.range_min, s.range_max)
        depth = depth_from_pressure(float(p[0]), self.rho, self.g)
        sigma_depth = depth_from_pressure(float(sigma[0]), self.rho, self.g)
        return Measurement("pressure", truth.t, truth.t + s.latency, np.array([p[0], depth]),
                           np.array([sigma[0], sigma_depth]))

    def _read_dvl(self, truth: TruthSample, dt: float) -> Measurement | None:
        s = self.spec.dvl
        lock = bottom_lock(truth, s, self.in_outage(truth.t))
        if not lock and s.no_bottom == "drop":
            return None
        sigma = np.full(3, self._k * s.noise_sigma)
        v = np.clip(self._dvl.apply(dvl_velocity_b(truth, lock, s.position), sigma, dt), -s.max_speed, s.max_speed)
        return Measurement("dvl", truth.t, truth.t + s.latency, v, sigma, "bottom" if lock else "water")

    def _read_dvl_water(self, truth: TruthSample, dt: float) -> Measurement | None:
        """A dual-mode DVL's water-track reading of a ping with bottom lock (None without lock,
        where the "dvl" reading itself is the water track, or without dual_mode)."""
        s = self.spec.dvl
        if not s.dual_mode or not bottom_lock(truth, s, self.in_outage(truth.t)):
            return None
        sigma = np.full(3, self._k * s.noise_sigma)
        v = np.clip(self._dvl_water.apply(dvl_velocity_b(truth, False, s.position), sigma, dt), -s.max_speed,
                    s.max_speed)
        return Measurement("dvl", truth.t, truth.t + s.latency, v, sigma, "water")

    def _read_usbl(self, truth: TruthSample, dt: float) -> Measurement | None:
        s = self.spec.usbl
        p_n = point_position_n(truth.eta_n, s.position)
        slant = float(np.linalg.norm(p_n - np.asarray(s.transceiver_position)))
        if slant > s.max_range:
            return None
        sigma = np.full(3, self._k * usbl_sigma(slant, s))
        p = self._usbl.apply(p_n, sigma, dt)
        return Measurement("usbl", truth.t, truth.t + usbl_latency(slant, s), p, sigma)

    def _read_gps(self, truth: TruthSample, dt: float) -> Measurement | None:
        s: GpsSpec = self.spec.gps
        p_n = point_position_n(truth.eta_n, s.position)
        if p_n[2] > s.max_depth:
            return None
        sigma = np.full(2, self._k * s.noise_sigma)
        return Measurement("gps", truth.t, truth.t + s.latency, self._gps.apply(p_n[:2], sigma, dt), sigma)
