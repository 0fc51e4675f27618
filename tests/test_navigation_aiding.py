"""Navigation aiding: sensors at their mounting positions, the filter's measurement models (lever
arms, water track against the current, compass bias), the current estimated and used while bottom
lock is lost, and the fusion of delayed readings at their own time.

Synthetic runs drive the sensor suite and the filter directly with an analytic truth (a straight
or circular track at constant depth), so each expected value is known in closed form. Tolerances
are derived in each test's docstring.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from uwsim.dynamics import frames
from uwsim.errors import ConfigError
from uwsim.navigation.ekf import (N_ERR, ErrorStateEkf, FilterNoise, LeverArms, Nominal, current_random_walk,
                                  exp_so3)
from uwsim.navigation.loop import max_lag_s
from uwsim.navigation.sensors import Measurement, SensorSuite, TruthSample, specific_force_b
from uwsim.navigation.specs import load_sensor_specs

G = 9.81
RHO = 1025.0
R_DVL = (0.3, -0.12, 0.2)
R_PRESSURE = (-0.35, 0.05, -0.04)
R_USBL = (-0.25, 0.02, -0.075)
R_GPS = (0.1, 0.0, -0.2)


def _spec_with_positions():
    """The LAUV's suite with each aiding sensor off the body axis (all three lever-arm components)."""
    s = load_sensor_specs("lauv")
    return dataclasses.replace(s, pressure=dataclasses.replace(s.pressure, position=R_PRESSURE),
                               dvl=dataclasses.replace(s.dvl, position=R_DVL),
                               usbl=dataclasses.replace(s.usbl, position=R_USBL),
                               gps=dataclasses.replace(s.gps, position=R_GPS))


def _rotating_truth(v_c_n=(0.3, -0.2, 0.05)) -> TruthSample:
    eta = np.array([3.0, -4.0, 12.0, 0.2, -0.3, 1.1])
    nu = np.array([1.2, 0.15, -0.08, 0.25, -0.4, 0.6])
    R = frames.rotation_from_euler(*eta[3:])
    return TruthSample(0.0, eta, nu, specific_force_b(R, nu, np.zeros(6), G), np.array(v_c_n), 50.0)


def _cross_by_components(w, r):
    """omega x r written out component by component (independent of frames.cross3)."""
    return np.array([w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0]])


def test_sensors_at_lever_arms_read_the_motion_of_their_point():
    """Noiseless suite, every aiding sensor off the body origin, the body turning at
    omega = (0.25, -0.4, 0.6) rad/s in a 3-D current: the DVL with bottom lock reads v + omega x r,
    in water track v + omega x r - R^T v_c; the depth is that of the sensor, z + (R r)_z with R's
    third row (-s_theta, c_theta s_phi, c_theta c_phi) (Fossen eq. 2.18); the USBL the
    transponder's NED position p + R r and the GPS its antenna's. Double-precision evaluations of
    the same few products: 1e-12."""
    spec = _spec_with_positions()
    truth = _rotating_truth()
    suite = SensorSuite(spec, seed=1, rho=RHO, g=G, noiseless=True)
    v, w = truth.nu_b[:3], truth.nu_b[3:]
    R = truth.R_nb
    bottom = suite.read("dvl", truth, 0.2)
    assert bottom.mode == "bottom"
    expected = v + _cross_by_components(w, R_DVL)
    np.testing.assert_allclose(bottom.value, expected, atol=1e-12)
    assert np.linalg.norm(expected - v) > 0.1  # the lever-arm term matters here
    water = suite.read("dvl_water", truth, 0.2)
    assert (water.sensor, water.mode) == ("dvl", "water")
    np.testing.assert_allclose(water.value, expected - R.T @ truth.v_c_n, atol=1e-12)
    suite.dvl_outages = ((0.0, 1.0),)
    assert suite.read("dvl_water", truth, 0.2) is None  # without lock the "dvl" reading is the water track
    np.testing.assert_allclose(suite.read("dvl", truth, 0.2).value, expected - R.T @ truth.v_c_n, atol=1e-12)
    phi, theta = truth.eta_n[3:5]
    third_row = np.array([-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)])
    depth = suite.read("pressure", truth, 0.1).value[1]
    assert depth == pytest.approx(truth.eta_n[2] + third_row @ R_PRESSURE, abs=1e-12)
    np.testing.assert_allclose(suite.read("usbl", truth, 1.0).value, truth.eta_n[:3] + R @ R_USBL, atol=1e-12)
    surfaced = dataclasses.replace(truth, eta_n=np.r_[truth.eta_n[:2], 0.1, truth.eta_n[3:]])
    gps = suite.read("gps", surfaced, 1.0)
    np.testing.assert_allclose(gps.value, surfaced.eta_n[:2] + (R @ R_GPS)[:2], atol=1e-12)


def _filter(spec, levers: LeverArms | None = None, current_q=0.0, **kw) -> ErrorStateEkf:
    """The filter as a run builds it: the sensors' positions from the spec, the IMU at the origin."""
    levers = LeverArms.from_specs(spec, (0.0, 0.0, 0.0)) if levers is None else levers
    return ErrorStateEkf(FilterNoise.from_specs(spec, RHO, G, current_q=current_q), G, levers, **kw)


def _oracle(spec, current_q=0.0, **kw) -> "_OracleEkf":
    """_OracleEkf (below) built as :func:`_filter` builds the filter."""
    return _OracleEkf(FilterNoise.from_specs(spec, RHO, G, current_q=current_q), G,
                      LeverArms.from_specs(spec, (0.0, 0.0, 0.0)), **kw)


def test_measurement_jacobians_match_central_differences():
    """Each aiding model's H (lever arms from an IMU that is itself off the origin, water track
    against the current, compass bias) against central differences of h(x (+) dx) with step
    1e-6 in each of the 18 error components: truncation O(h^2) ~ 1e-12, round-off ~1e-16 / 1e-6
    = 1e-10, so 1e-8."""
    spec = _spec_with_positions()
    levers = LeverArms.from_specs(spec, (0.05, -0.02, 0.03))
    ekf = _filter(spec, levers)
    x = Nominal(np.array([3.0, -4.0, 12.0]), np.array([1.0, 0.4, -0.1]), frames.rotation_from_euler(0.2, -0.3, 1.1),
                np.array([0.01, -0.02, 0.005]), np.array([1e-3, -2e-3, 5e-4]), np.array([0.3, -0.2]), 0.02,
                np.array([0.25, -0.4, 0.6]))
    readings = [Measurement("compass", 0, 0, np.zeros(1), np.zeros(1)),
                Measurement("pressure", 0, 0, np.zeros(2), np.zeros(2)),
                Measurement("dvl", 0, 0, np.zeros(3), np.zeros(3), "bottom"),
                Measurement("dvl", 0, 0, np.zeros(3), np.zeros(3), "water"),
                Measurement("usbl", 0, 0, np.zeros(3), np.full(3, 0.1)),
                Measurement("gps", 0, 0, np.zeros(2), np.full(2, 1.0))]
    h = 1e-6
    for m in readings:
        innovation, H, _ = ekf.measurement_model(m, x)
        numeric = np.column_stack([
            (ekf.measurement_model(m, x.injected(-h * e))[0] - ekf.measurement_model(m, x.injected(h * e))[0]) / (2 * h)
            for e in np.eye(18)])  # h(x) = z - innovation
        np.testing.assert_allclose(H, numeric, atol=1e-8, err_msg=f"{m.sensor} {m.mode}")
        assert np.any(H[:, 6:9] != 0.0)  # every model depends on the attitude here (lever arms)


def _circle_truth(t: float, speed=1.5, radius=40.0, depth=11.0, v_c_n=(0.0, 0.0, 0.0)) -> TruthSample:
    """Level circle at constant speed and depth, turning right: psi = speed t / radius."""
    r = speed / radius
    psi = r * t
    eta = np.array([radius * math.sin(psi), radius * (1.0 - math.cos(psi)), depth, 0.0, 0.0, psi])
    nu = np.array([speed, 0.0, 0.0, 0.0, 0.0, r])
    R = frames.rotation_from_euler(0.0, 0.0, psi)
    return TruthSample(t, eta, nu, specific_force_b(R, nu, np.zeros(6), G), np.asarray(v_c_n, float), 30.0)


def _fly(truths, suite, ekf, sigma_p=1.0, sigma_v=0.05, seed=0):
    """Feed a truth sequence (control steps) through the suite into the filter, started at the
    first truth plus an error drawn from its prior; returns the truth and estimate at each step."""
    rng = np.random.default_rng([seed, 7])
    t0 = truths[0]
    R0 = t0.R_nb
    s_att = np.array([1e-3, 1e-3, 0.0087])
    ekf.initialize(t0.t, t0.eta_n[:3] + sigma_p * rng.normal(size=3), R0 @ t0.nu_b[:3] + sigma_v * rng.normal(size=3),
                   R0 @ exp_so3(s_att * rng.normal(size=3)), sigma_p, sigma_v, s_att)
    out = []
    for truth in truths:
        for m in suite.sample(truth):
            ekf.process(m)
        out.append((truth, ekf.x, ekf.P.copy()))
    return out


def test_filter_estimates_a_constant_current_and_dead_reckons_with_it():
    """LAUV's suite (dual-mode DVL, compass with its 1 deg turn-on bias) on a 40 m circle at
    1.5 m/s in a constant current (0.3, -0.2) m/s, no position fix, q_c = 0 (a constant current:
    :func:`current_random_walk`). With bottom lock for 60 s each ping gives over-ground and
    through-water velocity, whose difference is R^T v_c: the current's std falls from its 0.5 m/s
    prior below 0.02 m/s (one ping pair has std sqrt(2) 0.01 m/s per axis; the heading's
    uncertainty adds |v_c| sigma_psi, below 0.36 x 0.0175 = 6e-3 m/s) and its error lies inside
    the 99.9 % region of chi2(2) (13.8). Then 60 s without bottom lock: on water track plus the
    estimated current the horizontal position error grows less than on the IMU alone
    (fuse_water_track=False, same readings), whose velocity error is no longer bounded; in both
    the final horizontal error lies inside the filter's own 99.9 % region (chi2(2) = 13.8)."""
    spec = load_sensor_specs("lauv")
    v_c = (0.3, -0.2, 0.0)
    truths = [_circle_truth(0.1 * k, v_c_n=v_c) for k in range(1201)]
    growth = {}
    for fuse in (True, False):
        suite = SensorSuite(spec, seed=5, rho=RHO, g=G, fix_period=1e6, dvl_outages=((60.0, 200.0),))
        ekf = _filter(spec, fuse_water_track=fuse)
        run = _fly(truths, suite, ekf, sigma_p=0.1, seed=5)
        truth, x, P = run[600]
        e_c = np.asarray(v_c[:2]) - x.v_c_ne
        if fuse:
            assert np.sqrt(np.diag(P)[15:17]).max() < 0.02, np.sqrt(np.diag(P)[15:17])
            assert e_c @ np.linalg.solve(P[15:17, 15:17], e_c) <= chi2.ppf(0.999, 2), (e_c, P[15:17, 15:17])
        e_start = np.linalg.norm(run[600][0].eta_n[:2] - run[600][1].p_n[:2])
        truth, x, P = run[-1]
        e_p = truth.eta_n[:2] - x.p_n[:2]
        growth[fuse] = np.linalg.norm(e_p) - e_start
        assert e_p @ np.linalg.solve(P[0:2, 0:2], e_p) <= chi2.ppf(0.999, 2), (fuse, e_p, P[0:2, 0:2])
    assert growth[True] < growth[False], growth


def _accelerating_truth(t: float, a=0.05, u0=0.5, psi=0.7, depth=11.0) -> TruthSample:
    """Straight, level track with constant surge acceleration a (m/s^2) from u0 (m/s) at heading psi."""
    u = u0 + a * t
    s = u0 * t + 0.5 * a * t ** 2
    eta = np.array([s * math.cos(psi), s * math.sin(psi), depth, 0.0, 0.0, psi])
    nu = np.array([u, 0.0, 0.0, 0.0, 0.0, 0.0])
    R = frames.rotation_from_euler(0.0, 0.0, psi)
    return TruthSample(t, eta, nu, specific_force_b(R, nu, np.array([a, 0, 0, 0, 0, 0]), G), np.zeros(3), 30.0)


def test_latency_compensation_removes_the_lag_bias_of_the_dvl():
    """DVL latency 0.4 s, surge acceleration a = 0.05 m/s^2, seed 9, 40 s. The suite delivers a
    reading at the first 0.1 s step at or after t_valid + 0.4 s, and the step's readings are
    fused before its IMU reading propagates the filter, so a reading meets the filter
    L = 0.4 - 0.1 = 0.3 s after its time. Taken as valid then, a reading of v(t - L) is compared
    with the estimate of v(t): the IMU's propagation is unbiased, so the mean velocity error e
    settles where the mean innovation v(t - L) - (v(t) + e) = -a L - e vanishes, e = -a L =
    -0.015 m/s, whatever the gain. Fused at its own time the innovation's mean is -e and e
    settles at 0. Over the last 20 s (100 DVL readings of std 0.01 m/s: the noise of the mean
    error is ~1e-3 m/s) the mean along-track velocity error must be within 0.25 a L of -a L
    without compensation and within 0.25 a L of 0 with it."""
    spec = load_sensor_specs("lauv")
    spec = dataclasses.replace(spec, dvl=dataclasses.replace(spec.dvl, latency=0.4))
    a, L = 0.05, 0.3
    truths = [_accelerating_truth(0.1 * k, a=a) for k in range(401)]
    mean_error = {}
    for compensate in (True, False):
        suite = SensorSuite(spec, seed=9, rho=RHO, g=G, fix_period=1e6)
        ekf = _filter(spec, history_s=1.0, compensate_latency=compensate)
        run = _fly(truths, suite, ekf, sigma_p=0.1, sigma_v=0.05, seed=9)
        along = np.array([math.cos(0.7), math.sin(0.7), 0.0])
        errors = [(x.v_n - truth.R_nb @ truth.nu_b[:3]) @ along for truth, x, _ in run[200:]]
        mean_error[compensate] = float(np.mean(errors))
    assert abs(mean_error[True]) <= 0.25 * a * L, mean_error
    assert abs(mean_error[False] + a * L) <= 0.25 * a * L, mean_error


def test_delayed_reading_beyond_the_history_is_an_error():
    """A reading older than the filter's history names its lag and the history kept."""
    spec = load_sensor_specs("lauv")
    ekf = _filter(spec, history_s=0.5)
    truths = [_accelerating_truth(0.1 * k) for k in range(11)]
    _fly(truths, SensorSuite(spec, seed=1, rho=RHO, g=G), ekf)
    with pytest.raises(ValueError, match="beyond the filter's history of 0.500 s"):
        ekf.process(Measurement("compass", 0.2, 1.0, np.zeros(1), np.zeros(1)))


def test_current_random_walk_from_the_scenario_current():
    """q_c by hand for each current type (ekf.current_random_walk's derivation): Gauss-Markov
    2 s_V^2 / tau_V + (V^2 + s_V^2) 2 s_b^2 / tau_b, tidal (2 pi |A| / T)^2 T / 2, none 0; a jet
    is refused with a ConfigError naming current.type."""
    from uwsim.app.scenario import CurrentSpec, GaussMarkovSpec

    gm = CurrentSpec(type="gauss_markov", speed=GaussMarkovSpec(0.25, 0.05, 300.0),
                     direction_deg=GaussMarkovSpec(60.0, 10.0, 300.0))
    expected = 2 * 0.05 ** 2 / 300 + (0.25 ** 2 + 0.05 ** 2) * 2 * math.radians(10.0) ** 2 / 300
    assert current_random_walk(gm) == pytest.approx(expected, rel=1e-12)
    tidal = CurrentSpec(type="tidal", amplitude=(0.3, 0.4, 0.0), period=600.0)
    assert current_random_walk(tidal) == pytest.approx((2 * math.pi * 0.5 / 600) ** 2 * 300, rel=1e-12)
    assert current_random_walk(CurrentSpec()) == 0.0
    with pytest.raises(ConfigError) as exc:
        current_random_walk(CurrentSpec(type="jet"))
    assert exc.value.field == "current.type"


def test_imu_off_the_origin_reads_the_lever_arm_terms_and_the_filter_reports_the_origin(tmp_path):
    """The LAUV with its imu site moved to r = (0.2, -0.05, 0.03) m (FRD; FLU in the MJCF), moving,
    turning and accelerating: MuJoCo's accelerometer at the site reads the origin's specific force
    plus omega' x r + omega x (omega x r) (rigid-body kinematics; Farrell 2008, eq. 11.28), same
    kinematics in two codes: 1e-9 m/s^2. A filter started at that point's true position and
    velocity (p + R r, R (v + omega x r)) reports the body origin's eta and nu back: exact
    arithmetic of the same products, 1e-12."""
    import shutil

    import mujoco

    from uwsim.catalog import vehicle_dir
    from uwsim.navigation.truth import forwarded, imu_position_b, truth_sample
    from uwsim.plant.simulator import Simulator

    folder = tmp_path / "lauv_imu_aft"
    shutil.copytree(vehicle_dir("lauv"), folder)
    xml = (folder / "lauv.xml").read_text()
    assert '<site name="imu" pos="0 0 0"' in xml
    (folder / "lauv.xml").write_text(xml.replace('<site name="imu" pos="0 0 0"', '<site name="imu" pos="0.2 0.05 -0.03"'))
    sim = Simulator(str(folder), dt=0.01)
    r = imu_position_b(sim.model, "imu", "lauv.xml")
    np.testing.assert_allclose(r, [0.2, -0.05, 0.03], atol=1e-15)
    sim.reset([0, 0, 11, 0.1, 0.05, 0.3], [1.5, 0.1, 0.05, 0.2, -0.3, 0.4])
    sim.apply_body_wrench([5, 1, 2, 0.5, 0.8, -0.6])
    sim.step(7)
    truth = truth_sample(sim, None)
    with forwarded(sim, mujoco.MjData(sim.model)):
        nu, nu_dot, R = sim.nu, sim.acceleration_b, sim.R_nb
    w, w_dot = nu[3:], nu_dot[3:]
    expected = (specific_force_b(R, nu, nu_dot, sim.params.g) + _cross_by_components(w_dot, r)
                + _cross_by_components(w, _cross_by_components(w, r)))
    np.testing.assert_allclose(truth.f_b, expected, atol=1e-9)
    assert np.linalg.norm(expected - specific_force_b(R, nu, nu_dot, sim.params.g)) > 0.01  # the terms matter

    spec = load_sensor_specs("lauv")
    ekf = _filter(spec, LeverArms.from_specs(spec, r))
    R_t = truth.R_nb
    ekf.initialize(0.0, truth.eta_n[:3] + R_t @ r, R_t @ (truth.nu_b[:3] + _cross_by_components(truth.nu_b[3:], r)),
                   R_t, 1.0, 0.1, np.full(3, 0.01))
    ekf.propagate(0.0, np.concatenate([truth.f_b, truth.nu_b[3:]]))  # sets the rate, no time passes
    eta_hat, nu_hat = ekf.eta_nu()
    np.testing.assert_allclose(eta_hat, truth.eta_n, atol=1e-12)
    np.testing.assert_allclose(nu_hat, truth.nu_b, atol=1e-12)


class _OracleEkf(ErrorStateEkf):
    """The filter with its latency history kept as it was before the running products: each
    entry [t_j, x_j, Phi(t, t_j)^-1, c_j] with Phi^-1 multiplied by F^-1 at every IMU step and
    Phi^-1 dx added to every c_j at every update (O(history) per step). Only the history's
    bookkeeping is its own (entries, carrying, state_at); mechanization and Kalman algebra are
    the filter's, not under test here."""

    def _entry(self) -> list:
        return [self.t, self.x, np.eye(N_ERR), np.zeros(N_ERR)]

    def _carry_transition(self, F: np.ndarray) -> None:
        F_inv = np.linalg.inv(F)
        for entry in self._history:
            entry[2] = entry[2] @ F_inv

    def _carry_correction(self, dx: np.ndarray) -> None:
        for entry in self._history:
            entry[3] += entry[2] @ dx

    def _reanchor(self) -> None:  # the per-entry history has no anchor
        pass

    def state_at(self, t_valid: float):
        if t_valid >= self.t - 1e-9:
            return self.x, np.eye(N_ERR)
        for t_j, x_j, phi_inv, c_j in reversed(self._history):
            if t_j <= t_valid + 1e-9:
                return x_j.injected(c_j), phi_inv
        raise ValueError("beyond the filter's history")


def _nominal_vector(x: Nominal) -> np.ndarray:
    return np.concatenate([x.p_n, x.v_n, x.R_nb.ravel(), x.b_a, x.b_g, x.v_c_ne, [x.b_psi], x.omega_b])


def test_running_product_history_matches_the_per_entry_history():
    """The filter's latency history (running products A, C and correction sum S, re-anchored every
    history_s; ekf module doc) against _OracleEkf, the per-entry algorithm it replaced, on one
    reading sequence: LAUV suite (lever arms off the axis), 40 m circle at 1.5 m/s, control and IMU
    at 100 Hz for 60 s (6000 IMU steps), a USBL fix every 2 s, history_s = 1.64 s (max_lag_s at
    0.01 s: ~165 entries, the anchor moved 36 times), one IMU reading repeated (dt = 0 path). The
    estimates and covariances are compared at every step and state_at at lags 0.003 ... 0.99
    history_s every 0.1 s.

    Tolerance: both form the same products in another order. An 18x18 product A B rounds by
    <= 18 eps |A| |B| (eps = 2.2e-16). The oracle's Phi^-1 is a chain of <= 165 products, ours
    A_j C is two chains of <= 165 each (each spans at most one window since the anchor was moved,
    so none of their norms exceeds that of a 1.64 s transition: ~30 in this run, the
    position-attitude block growing as g T^2 / 2) and one product that cancels them: relative to
    |Phi^-1| >= 1, <= 330 * 18 eps * 30^2 = 1.2e-9. A relative error d in H Phi^-1 changes each
    gain and correction by ~d relative, and the filter is stable (its gain damps a difference,
    it does not grow it), so the estimates (against their scales: 50 m, 1.5 m/s, rotation 1),
    the covariances (entrywise against sqrt(P_ii P_jj)) and the states state_at returns differ
    by as much: all within 2e-9. Without the re-anchoring the norms would grow as g t^2 / 2
    (1.8e4 at 60 s) and this bound would be lost."""
    spec = _spec_with_positions()
    history_s = max_lag_s(spec, 0.01)
    truths = [_circle_truth(0.01 * k, v_c_n=(0.2, 0.1, 0.0)) for k in range(6001)]
    suite = SensorSuite(spec, seed=4, rho=RHO, g=G, fix_period=2.0)
    readings = [suite.sample(truth) for truth in truths]
    imu = next(m for m in readings[3002] if m.sensor == "imu")  # repeated after the step's aiding updates: dt = 0
    readings[3002] = [imu] + [m for m in readings[3002] if m.sensor != "imu"] + [imu]
    assert len(readings[3002]) > 2  # (updates between the two, so a dt = 0 step that kept stale sums would show)
    new, old = _filter(spec, history_s=history_s), _oracle(spec, history_s=history_s)
    t0 = truths[0]
    for ekf in (new, old):
        ekf.initialize(0.0, t0.eta_n[:3] + 0.5, t0.R_nb @ t0.nu_b[:3] + 0.02, t0.R_nb @ exp_so3(np.full(3, 2e-3)),
                       1.0, 0.05, np.array([1e-3, 1e-3, 0.0087]))
    scale = np.concatenate([np.full(3, 50.0), np.full(3, 1.5), np.ones(9), np.full(3, 0.1), np.full(3, 0.01),
                            np.ones(2), [0.1], np.ones(3)])
    worst = {"x": 0.0, "P": 0.0, "phi": 0.0, "x_at": 0.0}
    n_fused = 0
    for k, step in enumerate(readings):
        for m in step:
            new.process(m)
            old.process(m)
            n_fused += m.sensor == "usbl"
        worst["x"] = max(worst["x"], np.max(np.abs(_nominal_vector(new.x) - _nominal_vector(old.x)) / scale))
        d = np.sqrt(np.diag(old.P))
        worst["P"] = max(worst["P"], np.max(np.abs(new.P - old.P) / np.outer(d, d)))
        if k % 10 == 0 and k * 0.01 > history_s:
            for lag in history_s * np.array([0.003, 0.06, 0.3, 0.6, 0.9, 0.99]):
                (x_new, phi_new), (x_old, phi_old) = new.state_at(new.t - lag), old.state_at(old.t - lag)
                worst["x_at"] = max(worst["x_at"],
                                    np.max(np.abs(_nominal_vector(x_new) - _nominal_vector(x_old)) / scale))
                worst["phi"] = max(worst["phi"], np.max(np.abs(phi_new - phi_old)) / np.max(np.abs(phi_old)))
    print("max differences:", worst, "usbl fixes:", n_fused)
    assert n_fused >= 25 and new.updates == old.updates
    assert new._t_anchor >= 60.0 - history_s  # the anchor moved along
    assert max(worst.values()) <= 2e-9, worst
