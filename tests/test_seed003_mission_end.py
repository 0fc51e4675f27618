"""Seed 003's scenario ends when its mission does (``end_on_mission_complete``), instead of the
LAUV circling its last waypoint until the duration runs out; the seed's metrics over the legs
are the same either way (they stop at the last waypoint)."""

import dataclasses

import pytest

from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario

LEG_METRICS = ("yaw_total_deviation_rad", "fin_total_deviation_rad", "fin_angle_integral_rad_s",
               "cross_track_rms_m", "cross_track_max_m", "waypoint_times_s", "legs_flown")


def _run(tmp_path, end: bool) -> dict:
    s = load_scenario("lauv_seed003")
    s = dataclasses.replace(s, end_on_mission_complete=end).with_outputs(mcap=False, rrd=False, plots=False)
    return run_scenario(s, tmp_path / f"end_{end}", progress=False)


@pytest.mark.slow
def test_seed003_ends_at_mission_completion_with_the_same_leg_metrics(tmp_path):
    assert load_scenario("lauv_seed003").end_on_mission_complete  # the shipped scenario asks for it
    ended, circled = _run(tmp_path, True), _run(tmp_path, False)
    m, m_full = ended["metrics"], circled["metrics"]
    assert m["mission_completed"] and m_full["mission_completed"]
    t_last = m["waypoint_times_s"][-1]
    assert ended["status"] == "completed" and ended["message"] == f"mission complete at t = {t_last:.3f} s"
    assert m["sim_time_s"] == pytest.approx(t_last + 0.1)  # the control step after the last waypoint
    assert circled["message"] == "" and m_full["sim_time_s"] == pytest.approx(120.0)
    assert {k: m[k] for k in LEG_METRICS} == {k: m_full[k] for k in LEG_METRICS}
    assert m["energy_proxy_J"] < m_full["energy_proxy_J"]  # the whole-run metric stops with the run
