"""What drawing a run's five PNG plots costs: this tree's ``write_plots`` against another tree's.

Each scenario runs once with its default records (``run_scenario``, as ``uwsim run``), keeping the
rows ``write_plots`` got; then ``write_plots`` draws the same five plots from those rows (and the
run's ``run.mcap``) again and again, in one process. With ``--baseline SRC`` another source tree's
package (e.g. the main checkout's ``src``, imported as ``uwsim_before`` by
``bench_step.load_before``) draws them too, interleaved with this tree's (this, baseline,
this, ...), so drift in the machine's load hits both alike. Each call starts from a collected
heap (``gc.collect()``, untimed) and is timed alone (``call``: as in a process that ends after the
plots, like ``uwsim run``) and with a ``gc.collect()`` after it (``call + gc.collect()``: as in a
process that goes on, the garbage the call left collected). Printed per scenario and timing:
the median wall time of each and the median of the per-repeat ratios this / baseline (each pair
drawn back to back, so the ratio is steadier than the times under load), and the load average.

With ``--cold`` each repeat is instead a fresh interpreter per tree (this, then the baseline's, as
``uwsim run`` starts), running the scenario and timing its plots stage (``Run._plots``: the plots
module's import, matplotlib's with it, and the first drawing in the process).

    python benchmarks/bench_plots.py [--repeats 7] [--duration S] [--baseline SRC] [--cold] [scenario ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import statistics
import sys
import tempfile
import time
from pathlib import Path

from uwsim.app import plots

sys.path.insert(0, str(Path(__file__).parent))
from _common import fresh_python, load_average  # noqa: E402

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


_COLD = r"""
import sys, tempfile, time
from pathlib import Path
from uwsim.app import runner
from uwsim.app.scenario import load_scenario
stage, wall = runner.Run._plots, []
def timed(self, rows):
    t0 = time.perf_counter()
    written = stage(self, rows)
    wall.append(time.perf_counter() - t0)
    return written
runner.Run._plots = timed
s = load_scenario({name!r})
s = s.with_changes(duration={duration!r} or s.duration)
runner.run_scenario(s, Path(tempfile.mkdtemp()) / "run", progress=False)
print(wall[0])
"""


def _cold_stage(name: str, duration, src: str) -> float:
    """The plots stage's wall time (s) of one run in a fresh interpreter importing ``src``'s uwsim."""
    return float(fresh_python(_COLD.format(name=name, duration=duration), src).split()[-1])


def bench_cold(names, duration, repeats: int, baseline: str) -> None:
    """The plots stage of fresh runs, this tree's and the baseline's alternating."""
    this = str(Path(plots.__file__).parents[2])
    print("| scenario | this, cold (s) | baseline, cold (s) | this / baseline | load |\n|---|---|---|---|---|")
    for name in names:
        pairs = [(_cold_stage(name, duration, this), _cold_stage(name, duration, baseline)) for _ in range(repeats)]
        a, b = zip(*pairs)
        ratio = statistics.median(x / y for x, y in pairs)
        print(f"| {name} | {statistics.median(a):.3f} | {statistics.median(b):.3f} | {ratio:.2f} | {_load()} |",
              flush=True)


def _timed(write_plots, out: Path, args: tuple) -> tuple[float, float]:
    """Wall time (s) of one call from a collected heap, and of it plus collecting what it left."""
    gc.collect()
    t0 = time.perf_counter()
    write_plots(out, *args)
    t1 = time.perf_counter()
    gc.collect()
    return t1 - t0, time.perf_counter() - t0


def _load() -> str:
    return "load " + load_average(" ")


def main():
    from uwsim.app.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=DEFAULT)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--duration", type=float, help="override each scenario's duration (s)")
    ap.add_argument("--baseline", metavar="SRC", help="another tree's src folder (e.g. main's), interleaved")
    ap.add_argument("--cold", action="store_true", help="fresh interpreters, the plots stage of a run (needs --baseline)")
    args = ap.parse_args()
    if args.cold:
        if not args.baseline:
            ap.error("--cold compares two trees: give --baseline SRC")
        return bench_cold(args.scenarios, args.duration, args.repeats, args.baseline)
    variants = {"this": plots.write_plots}
    if args.baseline:
        from bench_step import load_before

        load_before(args.baseline)
        from uwsim_before.app.plots import write_plots as baseline_write_plots

        variants["baseline"] = baseline_write_plots
    print("| scenario | rows | timed | " + " | ".join(f"{k} (s)" for k in variants)
          + (" | this / baseline | load |" if args.baseline else " | load |"))
    print("|---" * (len(variants) + 4 + bool(args.baseline)) + "|")
    for name in args.scenarios:
        s = load_scenario(name)
        s = dataclasses.replace(s, duration=args.duration or s.duration)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            captured = _captured_run(s, out)
            for draw in variants.values():  # warm: imports, fonts
                draw(out, *captured)
            times = {k: [] for k in variants}
            for _ in range(args.repeats):
                for k, draw in variants.items():
                    times[k].append(_timed(draw, out, captured))
        for i, what in enumerate(("call", "call + gc.collect()")):
            cells = [f"{statistics.median(t[i] for t in v):.3f}" for v in times.values()]
            if args.baseline:
                ratios = [a[i] / b[i] for a, b in zip(times["this"], times["baseline"])]
                cells.append(f"{statistics.median(ratios):.2f}")
            print(f"| {name} | {len(captured[0])} | {what} | " + " | ".join(cells) + f" | {_load()} |", flush=True)


if __name__ == "__main__":
    main()
