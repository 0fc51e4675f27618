"""Closed-loop real-time factor of full scenario runs, in one process.

Each run goes through uwsim.app.runner exactly as ``uwsim run`` does (physics, actuators,
allocation, controller, MCAP and Rerun recording, plots).

Default (``--table``): every shipped scenario (``uwsim list``), its duration capped at
``--duration`` seconds of sim time, run twice back to back: with the default records
(MCAP, Rerun, plots) and with all outputs off. Printed: the real-time factor of each,
their ratio (records on / off, the figure comparable across machines and loads) and the
controller's median and p99 step time from the run without records. The real-time factor is
the summary's: sim time over the wall time of the loop, the records' set-up and closing
included, the plots (drawn after the records close) not. One short run with records first
warms the imports, so that the first row does not carry them. ``--repeats N``: N on/off pairs
a scenario, interleaved, and the medians (of the pairs' ratios for on/off): one pair is noisy.

``--controllers``: one scenario per vehicle with the controller swapped and its settings
left at the file's defaults:

* ODIN, ``odin_station_keeping`` (0.3 m/s current, OSQP allocation):
  odin_pid, odin_linear_mpc, odin_nmpc_rti, odin_nmpc;
* LAUV, ``lauv_seed003`` (waypoints at 1.5 m/s, LAUV allocation):
  lauv_pid, lauv_seed003, lauv_linear_mpc, lauv_nmpc.

    python benchmarks/bench_scenarios.py [--duration 20] [--repeats 1] [--controllers] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import tempfile
from pathlib import Path

from uwsim.app.runner import run_scenario
from uwsim.app.scenario import Outputs, load_scenario, scenario_names

CASES = {
    "odin_station_keeping": ["odin_pid", "odin_linear_mpc", "odin_nmpc_rti", "odin_nmpc"],
    "lauv_seed003": ["lauv_pid", "lauv_seed003", "lauv_linear_mpc", "lauv_nmpc"],
}

NO_OUTPUTS = Outputs(mcap=False, rrd=False, plots=False)


def _run(scenario) -> dict:
    """Run ``scenario`` into a temporary folder; its summary's metrics and status."""
    with tempfile.TemporaryDirectory() as out:
        summary = run_scenario(scenario, Path(out) / "run", progress=False)
    return {"status": summary["status"], **summary["metrics"]}


def _capped(name: str, duration: float):
    """The shipped scenario ``name`` with its duration capped at ``duration`` s."""
    base = load_scenario(name)
    return dataclasses.replace(base, duration=min(base.duration, duration))


def closed_loop_table(names: list[str], duration: float, repeats: int = 1) -> None:
    """Print every scenario's RTF with and without records and its controller step times: with
    ``repeats`` > 1 each is the median over that many on/off pairs (on/off: of the pairs' ratios)."""
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start; "
          f"sim time capped at {duration:g} s; {repeats} on/off pair(s) a scenario, medians")
    print("| scenario | controller | sim s | status | RTF, records | RTF, no records | on/off | "
          "step median ms | step p99 ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    _run(_capped(names[0], 1.0))  # warm: the records' imports (Rerun, Foxglove) would land in the first row
    for name in names:
        scenario = _capped(name, duration)
        pairs = [(_run(scenario), _run(dataclasses.replace(scenario, outputs=NO_OUTPUTS))) for _ in range(repeats)]
        on_rtf = statistics.median(on["real_time_factor"] for on, _ in pairs)
        off_rtf = statistics.median(off["real_time_factor"] for _, off in pairs)
        ratio = statistics.median(on["real_time_factor"] / off["real_time_factor"] for on, off in pairs)
        off, status = pairs[-1][1], "/".join(sorted({o["status"] for _, o in pairs}))
        step = {k: statistics.median(o["controller"][k] for _, o in pairs) for k in ("solve_time_median_ms", "solve_time_p99_ms")}
        print(f"| {name} | {scenario.control.controller} | {off['sim_time_s']:.0f} | {status} | "
              f"{on_rtf:.1f} | {off_rtf:.1f} | {ratio:.2f} | "
              f"{step['solve_time_median_ms']:.2f} | {step['solve_time_p99_ms']:.2f} |", flush=True)


def controller_table(duration: float) -> None:
    """Print the RTF and step times of each controller on one scenario per vehicle."""
    print("| scenario | controller | status | RTF | solve median ms | solve p99 ms | fallbacks |")
    print("|---|---|---|---|---|---|---|")
    for scenario_name, controllers in CASES.items():
        base = load_scenario(scenario_name)
        for controller in controllers:
            control = dataclasses.replace(base.control, controller=controller, settings={})
            m = _run(dataclasses.replace(base, control=control, duration=duration))
            c = m["controller"]
            print(f"| {scenario_name} | {controller} | {m['status']} | {m['real_time_factor']:.1f} | "
                  f"{c['solve_time_median_ms']:.2f} | {c['solve_time_p99_ms']:.2f} | {c['fallbacks']} |",
                  flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds per run (cap)")
    ap.add_argument("--controllers", action="store_true", help="the controller comparison instead")
    ap.add_argument("--only", nargs="+", help="these scenarios only (default: all shipped)")
    ap.add_argument("--repeats", type=int, default=1, help="on/off pairs a scenario (medians)")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats: at least 1")
    if args.controllers and args.repeats != 1:
        ap.error("--repeats: for the closed-loop table only (--controllers runs each case once)")
    if args.controllers:
        controller_table(args.duration)
    else:
        closed_loop_table(args.only or scenario_names(), args.duration, args.repeats)


if __name__ == "__main__":
    main()
