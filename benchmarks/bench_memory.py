"""Memory of a long run: resident set size sampled while one hour of sim time is recorded.

Runs the default scenario for 3600 s of sim time (Euler at 10 ms, control at 0.1 s,
so it finishes in about a minute) with MCAP, Rerun and plots on, sampling VmRSS
every half second, and prints RSS at 10 %, 50 % and 100 % of the run. Flat memory
means the logs stream to disk instead of accumulating.

    python benchmarks/bench_memory.py [--duration 3600]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import threading
import time
from pathlib import Path

from uwsim.runner import run_scenario
from uwsim.scenario import ControlSpec, PhysicsSpec, load_scenario


def rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=3600.0)
    args = ap.parse_args()
    base = load_scenario("lauv_open_loop")
    scenario = dataclasses.replace(
        base, duration=args.duration, physics=PhysicsSpec(dt=0.01, integrator="Euler"),
        control=ControlSpec(controller=base.control.controller, dt=0.1, settings=base.control.settings))
    samples = []
    done = threading.Event()

    def sample():
        t0 = time.perf_counter()
        while not done.is_set():
            samples.append((time.perf_counter() - t0, rss_mib()))
            time.sleep(0.5)

    thread = threading.Thread(target=sample, daemon=True)
    with tempfile.TemporaryDirectory() as out:
        thread.start()
        summary = run_scenario(scenario, Path(out) / "run", progress=False)
        done.set()
        thread.join()
        sizes = {p.name: p.stat().st_size / 2**20 for p in (Path(out) / "run").iterdir()}
    wall = summary["metrics"]["wall_time_s"]
    print(f"{args.duration:.0f} s simulated in {wall:.1f} s ({summary['metrics']['real_time_factor']:.0f}x), "
          f"status {summary['status']}")
    for frac in (0.1, 0.5, 1.0):
        t_at = frac * samples[-1][0]
        rss = min(samples, key=lambda s: abs(s[0] - t_at))[1]
        print(f"RSS at {frac:4.0%} of the run: {rss:7.1f} MiB")
    print("files (MiB): " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(sizes.items())))


if __name__ == "__main__":
    main()
