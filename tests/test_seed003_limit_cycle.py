"""Seed 003's Delta-u MPC in closed loop with the plant: no sustained rudder oscillation.

With the bare hull as its prediction model (discrete eigenvalue 1.048) the MPC held the
fins in a +-12 deg limit cycle of period ~2.2 s for Np >= 45 and for R_bar <= 5. The
criterion: after a 30 deg heading step, the fins' peak-to-peak angle over the last 10 s
(> 4 periods of the cycle) of a 40 s run. A sustained cycle keeps it near 24 deg; a stable
loop in calm water settles to a constant rudder, so it tends to 0. The bound, 1 deg, is 4 %
of the cycle's peak-to-peak: far from both.
"""

import dataclasses

import pytest

from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario

BOUND_DEG = 1.0


def _fin_peak_to_peak(tmp_path, r_bar: float, model: str) -> dict:
    s = load_scenario("lauv_seed003")
    control = dataclasses.replace(s.control, settings={"prediction_horizon": 50, "r_bar": r_bar,
                                                       "prediction_model": model, "follow_targets": False,
                                                       "heading_deg": 30.0})
    s = dataclasses.replace(s, control=control, duration=40.0).with_outputs(mcap=False, rrd=False, plots=False)
    return run_scenario(s, tmp_path / f"{model}_{r_bar:g}", progress=False)["metrics"]


@pytest.mark.slow
@pytest.mark.parametrize("r_bar", [10.0, 1.0])
def test_no_sustained_rudder_oscillation(tmp_path, r_bar):
    m = _fin_peak_to_peak(tmp_path, r_bar, "hull_fins_servo")
    assert m["fin_peak_to_peak_final_deg"] < BOUND_DEG
    assert m["final_euler_deg"][2] == pytest.approx(30.0, abs=0.5)  # and the heading got there


@pytest.mark.slow
def test_the_criterion_catches_the_bare_hull_limit_cycle(tmp_path):
    assert _fin_peak_to_peak(tmp_path, 10.0, "hull")["fin_peak_to_peak_final_deg"] > 10 * BOUND_DEG
