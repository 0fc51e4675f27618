"""Navigation within a run: sensors sampled at each control step from the true motion, the
filter updated with what reached the vehicle, and the controller's input chosen.

    truth (simulator) -> SensorSuite -> readings -> ErrorStateEkf -> estimate
    controller input = truth | estimate   ([navigation] controller_input)
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..dynamics import frames
from ..catalog import vehicle_dir
from .ekf import BPSI, VC, ErrorStateEkf, FilterNoise, LeverArms, current_random_walk, exp_so3
from .metrics import cross_track_errors, dead_reckoning_segments, drift_per_distance, nees_run_summary, rms
from .sensors import Measurement, SensorSuite, TruthSample, point_position_n, point_velocity_b, usbl_latency
from .specs import SensorSuiteSpec, load_sensor_specs
from .truth import check_imu_sensors, imu_position_b, seabed_depth_n, truth_sample

INITIAL_ERROR_STREAM = 7
"""Index of the generator drawing the filter's initial error: default_rng([seed, 7])."""


@dataclass
class NavigationStep:
    """What navigation produced at one control step (for the records and the metrics)."""

    t: float
    truth: TruthSample
    readings: list[Measurement]
    eta_hat: np.ndarray
    nu_hat: np.ndarray
    cov_eta_nu: np.ndarray  # 12x12
    nees: float
    aided_velocity: bool  # a bottom-lock DVL reading fused within the DVL's last sample period
    fixed: bool  # a USBL or GPS fix fused at this step


@dataclass(frozen=True)
class TrackRow:
    """What the metrics and the plot keep of one step (a few numbers, so memory stays small)."""

    t: float
    eta_true: np.ndarray
    eta_hat: np.ndarray
    sigma_eta: np.ndarray  # standard deviations of eta's six components
    aided_velocity: bool
    fixed: bool
    nees: float
    current: np.ndarray  # [estimate, std, truth] x [north, east] (m/s), 3x2
    compass_bias: np.ndarray  # [estimate, std, truth] (rad)


def initial_attitude_sigma(spec, g: float) -> np.ndarray:
    """Initial attitude std (rad): roll and pitch from levelling on the accelerometer (bias / g),
    yaw from the compass (its noise and bias)."""
    level = spec.imu.accel_bias_sigma / g
    yaw = float(np.hypot(spec.compass.noise_sigma, spec.compass.bias_sigma))
    return np.array([level, level, yaw])


def max_lag_s(spec: SensorSuiteSpec, control_dt: float) -> float:
    """The longest a reading can take from its t_valid to the filter (s): the largest latency
    (the USBL's plus its two-way travel time at max_range) plus one control step of waiting."""
    usbl = usbl_latency(spec.usbl.max_range, spec.usbl)
    return max(usbl, spec.imu.latency, spec.compass.latency, spec.pressure.latency, spec.dvl.latency,
               spec.gps.latency) + control_dt


class Navigation:
    """Sensors and filter of one run (``scenario.navigation`` set)."""

    def __init__(self, scenario, sim):
        nav = scenario.navigation
        self.spec = load_sensor_specs(scenario.vehicle)
        mjcf = str(vehicle_dir(scenario.vehicle) / f"{sim.params.body}.xml")
        check_imu_sensors(sim.model, mjcf)
        self.levers = LeverArms.from_specs(self.spec, imu_position_b(sim.model, self.spec.imu.site, mjcf))
        self.use_estimate = nav.controller_input == "estimate"
        self.seabed_depth = seabed_depth_n(sim.model)
        rho, g = sim.params.rho, sim.params.g
        self.g = g
        self.sensors = SensorSuite(self.spec, seed=scenario.seed, rho=rho, g=g, fix_period=nav.fix_period,
                                   dvl_outages=nav.dvl_outages)
        noise = FilterNoise.from_specs(self.spec, rho, g, current_random_walk(scenario.current),
                                       nav.initial_current_sigma)
        self.ekf = ErrorStateEkf(noise, g, self.levers, history_s=max_lag_s(self.spec, scenario.control.dt),
                                 compensate_latency=nav.latency_compensation, fuse_water_track=nav.fuse_water_track)
        self.sim = sim
        self._scratch = mujoco.MjData(sim.model)  # the state saved around each IMU forward pass
        self.seed = scenario.seed
        self.nav_spec = nav
        self.history: list[TrackRow] = []
        self._last_bottom_t = -np.inf
        self.last: NavigationStep | None = None

    def start(self) -> None:
        """Initialize the filter at the run's start: truth plus an error drawn from its prior."""
        truth = truth_sample(self.sim, self.seabed_depth, self._scratch)
        rng = np.random.default_rng([self.seed, INITIAL_ERROR_STREAM])
        sp, sv = self.nav_spec.initial_position_sigma, self.nav_spec.initial_velocity_sigma
        s_att = initial_attitude_sigma(self.spec, self.g)
        p_imu, v_imu, R_true = self.imu_point_truth(truth)
        self.ekf.initialize(truth.t, p_imu + sp * rng.normal(size=3), v_imu + sv * rng.normal(size=3),
                            R_true @ exp_so3(s_att * rng.normal(size=3)), sp, sv, s_att)

    def imu_point_truth(self, truth: TruthSample) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p_n, v_n, R_nb) of the IMU's point, the point the filter navigates."""
        R = truth.R_nb
        return (point_position_n(truth.eta_n, self.levers.imu), R @ point_velocity_b(truth.nu_b, self.levers.imu), R)

    def step(self) -> NavigationStep:
        """Sample the sensors now, update the filter and note the step."""
        truth = truth_sample(self.sim, self.seabed_depth, self._scratch)
        readings = self.sensors.sample(truth)
        before = dict(self.ekf.updates)
        for m in readings:
            self.ekf.process(m)
        if any(m.sensor == "dvl" and m.mode == "bottom" for m in readings):
            self._last_bottom_t = truth.t
        aided = truth.t - self._last_bottom_t <= 1.0 / self.spec.dvl.rate + 1e-9
        fixed = self.ekf.updates["usbl"] + self.ekf.updates["gps"] > before["usbl"] + before["gps"]
        eta_hat, nu_hat = self.ekf.eta_nu(truth.t)
        nees = (self.ekf.nees(*self.imu_point_truth(truth), truth.v_c_n[:2], self.sensors.compass_bias)
                if self.ekf.t == truth.t else float("nan"))
        step = NavigationStep(truth.t, truth, readings, eta_hat, nu_hat, self.ekf.eta_nu_covariance(), nees,
                              aided, fixed)
        x, sd = self.ekf.x, np.sqrt(np.diag(self.ekf.P))
        self.history.append(TrackRow(truth.t, truth.eta_n, eta_hat, np.sqrt(np.diag(step.cov_eta_nu)[:6]), aided,
                                     fixed, nees, np.array([x.v_c_ne, sd[VC], truth.v_c_n[:2]]),
                                     np.array([x.b_psi, sd[BPSI][0], self.sensors.compass_bias])))
        self.last = step
        return step

    def controller_input(self, eta: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(eta, nu) for the controller now: the truth given, or the estimate of the last step."""
        if not self.use_estimate or self.last is None:
            return eta, nu
        return self.last.eta_hat.copy(), self.last.nu_hat.copy()

    def nees_series(self) -> dict:
        """The NEES at each control step (None where the filter had not reached the step), for
        the run-averaged test over seeded runs (``uwsim.app.sweep``, ``metrics.nees_consistency``)."""
        return {"t": [s.t for s in self.history], "nees": [s.nees if np.isfinite(s.nees) else None
                                                           for s in self.history]}

    def final_estimates(self) -> dict:
        """The filter's current and compass-bias estimates at the last step, their standard
        deviations and the truths."""
        c, b = self.history[-1].current, np.degrees(self.history[-1].compass_bias)
        return {"current_estimate_ne_m_s": c[0].tolist(), "current_sigma_ne_m_s": c[1].tolist(),
                "current_true_ne_m_s": c[2].tolist(), "compass_bias_estimate_deg": float(b[0]),
                "compass_bias_sigma_deg": float(b[1]), "compass_bias_true_deg": float(b[2])}

    def metrics(self, mission_ne: np.ndarray | None) -> dict:
        """Summary metrics: estimate errors, dead-reckoning drift per distance, cross-track errors
        of the true and the estimated path against the mission's legs, NEES."""
        if not self.history:
            return {}
        h = self.history
        p_true = np.array([s.eta_true[:3] for s in h])
        p_hat = np.array([s.eta_hat[:3] for s in h])
        err = np.linalg.norm(p_hat - p_true, axis=1)
        err_h = np.linalg.norm(p_hat[:, :2] - p_true[:, :2], axis=1)
        psi_err = np.array([frames.wrap_angle(s.eta_hat[5] - s.eta_true[5]) for s in h])
        segments = dead_reckoning_segments(np.array([s.aided_velocity for s in h]), np.array([s.fixed for s in h]))
        drift = drift_per_distance(err_h, p_true, segments)
        out = {
            "controller_input": "estimate" if self.use_estimate else "truth",
            "position_error_rms_m": rms(err),
            "position_error_final_m": float(err[-1]),
            "position_error_max_m": float(err.max()),
            "horizontal_error_rms_m": rms(err_h),
            "heading_error_rms_deg": float(np.degrees(rms(psi_err))),
            "dead_reckoning": drift,
            "dead_reckoning_growth_per_distance_mean": (float(np.mean([d["growth_per_distance"] for d in drift]))
                                                        if drift else None),
            "nees": nees_run_summary([s.nees for s in h]),
            "fusions": dict(self.ekf.updates),
            **self.final_estimates(),
        }
        if mission_ne is not None and len(mission_ne) >= 2:
            xte_true = cross_track_errors(p_true[:, :2], mission_ne)
            xte_hat = cross_track_errors(p_hat[:, :2], mission_ne)
            out["cross_track_true_rms_m"] = rms(xte_true)
            out["cross_track_true_max_m"] = float(xte_true.max())
            out["cross_track_estimate_rms_m"] = rms(xte_hat)
            out["cross_track_estimate_max_m"] = float(xte_hat.max())
        return out
