"""Memory of a long run, per record kind: no records, MCAP only, Rerun only, and both.

Runs the default scenario (``lauv_open_loop``, Euler at 10 ms, control at 0.1 s, plots off) for
``--duration`` s of sim time once per record kind, each in a fresh interpreter started by this
script (what one run leaves in the allocators would otherwise count against the next), samples
VmRSS against sim time every 0.2 s of wall time, and prints one row per kind:

* RSS at 10 %, 50 % and 100 % of the sim time, and once the records are closed;
* growth per simulated minute from 10 % to 100 %, and the least-squares slope over the second
  half of the run (past the allocators' warm-up: the slope is the one to compare);
* the records' sizes and the wall time.

Flat memory (a slope near the "none" row) means the records stream to disk instead of accumulating.

    python benchmarks/bench_memory.py [--duration 1800] [--kinds none mcap rrd both]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

KINDS = {"none": (False, False), "mcap": (True, False), "rrd": (False, True), "both": (True, True)}


def rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def child(kind: str, duration: float) -> dict:
    """One run with the records of ``kind``; its samples as (sim time s, RSS MiB)."""
    from uwsim.app.runner import Run
    from uwsim.app.scenario import ControlSpec, Outputs, PhysicsSpec, load_scenario

    base = load_scenario("lauv_open_loop")
    mcap, rrd = KINDS[kind]
    scenario = dataclasses.replace(
        base, duration=duration, physics=PhysicsSpec(dt=0.01, integrator="Euler"),
        control=ControlSpec(controller=base.control.controller, dt=0.1, settings=base.control.settings),
        outputs=Outputs(mcap=mcap, rrd=rrd, plots=False))
    with tempfile.TemporaryDirectory() as out:
        run = Run(scenario, Path(out) / "run", progress=False)
        samples, done = [], threading.Event()

        def sample():
            while not done.is_set():
                samples.append((run.sim.time, rss_mib()))
                time.sleep(0.2)

        thread = threading.Thread(target=sample, daemon=True)
        thread.start()
        summary = run.execute()
        done.set()
        thread.join()
        closed = rss_mib()  # the records closed (Rerun's footer written, its index freed)
        sizes = {p.name: p.stat().st_size / 2**20 for p in (Path(out) / "run").iterdir()
                 if p.suffix in (".mcap", ".rrd")}
    return {"kind": kind, "samples": samples, "closed": closed, "sizes": sizes, "wall": summary["metrics"]["wall_time_s"],
            "status": summary["status"]}


def analyse(res: dict, duration: float) -> dict:
    import numpy as np

    t, rss = (np.array(x) for x in zip(*res["samples"]))
    running = t < duration - 1e-6  # the last control step's time is duration - dt; then the records close
    t, rss = t[running], rss[running]
    at = {f: float(rss[np.argmin(abs(t - f * duration))]) for f in (0.1, 0.5, 1.0)}
    late = t >= 0.5 * duration
    slope = float(np.polyfit(t[late] / 60, rss[late], 1)[0]) if late.sum() > 2 else float("nan")
    mean = (at[1.0] - at[0.1]) / (0.9 * duration / 60)
    return {"at": at, "mean": mean, "slope": slope}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=1800.0)
    ap.add_argument("--kinds", nargs="+", choices=list(KINDS), default=list(KINDS))
    ap.add_argument("--child", choices=list(KINDS), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.duration)))
        return
    print(f"lauv_open_loop, {args.duration:.0f} s of sim time per kind (Euler 10 ms, control 0.1 s), "
          f"each kind in a fresh process")
    print(f"{'records':>7} | {'RSS 10 %':>8} {'50 %':>7} {'100 %':>7} {'closed':>7} MiB | {'10->100 %':>9} "
          f"{'2nd half':>8} MiB/sim-min | {'wall s':>6} | files MiB")
    for kind in args.kinds:
        proc = subprocess.run([sys.executable, __file__, "--child", kind, "--duration", str(args.duration)],
                              check=False, capture_output=True, text=True)
        if proc.returncode != 0:
            print(f"{kind:>7} | failed: {proc.stderr.strip().splitlines()[-1:]}")
            continue
        res = json.loads(proc.stdout.strip().splitlines()[-1])
        a = analyse(res, args.duration)
        files = ", ".join(f"{k} {v:.1f}" for k, v in sorted(res["sizes"].items())) or "-"
        print(f"{kind:>7} | {a['at'][0.1]:8.1f} {a['at'][0.5]:7.1f} {a['at'][1.0]:7.1f} {res['closed']:7.1f}     "
              f"| {a['mean']:9.3f} "
              f"{a['slope']:8.3f}             | {res['wall']:6.1f} | {files}"
              + ("" if res["status"] == "completed" else f" (status {res['status']})"))


if __name__ == "__main__":
    main()
