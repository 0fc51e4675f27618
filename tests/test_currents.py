"""Current models: Gauss-Markov statistics and bounds, field accelerations."""

import numpy as np
import pytest

from uwsim import ConfigError, ConstantCurrent, FieldCurrent, GaussMarkovChannel, GaussMarkovCurrent


def test_gauss_markov_stationary_statistics_do_not_depend_on_the_step():
    """Exact OU discretization: mean and variance are the same for any sample period.

    Start in the stationary distribution's mean; 40 000 samples with a
    correlation time of tau/h samples give an effective sample count
    N_eff ~ N h / (2 tau). The sample variance's standard error is
    sigma^2 sqrt(2 / N_eff): we allow 5 of those.
    """
    rng = np.random.default_rng(0)
    for h in (0.1, 1.0, 5.0):
        ch = GaussMarkovChannel(mean=1.0, sigma=0.2, tau=10.0)
        x, xs = 1.0, []
        for xi in rng.standard_normal(40_000):
            x = ch.step(x, h, xi)
            xs.append(x)
        xs = np.array(xs[1000:])
        n_eff = len(xs) * h / (2 * ch.tau)
        assert abs(xs.mean() - 1.0) < 5 * 0.2 / np.sqrt(n_eff)
        assert abs(xs.var() - 0.04) < 5 * 0.04 * np.sqrt(2 / n_eff)


def test_gauss_markov_current_is_bounded_continuous_and_seeded():
    cur = GaussMarkovCurrent(GaussMarkovChannel(0.3, 0.3, 5.0, lo=0.1, hi=0.5),
                             GaussMarkovChannel(0.0, 1.0, 5.0), sample_period=0.5)
    cur.reset(np.random.default_rng(1))
    ts = np.arange(0, 200, 0.01)
    speeds = np.array([cur.channel_values(t)[0] for t in ts])
    assert speeds.min() >= 0.1 and speeds.max() <= 0.5
    assert speeds.min() < 0.15 and speeds.max() > 0.45  # the bounds were really reached
    # continuity: a 0.01 s step moves the speed by at most 0.4 (hi - lo) * 0.01 / 0.5
    assert np.abs(np.diff(speeds)).max() <= 0.4 * 0.01 / 0.5 + 1e-12
    cur.reset(np.random.default_rng(1))
    coarse = np.array([cur.velocity(t, None) for t in ts[::10]])
    cur.reset(np.random.default_rng(1))
    fine = np.array([cur.velocity(t, None) for t in ts])[::10]
    np.testing.assert_array_equal(coarse, fine)  # the path does not depend on how it is queried


def test_gauss_markov_acceleration_is_the_derivative_of_velocity():
    """Inside a segment the velocity is smooth: central differences (h = 1e-6) agree to 1e-6."""
    cur = GaussMarkovCurrent(GaussMarkovChannel(0.3, 0.1, 5.0, lo=0.0, hi=1.0),
                             GaussMarkovChannel(0.0, 1.0, 5.0),
                             GaussMarkovChannel(0.0, 0.1, 5.0), sample_period=1.0)
    cur.reset(np.random.default_rng(2))
    for t in (0.3, 1.5, 2.7, 10.4):
        h = 1e-6
        fd = (cur.velocity(t + h, None) - cur.velocity(t - h, None)) / (2 * h)
        np.testing.assert_allclose(cur.acceleration(t, None), fd, atol=1e-6)


def test_gauss_markov_rejects_bad_settings():
    with pytest.raises(ConfigError, match="tau > 0"):
        GaussMarkovChannel(0.3, 0.1, tau=0.0)
    with pytest.raises(ConfigError, match="lo <= mean <= hi"):
        GaussMarkovChannel(2.0, 0.1, 5.0, lo=0.0, hi=1.0)
    with pytest.raises(ConfigError, match="speed bounds"):
        GaussMarkovCurrent(GaussMarkovChannel(0.0, 0.1, 5.0, lo=-1.0), GaussMarkovChannel(0, 0, 1))


def test_field_current_material_acceleration_by_differences():
    """Dv/Dt = dv/dt + (grad v) v; central differences err by O(h^2) ~ 1e-8 here."""

    def v(t, p):
        return np.array([0.5 + 0.1 * p[1] + 0.2 * np.sin(t), 0.05 * p[0], 0.0])

    def a_exact(t, p):
        vel = v(t, p)
        return np.array([0.2 * np.cos(t) + 0.1 * vel[1], 0.05 * vel[0], 0.0])

    field = FieldCurrent(v)
    for t, p in [(0.0, np.zeros(3)), (1.3, np.array([2.0, -1.0, 3.0]))]:
        np.testing.assert_allclose(field.acceleration(t, p), a_exact(t, p), atol=1e-7)


def test_constant_current():
    c = ConstantCurrent([0.1, 0.2, 0.0])
    np.testing.assert_array_equal(c.velocity(3.0, np.ones(3)), [0.1, 0.2, 0.0])
    np.testing.assert_array_equal(c.acceleration(3.0, np.ones(3)), np.zeros(3))


def test_gauss_markov_segment_lookup_by_hand():
    """The one segment lookup (generated into the compiled callback too): k = floor(t / P) and
    s = (t - k P) / P, at hand values with P = 0.5 s; a sample time starts its own segment
    (s = 0), and times before 0 belong to negative segments. Exact binary fractions: == holds."""
    from uwsim.dynamics.currents import segment_of

    for t, k, s in ((0.0, 0, 0.0), (0.25, 0, 0.5), (0.5, 1, 0.0), (1.375, 2, 0.75), (-0.125, -1, 0.75)):
        assert segment_of(t, 0.5) == (k, s)


def test_flow_is_nu_r_and_the_current_at_the_vehicle():
    """Simulator.flow() (the runner's one evaluation of the current a step) is nu_r = nu - R_nb^T
    [v_c; 0] (Fossen 2011, eq. 10.1) and the current at the body, for a current that varies in
    space and time, along a tumbling run (1e-12: the test's R_nb comes through the Euler angles,
    MuJoCo's through its quaternion, round-off of order 1e-15 on speeds of order 1 m/s); the same
    arrays as the two properties; and the point mass's flow is its nu_r and current."""
    from uwsim import Simulator
    from uwsim.dynamics import frames
    from uwsim.plant.pointmass import PointMassSimulator

    def v_c(t, p):
        return np.array([0.3 + 0.01 * p[0], -0.2 * np.sin(0.5 * t), 0.05 * p[2]])

    sim = Simulator("lauv", dt=0.01, current=FieldCurrent(v_c))
    sim.reset([1.0, -2.0, 5.0, 0.1, -0.2, 0.7], [1.2, 0.1, -0.05, 0.2, 0.1, -0.3])
    for _ in range(5):
        sim.step(7)
        nu_r, current = sim.flow()
        expected_current = v_c(sim.time, sim.eta[:3])
        np.testing.assert_allclose(current, expected_current, rtol=0, atol=1e-12)
        R = frames.rotation_from_euler(*sim.eta[3:])
        np.testing.assert_allclose(nu_r, sim.nu - np.concatenate([R.T @ expected_current, np.zeros(3)]), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(nu_r, sim.nu_r)
        np.testing.assert_array_equal(current, sim.current_velocity_n)
    point = PointMassSimulator("pointmass", current=ConstantCurrent([0.2, 0.1, 0.0]))
    nu_r, current = point.flow()
    np.testing.assert_array_equal(nu_r, point.nu_r)
    np.testing.assert_array_equal(current, point.current_velocity_n)
