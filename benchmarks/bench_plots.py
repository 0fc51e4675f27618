"""What drawing a run's PNG plots costs: the fixed page margins against matplotlib's tight_layout.

Each scenario runs once with its default records (``run_scenario``, as ``uwsim run``), keeping the
rows ``write_plots`` got; then ``write_plots`` draws the same five plots again and again, in one
process, interleaved: ``fixed`` (the plots as shipped: margins from ``plots._MARGIN_IN``, laid out
once) and ``tight`` (the same figures with ``fig.tight_layout()`` before saving, the layout before
the fixed margins). Printed per scenario: the median wall time of each and the median of the
per-repeat ratios (each pair drawn back to back, so the ratio is steadier than the times under load).

    python benchmarks/bench_plots.py [--repeats 5] [--duration S] [scenario ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
import warnings
from pathlib import Path

from uwsim.app import plots

DEFAULT = ["lauv_open_loop", "lauv_seed003", "odin_station_keeping", "odin_goal_ship_traffic"]


def _captured_run(scenario, out: Path) -> tuple:
    """Run ``scenario`` into ``out`` with its default records; the arguments write_plots got."""
    from uwsim.app.runner import run_scenario

    captured, draw = [], plots.write_plots

    def keep(out_dir, rows, targets, scenario=None):
        captured.append((rows, targets, scenario))
        return draw(out_dir, rows, targets, scenario)

    plots.write_plots = keep  # the runner imports it at call time
    try:
        run_scenario(scenario, out, progress=False)
    finally:
        plots.write_plots = draw
    return captured[0]


def _tight_save(save):
    def tight(fig, path):
        with warnings.catch_warnings():  # tight_layout finds the fixed margins' gridspec odd, and says so
            warnings.simplefilter("ignore", UserWarning)
            fig.tight_layout()
        return save(fig, path)
    return tight


def _timed(out: Path, args: tuple, save) -> float:
    shipped, plots._save = plots._save, save
    try:
        t0 = time.perf_counter()
        plots.write_plots(out, *args)
        return time.perf_counter() - t0
    finally:
        plots._save = shipped


def main():
    from uwsim.app.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=DEFAULT)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, help="override each scenario's duration (s)")
    args = ap.parse_args()
    variants = {"fixed": plots._save, "tight": _tight_save(plots._save)}
    print("| scenario | rows | fixed (s) | tight_layout (s) | fixed / tight |")
    print("|---|---|---|---|---|")
    for name in args.scenarios:
        s = load_scenario(name)
        s = dataclasses.replace(s, duration=args.duration or s.duration)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            captured = _captured_run(s, out)
            times = {k: [] for k in variants}
            for _ in range(args.repeats):
                for k, save in variants.items():
                    times[k].append(_timed(out, captured, save))
        m = {k: statistics.median(v) for k, v in times.items()}
        ratio = statistics.median(f / t for f, t in zip(times["fixed"], times["tight"]))
        print(f"| {name} | {len(captured[0])} | {m['fixed']:.2f} | {m['tight']:.2f} | {ratio:.2f} |", flush=True)


if __name__ == "__main__":
    main()
