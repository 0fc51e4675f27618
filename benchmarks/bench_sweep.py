"""Seed 003's two sweeps (14 points, 75 s each): one run after another against `uwsim sweep`
on Ray (one worker per core), same points, same machine, side by side.

    python benchmarks/bench_sweep.py [--out DIR] [--duration S]

Prints both wall times and their ratio, and leaves both sweep folders (tables, plots) in
--out (default: bench_sweep_out/).
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace
from pathlib import Path

from uwsim.app.sweep import load_sweep, run_sweep, set_dotted

HERE = Path(__file__).resolve().parents[1] / "sweeps"


def both_sweeps(duration: float | None):
    """The horizon and the R_bar sweep, with an optional shorter duration."""
    sweeps = [load_sweep(HERE / "seed003_horizon.toml"), load_sweep(HERE / "seed003_rbar.toml")]
    if duration is not None:
        sweeps = [replace(s, base_table=set_dotted(s.base_table, "duration", duration)) for s in sweeps]
    return sweeps


def timed(label: str, sweeps, out: Path, workers: int) -> float:
    t0 = time.perf_counter()
    for s in sweeps:
        result = run_sweep(s, out / f"{label}_{s.file.stem}", workers=workers, progress=False)
        bad = [r["id"] for r in result.rows if r["status"] != "completed"]
        assert not bad and len(result.rows) == len(s.points), f"{label}: runs not completed: {bad}"
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("bench_sweep_out"))
    ap.add_argument("--duration", type=float)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    args = ap.parse_args()
    sweeps = both_sweeps(args.duration)
    n = sum(len(s.points) for s in sweeps)
    seq = timed("sequential", sweeps, args.out, 1)
    ray = timed("ray", sweeps, args.out, args.workers)
    print(f"{n} runs on {os.cpu_count()} cores: sequential {seq:.1f} s, uwsim sweep on Ray "
          f"({args.workers} workers, Ray start included) {ray:.1f} s, ratio sequential/Ray {seq / ray:.2f}")


if __name__ == "__main__":
    main()
