"""Navigation: sensor models against analytic values, noise statistics within derived bounds,
the error-state EKF's consistency over seeded runs, and a scenario run on the estimate.

Tolerances are derived in each test's docstring. The seeded set for the NEES check runs through
the sweep machinery (sweeps/navigation_nees.toml, sequential executor).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from scipy.stats import chi2

from uwsim.dynamics import fossen, frames
from uwsim.errors import ConfigError
from uwsim.navigation.ekf import exp_so3, heading_jacobian, log_so3
from uwsim.navigation.metrics import cross_track_errors, dead_reckoning_segments
from uwsim.navigation.sensors import SensorSuite, TruthSample, specific_force_b
from uwsim.navigation.specs import load_sensor_specs
from uwsim.navigation.truth import forwarded, seabed_depth_n, truth_sample
from uwsim.plant.simulator import Simulator

VEHICLES = ("lauv", "odin", "bluerov2")


def _static_truth(t: float, eta=(0.0, 0.0, 10.0, 0.1, -0.2, 0.7), seabed=50.0) -> TruthSample:
    eta = np.array(eta, float)
    R = frames.rotation_from_euler(*eta[3:])
    return TruthSample(t, eta, np.zeros(6), -R.T @ np.array([0.0, 0.0, 9.81]), np.zeros(3), seabed)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_accelerometer_at_rest_reads_reaction_to_gravity(vehicle):
    """A vehicle held at rest (the restoring wrench cancelled, so nu' = 0) at roll 0.3, pitch
    -0.2, yaw 1.0 rad: MuJoCo's accelerometer at the imu site reads -R_nb^T g_n (FRD) and its
    gyro 0. Tolerance 1e-9 m/s^2: both are double-precision evaluations of the same rigid-body
    kinematics (measured ~1e-15)."""
    sim = Simulator(vehicle, dt=0.005)
    eta = np.array([0.0, 0.0, 10.0, 0.3, -0.2, 1.0])
    sim.reset(eta, np.zeros(6))
    R = frames.rotation_from_euler(*eta[3:])
    p = sim.params
    sim.apply_body_wrench(fossen.restoring_forces(p.W, p.B, p.r_g, p.r_b, R))  # holds off -g(eta)
    truth = truth_sample(sim, seabed_depth_n(sim.model))
    with forwarded(sim, mujoco.MjData(sim.model)):
        assert np.abs(sim.acceleration_b).max() < 1e-9  # the precondition: really at rest
    np.testing.assert_allclose(truth.f_b, -R.T @ np.array([0.0, 0.0, p.g]), atol=1e-9)
    np.testing.assert_allclose(truth.nu_b[3:], 0.0, atol=1e-12)


def test_accelerometer_in_motion_matches_kinematics():
    """Moving, turning and accelerating LAUV: MuJoCo's accelerometer (from its body accelerations)
    equals v_b' + omega x v_b - R^T g from uwsim's own nu' (qacc). Same kinematics in two codes:
    1e-9 m/s^2."""
    sim = Simulator("lauv", dt=0.01, current=[0.3, 0.1, 0.0])
    sim.reset([0, 0, 11, 0.1, 0.05, 0.3], [1.5, 0.1, 0.05, 0.02, 0.03, 0.1])
    sim.apply_body_wrench([5, 1, 2, 0.1, 0.2, 0.3])
    sim.step(7)
    truth = truth_sample(sim, None)
    with forwarded(sim, mujoco.MjData(sim.model)):  # nu' at this state (the step left its start's)
        expected = specific_force_b(sim.R_nb, sim.nu, sim.acceleration_b, sim.params.g)
        nu = sim.nu
    np.testing.assert_allclose(truth.f_b, expected, atol=1e-9)
    np.testing.assert_allclose(truth.nu_b, nu, atol=1e-12)


def test_noiseless_dvl_pressure_compass_gps_usbl_against_analytic():
    """Noiseless suite on an unpowered LAUV in a 0.5 m/s current: the DVL with bottom lock reads
    the velocity over ground (nu[:3], not nu_r[:3]); without lock (scripted outage) the velocity
    through the water (nu_r); the pressure depth is z with the vehicle's water density;
    the compass psi; USBL latency = processing + 2 range / c; no GPS below the surface, a GPS
    fix at it. Exact arithmetic of the same numbers: 1e-12."""
    sim = Simulator("lauv", dt=0.01, current=[0.5, -0.2, 0.0])
    sim.reset([3.0, 4.0, 12.0, 0, 0, 0.4], [1.0, 0, 0, 0, 0, 0])
    sim.step(20)
    spec = load_sensor_specs("lauv")
    origin = (0.0, 0.0, 0.0)  # every sensor at the body origin here (lever arms: test_navigation_aiding.py)
    spec = dataclasses.replace(spec, **{k: dataclasses.replace(getattr(spec, k), position=origin)
                                        for k in ("pressure", "dvl", "usbl", "gps")})
    suite = SensorSuite(spec, seed=1, rho=sim.params.rho, g=sim.params.g, dvl_outages=((1.0, 2.0),), noiseless=True)
    truth = truth_sample(sim, seabed_depth_n(sim.model))
    with forwarded(sim, mujoco.MjData(sim.model)):  # the velocities at this state's attitude
        nu, nu_r = sim.nu, sim.nu_r
    dvl = suite.read("dvl", truth, 0.2)
    assert dvl.mode == "bottom"
    np.testing.assert_allclose(dvl.value, nu[:3], atol=1e-12)
    assert np.linalg.norm(nu[:3] - nu_r[:3]) > 0.4  # over ground and through water differ
    suite.dvl_outages = ((0.0, 10.0),)
    water = suite.read("dvl", truth, 0.2)
    assert water.mode == "water"
    np.testing.assert_allclose(water.value, nu_r[:3], atol=1e-12)
    pressure = suite.read("pressure", truth, 0.1)
    assert pressure.value[1] == pytest.approx(truth.eta_n[2], abs=1e-12)
    assert pressure.value[0] == pytest.approx(sim.params.rho * sim.params.g * truth.eta_n[2], rel=1e-12)
    assert suite.read("compass", truth, 0.1).value[0] == pytest.approx(truth.eta_n[5], abs=1e-12)
    usbl = suite.read("usbl", truth, 1.0)
    slant = np.linalg.norm(truth.eta_n[:3])
    assert usbl.t_delivered - usbl.t_valid == pytest.approx(spec.usbl.latency + 2 * slant / 1500.0, abs=1e-12)
    np.testing.assert_allclose(usbl.value, truth.eta_n[:3], atol=1e-12)
    assert suite.read("gps", truth, 1.0) is None
    at_surface = dataclasses.replace(truth, eta_n=np.r_[truth.eta_n[:2], 0.0, truth.eta_n[3:]])
    np.testing.assert_allclose(suite.read("gps", at_surface, 1.0).value, truth.eta_n[:2], atol=1e-12)


def test_dvl_bottom_lock_follows_altitude_over_the_scene_seabed():
    """The LAUV scene's seabed plane is at 50 m depth: 1 m inside the DVL's altitude_max the reading
    is over ground ("bottom"), 1 m beyond it through the water ("water"), or none with
    no_bottom = "drop"."""
    spec = load_sensor_specs("lauv")
    assert seabed_depth_n(Simulator("lauv").model) == 50.0
    suite = SensorSuite(spec, seed=0, rho=1025.0, g=9.81, noiseless=True)
    near = _static_truth(0.0, eta=(0, 0, 50.0 - spec.dvl.altitude_max + 1.0, 0, 0, 0))
    far = _static_truth(0.0, eta=(0, 0, 50.0 - spec.dvl.altitude_max - 1.0, 0, 0, 0))
    assert suite.read("dvl", near, 0.2).mode == "bottom"
    assert suite.read("dvl", far, 0.2).mode == "water"
    dropping = SensorSuite(dataclasses.replace(spec, dvl=dataclasses.replace(spec.dvl, no_bottom="drop")),
                           seed=0, rho=1025.0, g=9.81)
    assert dropping.read("dvl", far, 0.2) is None


def test_same_seed_same_readings_other_seed_other_readings():
    """Readings are a function of the seed alone: bit-identical for one seed, different for another."""
    spec = load_sensor_specs("lauv")

    def readings(seed):
        suite = SensorSuite(spec, seed=seed, rho=1025.0, g=9.81)
        return np.concatenate([m.value for k in range(50) for m in suite.sample(_static_truth(0.1 * k))])

    a, b, c = readings(5), readings(5), readings(6)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def _chi2_sigma_interval(n_dof: int, sigma: float, p: float = 1e-4) -> tuple[float, float]:
    """Two-sided (1 - p) interval of a sample std with n_dof degrees of freedom:
    s^2 n_dof / sigma^2 ~ chi2(n_dof)."""
    lo, hi = chi2.ppf([p / 2, 1 - p / 2], n_dof)
    return sigma * math.sqrt(lo / n_dof), sigma * math.sqrt(hi / n_dof)


@pytest.mark.parametrize("name", ["compass", "pressure", "dvl", "usbl"])
def test_aiding_noise_std_within_chi_square_interval(name):
    """n = 4000 readings of a still vehicle, their mean removed (n - 1 dof): the sample std lies in
    the 1 - 1e-4 chi-square interval of the spec's sigma (for n = 4000 about +-6.5 %)."""
    spec = load_sensor_specs("lauv")
    suite = SensorSuite(spec, seed=11, rho=1025.0, g=9.81)
    truth = _static_truth(0.0)
    values = np.array([suite.read(name, truth, 0.1).value for _ in range(4000)])
    sigmas = suite.read(name, truth, 0.1).sigma
    for j in range(values.shape[1] if name != "pressure" else 1):  # pressure: the Pa reading
        lo, hi = _chi2_sigma_interval(len(values) - 1, sigmas[j])
        s = values[:, j].std(ddof=1)
        assert lo <= s <= hi, (name, j, s, lo, hi)


def test_imu_white_noise_std_within_chi_square_interval():
    """IMU at rest, 20000 readings at 100 Hz with the bias walk switched off and the turn-on bias
    removed by the mean: per axis std = density / sqrt(dt) within the 1 - 1e-4 chi-square
    interval (about +-2.9 % for n - 1 = 19999)."""
    spec = load_sensor_specs("lauv")
    imu = dataclasses.replace(spec.imu, accel_bias_random_walk=0.0, gyro_bias_random_walk=0.0)
    suite = SensorSuite(dataclasses.replace(spec, imu=imu), seed=2, rho=1025.0, g=9.81)
    truth = _static_truth(0.0)
    dt = 0.01
    x = np.array([suite.read("imu", truth, dt).value for _ in range(20000)])
    expected = np.repeat([imu.accel_noise_density, imu.gyro_noise_density], 3) / math.sqrt(dt)
    for j in range(6):
        lo, hi = _chi2_sigma_interval(len(x) - 1, expected[j])
        assert lo <= x[:, j].std(ddof=1) <= hi, (j, x[:, j].std(ddof=1), lo, hi)


def allan_deviation(rate: np.ndarray, dt: float, m: int) -> tuple[float, int]:
    """Non-overlapping Allan deviation at tau = m dt (IEEE Std 952, eq. C.3) and its number of
    cluster means M."""
    M = len(rate) // m
    means = rate[:M * m].reshape(M, m).mean(axis=1)
    return float(np.sqrt(0.5 * np.mean(np.diff(means) ** 2))), M


def test_gyro_allan_deviation_angle_random_walk_and_slope():
    """Gyro at rest, 60000 readings at 100 Hz (600 s), the full spec (bias walk on): the Allan
    deviation of white rate noise is N / sqrt(tau) (slope -1/2; the bias walk adds K sqrt(tau/3),
    below 0.2 % of it at tau = 6 s for these values).

    Bounds: for white noise, the M - 1 successive differences of non-overlapping cluster means
    are an MA(1) series (correlation -1/2), so sum d^2 has edf = 2 (M - 1) / 3 (Satterthwaite:
    2 E^2 / Var = 2 (2(M-1))^2 / (12 (M-1))). sigma_A(1 s) lies in its 1 - 1e-4 chi-square
    interval about N; the log-log slope between tau = 0.06 and 6 s has std
    sqrt(1/(2 edf_1) + 1/(2 edf_2)) / ln(100), and must be within 4 of those of -1/2."""
    spec = load_sensor_specs("lauv")
    suite = SensorSuite(spec, seed=4, rho=1025.0, g=9.81)
    truth = _static_truth(0.0)
    dt = 0.01
    g = np.array([suite.read("imu", truth, dt).value[5] for _ in range(60000)])
    N = spec.imu.gyro_noise_density
    adev1, M1 = allan_deviation(g, dt, 100)
    edf1 = 2 * (M1 - 1) / 3
    lo, hi = chi2.ppf([5e-5, 1 - 5e-5], edf1)
    assert N * math.sqrt(lo / edf1) <= adev1 <= N * math.sqrt(hi / edf1), (adev1, N)
    a_short, Ms = allan_deviation(g, dt, 6)
    a_long, Ml = allan_deviation(g, dt, 600)
    slope = math.log(a_long / a_short) / math.log(100.0)
    slope_sd = math.sqrt(1.5 / (2 * (Ms - 1)) + 1.5 / (2 * (Ml - 1))) / math.log(100.0)
    assert abs(slope + 0.5) <= 4 * slope_sd, (slope, slope_sd)


def test_so3_maps_and_heading_jacobian():
    """Exp and Log are inverse (1e-12); the heading Jacobian matches a central difference of
    psi(R Exp(d)) with step 1e-6 (error O(h^2) ~ 1e-12, round-off ~1e-10: 1e-8)."""
    R = frames.rotation_from_euler(0.2, -0.3, 2.0)
    phi = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(log_so3(exp_so3(phi)), phi, atol=1e-12)
    J = np.array([(frames.euler_from_rotation(R @ exp_so3(h))[2] - frames.euler_from_rotation(R @ exp_so3(-h))[2])
                  / 2e-6 for h in 1e-6 * np.eye(3)])
    np.testing.assert_allclose(heading_jacobian(R), J, atol=1e-8)


def test_metrics_cross_track_and_dead_reckoning_segments():
    """Cross-track distances to an L-shaped path by hand; stretches without aiding cut at fixes."""
    legs = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    np.testing.assert_allclose(cross_track_errors(np.array([[5.0, 2.0], [12.0, 5.0], [-3.0, -4.0]]), legs),
                               [2.0, 2.0, 5.0])
    aided = np.array([1, 1, 0, 0, 0, 0, 0, 1], bool)
    fixed = np.array([0, 0, 0, 0, 1, 0, 0, 0], bool)
    assert dead_reckoning_segments(aided, fixed) == [(2, 3), (4, 6)]


def test_sensor_spec_errors_name_file_and_field(tmp_path):
    """A bad sensors.toml gives a ConfigError naming the file and the field."""
    import shutil

    from uwsim.catalog import vehicle_dir

    folder = tmp_path / "myauv"
    shutil.copytree(vehicle_dir("lauv"), folder)
    text = (folder / "sensors.toml").read_text().replace("altitude_max = 50.0", "altitude_max = -1.0")
    (folder / "sensors.toml").write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_sensor_specs(str(folder))
    assert exc.value.file.endswith("sensors.toml") and exc.value.field == "dvl.altitude_max"
    (folder / "sensors.toml").unlink()
    with pytest.raises(ConfigError, match="declares no sensors"):
        load_sensor_specs(str(folder))


def test_filter_nees_within_chi_square_bounds_over_a_seeded_sweep(tmp_path):
    """Filter consistency (Bar-Shalom, Li, Kirubarajan 2001, sec. 5.4.2) through the sweep
    machinery: the shipped sweeps/navigation_nees.toml (lauv_dead_reckoning cut to 40 s, flown on
    the estimate; DVL outage 12-30 s, USBL fix every 15 s; replicates = 8: seeds 3..10, sensor
    noise, biases and the initial error all from the seed), run one after another in this process
    (workers = 1, no Ray). For a consistent filter 8 times the run-averaged 12-dof NEES at a
    step (position, velocity, attitude, horizontal current, compass bias) is chi2(96): its
    two-sided 99 % interval for the average is chi2.ppf([0.005, 0.995], 96) / 8 = [8.0, 16.9]. 1 % of the 400 steps would fall outside by chance and successive steps are
    correlated (outliers come in runs), so at least 95 % must be inside. The NEES over all runs and
    steps must lie within [0.5, 1.5] x 12 (a filter over- or under-confident by a factor 1.5 in
    variance fails). Each run's summary keeps its NEES series and its single-run summary."""
    import json
    import sys

    from uwsim.app.sweep import run_sweep

    result = run_sweep("navigation_nees", tmp_path, workers=1, progress=False)
    assert "ray" not in sys.modules or not sys.modules["ray"].is_initialized()  # the sequential executor
    assert [r["status"] for r in result.rows] == ["completed"] * 8 and [r["seed"] for r in result.rows] == list(range(3, 11))
    (nees,) = result.nees
    assert nees["runs"] == 8 and nees["steps"] == 400 and nees["dof"] == 12
    np.testing.assert_allclose(nees["interval_99"], chi2.ppf([0.005, 0.995], 96) / 8, rtol=1e-12)
    assert nees["fraction_inside_99"] >= 0.95, nees
    assert 0.5 * 12 <= nees["mean"] <= 1.5 * 12, nees["mean"]
    assert json.loads((tmp_path / "nees_consistency.json").read_text())[0]["fraction_inside_99"] == nees["fraction_inside_99"]
    assert tmp_path / "nees.png" in result.plots
    run = json.loads((tmp_path / "runs" / result.rows[0]["id"] / "summary.json").read_text())
    assert len(run["navigation_nees"]["nees"]) == 400
    single = run["metrics"]["navigation"]["nees"]
    np.testing.assert_allclose(single["interval_99"], chi2.ppf([0.005, 0.995], 12), rtol=1e-12)
    assert result.rows[0]["navigation.nees.fraction_inside_99"] == single["fraction_inside_99"]


def test_dead_reckoning_scenario_on_estimate_runs(tmp_path):
    """The shipped lauv_dead_reckoning scenario cut to 35 s (fixes at 0 and 30 s; its DVL outage
    starts at 40 s, so DVL and fixes both fuse) runs on the estimate, writes navigation.png and
    the navigation topics, and its position error stays under 3 m: the initial error is drawn
    with sigma 1 m per axis (its norm exceeds 3 sigma = 3 m with probability 2.9 %, chi with 3
    dof), and with the DVL locked and fixes at 0 and 30 s the filter's 3-sigma bound stays
    below 1 m after the first fix (measured error for seed 3: under 1.7 m)."""
    from mcap.reader import make_reader

    from uwsim.app.runner import run_scenario
    from uwsim.app.scenario import load_scenario

    sc = load_scenario("lauv_dead_reckoning").with_changes(duration=35.0)
    summary = run_scenario(sc.with_outputs(rrd=False),
                           tmp_path, progress=False)
    assert summary["status"] == "completed", summary["message"]
    nav = summary["metrics"]["navigation"]
    assert nav["controller_input"] == "estimate"
    assert nav["position_error_max_m"] < 3.0
    assert nav["fusions"]["dvl"] > 100 and nav["fusions"]["usbl"] >= 1
    assert "navigation.png" in summary["plots"]["written"]
    with open(tmp_path / "run.mcap", "rb") as f:
        topics = {ch.topic for ch in make_reader(f).get_summary().channels.values()}
    assert {"/navigation/imu", "/navigation/heading", "/navigation/pressure", "/navigation/dvl",
            "/navigation/usbl", "/navigation/estimate", "/navigation/estimate/pose"} <= topics
    # the estimate's frame on /tf, protobuf like the rest of /tf (it was JSON text there, unreadable)
    from uwsim.app.records_read import read_messages

    estimates = [(ns, m) for topic, ns, m in read_messages(tmp_path / "run.mcap") if topic == "/tf"
                 and [tf["child_frame_id"] for tf in m["transforms"]] == ["base_link_estimate"]]
    poses = {ns: m["pose"]["position"] for topic, ns, m in read_messages(tmp_path / "run.mcap")
             if topic == "/navigation/estimate/pose"}
    assert len(estimates) == len(poses) > 300
    for ns, m in estimates:
        assert m["transforms"][0]["parent_frame_id"] == "ned"
        assert m["transforms"][0]["translation"] == pytest.approx(poses[ns], abs=1e-12)


def test_truth_input_leaves_the_run_bit_identical(tmp_path):
    """[navigation] with controller_input = "truth" samples every sensor each control step and
    leaves the trajectory bit for bit as it is without [navigation]: after 3 s of seed 003's
    mission the final eta and nu are equal, difference 0 (the IMU's forward pass runs between a
    save of the simulator's MjData and its restore, so no state that feeds the next step changes)."""
    from uwsim.app.runner import Run
    from uwsim.app.scenario import NavigationSpec, load_scenario

    base = load_scenario("lauv_seed003").with_changes(duration=3.0)
    off = base.with_outputs(mcap=False, rrd=False, plots=False)
    on = dataclasses.replace(off, navigation=NavigationSpec())
    finals = []
    for i, sc in enumerate((off, on)):
        run = Run(sc, tmp_path / str(i), progress=False)
        run.execute()
        finals.append(np.concatenate([run.sim.eta, run.sim.nu, run.sim.data.qpos, run.sim.data.qvel]))
    assert np.array_equal(finals[1], finals[0]), np.abs(finals[1] - finals[0]).max()
    assert run.navigation is not None and len(run.navigation.history) == 30  # sensed at 0, 0.1, ..., 2.9 s


def test_navigation_figure_has_a_title_and_no_label_longer_than_its_axes():
    """Every axis label fits along its own axes (the position panel's once ran past it) and
    all that is drawn lies inside the figure."""
    import matplotlib.pyplot as plt

    from uwsim.navigation.loop import TrackRow
    from uwsim.navigation.plots import navigation_figure

    t = np.linspace(0.0, 20.0, 201)
    rows = [TrackRow(float(tk), np.array([tk, 0, 5, 0, 0, 0]), np.array([tk + 0.1, 0.05, 5, 0, 0, 0.01]),
                     np.full(6, 0.2), aided_velocity=not 5 < tk < 10, fixed=k % 50 == 0, nees=6.0,
                     current=np.array([[0.1, 0.2], [0.01, 0.01], [0.11, 0.19]]),
                     compass_bias=np.array([0.01, 0.005, 0.012]))
            for k, tk in enumerate(t)]
    fig = navigation_figure(rows, title="straight line")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    assert fig.get_suptitle().startswith("straight line")
    for ax in fig.axes:
        box = ax.get_window_extent(renderer)
        assert ax.yaxis.label.get_window_extent(renderer).height <= box.height, ax.get_ylabel()
        assert ax.xaxis.label.get_window_extent(renderer).width <= box.width, ax.get_xlabel()
    drawn, page = fig.get_tightbbox(renderer), fig.bbox_inches  # inches; what is drawn, and the page
    assert page.x0 <= drawn.x0 and drawn.x1 <= page.x1 and page.y0 <= drawn.y0 and drawn.y1 <= page.y1
    plt.close(fig)
