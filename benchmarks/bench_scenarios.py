"""Closed-loop real-time factor of full scenario runs, one per controller, in one process.

Each run goes through uwsim.app.runner exactly as ``uwsim run`` does (physics, actuators,
allocation, controller, MCAP and Rerun recording, plots), with the controller swapped
and its settings left at the file's defaults:

* ODIN, ``odin_station_keeping`` (0.3 m/s current, OSQP allocation):
  odin_pid, odin_linear_mpc, odin_nmpc_rti, odin_nmpc;
* LAUV, ``lauv_seed003`` (waypoints at 1.5 m/s, LAUV allocation):
  lauv_pid, lauv_seed003, lauv_linear_mpc, lauv_nmpc.

    python benchmarks/bench_scenarios.py [--duration 20]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario

CASES = {
    "odin_station_keeping": ["odin_pid", "odin_linear_mpc", "odin_nmpc_rti", "odin_nmpc"],
    "lauv_seed003": ["lauv_pid", "lauv_seed003", "lauv_linear_mpc", "lauv_nmpc"],
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    print("| scenario | controller | status | RTF | solve median ms | solve p99 ms | fallbacks |")
    print("|---|---|---|---|---|---|---|")
    for scenario_name, controllers in CASES.items():
        base = load_scenario(scenario_name)
        for controller in controllers:
            control = dataclasses.replace(base.control, controller=controller, settings={})
            scenario = dataclasses.replace(base, control=control, duration=args.duration)
            with tempfile.TemporaryDirectory() as out:
                summary = run_scenario(scenario, Path(out) / "run", progress=False)
            m = summary["metrics"]
            c = m["controller"]
            print(f"| {scenario_name} | {controller} | {summary['status']} | {m['real_time_factor']:.1f} | "
                  f"{c['solve_time_median_ms']:.2f} | {c['solve_time_p99_ms']:.2f} | {c['fallbacks']} |")


if __name__ == "__main__":
    main()
