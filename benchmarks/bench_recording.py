"""What recording costs a run: each scenario with its default outputs against all outputs off.

Both variants run through ``uwsim.app.runner.run_scenario`` exactly as ``uwsim run`` does, in one
process, interleaved (on, off, on, off, ...), so drift in the machine's load hits both alike.
Printed per scenario: the median wall time of each variant, and the medians over the repeats of
each repeat's ratio on / off and of the share of a recorded run's wall time that recording takes,
``1 - off / on``, with the quartiles of the repeats' shares (records are MCAP, Rerun and the PNG
plots with the default outputs), and the share from each variant's fastest run,
``1 - min(off) / min(on)`` (on a machine whose speed comes and goes, the runs that were not slowed);
last, the machine's load average.

    python benchmarks/bench_recording.py [--duration 20] [--repeats 3] [--no-plots] [--baseline SRC] [scenario ...]
    python benchmarks/bench_recording.py --own-time [--duration 60] [--repeats 3] [--baseline SRC] [scenario ...]
    python benchmarks/bench_recording.py --durations 10,60,300 [--repeats 5] [--no-plots] [--baseline SRC] [scenario ...]
    python benchmarks/bench_recording.py --instructions [--duration 60] [--repeats 3] [--baseline SRC] [scenario ...]

With ``--baseline SRC`` another source tree's package (e.g. the main checkout's ``src``, imported as
``uwsim_before`` by ``bench_step.load_before``, as in ``bench_revisions.py``) runs too, its on and
off interleaved with this tree's, and a last row per scenario gives this tree's recording cost (on - off) over the baseline's
(the median over the repeats of each repeat's ratio, and the same from each variant's fastest run).

With ``--durations D1,D2,...``, instead: this tree's on and off at each sim duration (s) (and the
baseline's, with ``--baseline``), all interleaved, and per tree a least-squares line through the
medians of each duration's recording cost (on - off): a fixed cost per run (the recorders' set-up
and close) plus a cost per control step, with the line through the run without records likewise,
and from them the run lengths at which recording is at most 20 % of a run (not fitted when every
run ended at the same sim time).

With ``--own-time``, instead: the recorders' own time in recorded runs without plots, by the wall
clock around their calls, per tree (this one, and the baseline's when given), interleaved: their
set-up (both recorders' construction and start), the rows (the runner's ``_add_step``), each
recorder's ``log_steps`` in the loop, and the end (the final record and the close of both), the
median per run of each and of their total, the total's median share of the run, and with a baseline
the median of the per-repeat ratios of the totals, this / baseline, and the ratio of their minima.
Steadier than the whole-run share where the machine's speed comes and goes, it leaves out what
the recorders cost the rest of the loop (their effect on the caches).

With ``--instructions``, instead: the instructions (all threads) of one recorded run without
plots and of one run with all outputs off, counted by valgrind's callgrind (``_COUNT``: a fresh
interpreter per tree and variant, warmed by one run of its own, the count zeroed before the
counted run and dumped after it), ``--repeats`` processes of each, and recording's share of a run
by that count, ``1 - off / on``; with a baseline, this tree's recording instructions (on - off)
over the baseline's. A count does not move with the machine's load or speed (the recorders'
wall-clock flushes are left out, ``NO_FLUSH_S``, so that a run takes its steps in the batches
it would take outside valgrind), but it weighs an instruction of the interpreter like one of
MuJoCo's: a proxy for the time, not the time. Counts repeat to about 0.5 % for a 60 s run and
3 % for a 5 s one (Rust's hash tables are seeded at random; threads run beside the loop).
Needs valgrind, its ``valgrind/callgrind.h`` and a C compiler (the client requests that zero
and dump the count are compiled on first use).

Also the start-up time: from a fresh interpreter to the first physics step, split into the import
of ``uwsim.app.runner``, building the run (model compile, C build check, controller) and the
recorders' set-up (``--startup``, run in subprocesses so that every import is cold); with
``--baseline SRC`` another source tree's (e.g. the main checkout's ``src``) alternating with this one.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import fresh_python, load_average  # noqa: E402

from uwsim.ccompile import find_compiler  # noqa: E402

DEFAULT = ["lauv_open_loop", "lauv_seed003", "odin_station_keeping"]

_STARTUP = r"""
import time, tempfile, pathlib
t0 = time.perf_counter()
from uwsim.app.runner import Run, McapRecorder, RerunRecorder
from uwsim.app.scenario import load_scenario
t1 = time.perf_counter()
s = load_scenario({name!r})
run = Run(s, pathlib.Path(tempfile.mkdtemp()), progress=False)
t2 = time.perf_counter()
scene = run._scene_description()
out = pathlib.Path(tempfile.mkdtemp())
recs = [McapRecorder(out / "run.mcap", scene), RerunRecorder(out / "run.rrd", scene, recording_id="x")]
t3 = time.perf_counter()
run.sim.reset(s.initial.eta, s.initial.nu)
run.sim.step(1)
t4 = time.perf_counter()
for r in recs:
    r.close()
print(t1 - t0, t2 - t1, t3 - t2, t4 - t3)
"""


def _timed_run(package: str, scenario, records: bool, plots: bool) -> float:
    """The wall time (s) of one run (:func:`_run`)."""
    return _run(package, scenario, records, plots)[0]


def _run(package: str, scenario, records: bool, plots: bool) -> tuple[float, dict]:
    """(wall time (s), summary) of one run through ``package``'s run_scenario, records on or off."""
    run_scenario = importlib.import_module(f"{package}.app.runner").run_scenario
    outputs = dataclasses.replace(scenario.outputs, mcap=records, rrd=records, plots=records and plots)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        summary = run_scenario(dataclasses.replace(scenario, outputs=outputs), Path(out) / "run", progress=False)
        wall = time.perf_counter() - t0
    if summary["status"] != "completed":
        raise RuntimeError(f"{scenario.name}: {summary['status']}: {summary['message']}")
    return wall, summary


def _trees(baseline: str | None) -> dict:
    """Tree -> package name: this one, and the baseline's (imported as ``uwsim_before``) when given."""
    if not baseline:
        return {"this": "uwsim"}
    from bench_step import load_before

    load_before(baseline)
    return {"this": "uwsim", "baseline": "uwsim_before"}


def _warmed_scenarios(trees: dict, name: str, durations: list, plots: bool) -> dict:
    """Tree -> sim duration (s; None: the scenario's own) -> scenario ``name`` through that tree's
    package, each tree warmed by one recorded run (compiled callback, controller code, imports)."""
    out = {}
    for tree, package in trees.items():
        base = importlib.import_module(f"{package}.app.scenario").load_scenario(name)
        out[tree] = {d: base.with_changes(duration=d or base.duration) for d in durations}
        _timed_run(package, out[tree][durations[0]], True, plots)
    return out


def bench_share(names, duration, repeats, plots, baseline: str | None = None):
    """On and off per tree (this one, and the baseline's when given), all interleaved."""
    trees = _trees(baseline)
    print("| scenario | tree | sim s | wall on (s) | wall off (s) | on / off | recording share of run | "
          "share, fastest runs |")
    print("|---|---|---|---|---|---|---|---|")
    for name in names:
        scenarios = {tree: runs[duration] for tree, runs in _warmed_scenarios(trees, name, [duration], plots).items()}
        walls = {(tree, on): [] for tree in trees for on in (True, False)}
        for _ in range(repeats):
            for tree, package in trees.items():
                for on in (True, False):
                    walls[tree, on].append(_timed_run(package, scenarios[tree], on, plots))
        for tree in trees:
            on, off = walls[tree, True], walls[tree, False]
            ratio = statistics.median(a / b for a, b in zip(on, off))
            print(f"| {name} | {tree} | {scenarios[tree].duration:g} | {statistics.median(on):.3f} | "
                  f"{statistics.median(off):.3f} | {ratio:.2f} | {_share_text(on, off)} | "
                  f"{100 * (1 - min(off) / min(on)):.0f} % |", flush=True)
        if baseline:
            cost = {tree: [a - b for a, b in zip(walls[tree, True], walls[tree, False])] for tree in trees}
            ratio = statistics.median(a / b for a, b in zip(cost["this"], cost["baseline"]))
            fastest = {tree: min(walls[tree, True]) - min(walls[tree, False]) for tree in trees}
            print(f"| {name} | recording cost (on - off) this / baseline | | | | {ratio:.2f} | | "
                  f"{fastest['this'] / fastest['baseline']:.2f} |", flush=True)
    print("load average (1, 5, 15 min) at the end: " + load_average())


def bench_cost_model(names, durations, repeats, plots, baseline: str | None = None):
    """Recording cost against run length: per scenario and tree (this one, and the baseline's when
    given), on and off at each of ``durations``, all interleaved; then cost = fixed + per_step * steps
    and off = a + b * steps fitted through the per-duration medians (least squares), and where
    cost / (off + cost) <= 20 % (:func:`_where_at_most_20`)."""
    trees = _trees(baseline)
    print("| scenario | tree | sim s | control steps | wall on (s) | wall off (s) | recording cost (ms) | share of run |")
    print("|---|---|---|---|---|---|---|---|")
    for name in names:
        runs = _warmed_scenarios(trees, name, durations, plots)
        walls = {(tree, d, on): [] for tree in trees for d in durations for on in (True, False)}
        sim_s = {}
        for _ in range(repeats):
            for d in durations:
                for tree, package in trees.items():
                    for on in (True, False):
                        wall, summary = _run(package, runs[tree][d], on, plots)
                        walls[tree, d, on].append(wall)
                        sim_s[tree, d] = summary["metrics"]["sim_time_s"]  # (a mission may end the run before d)
        for tree in trees:
            _print_fit(name, tree, {d: (walls[tree, d, True], walls[tree, d, False], sim_s[tree, d]) for d in durations},
                       runs[tree][durations[0]].control.dt)
    print("load average (1, 5, 15 min) at the end: " + load_average())


def _print_fit(name: str, tree: str, by_duration: dict, dt: float) -> None:
    """The rows of one tree's runs (duration -> (walls on, walls off, sim s)) and the fitted lines."""
    steps = np.array([round(sim / dt) for _, _, sim in by_duration.values()], dtype=float)
    cost = np.array([statistics.median(a - b for a, b in zip(on, off)) for on, off, _ in by_duration.values()])
    off_wall = np.array([statistics.median(off) for _, off, _ in by_duration.values()])
    for (on, off, sim), n, c, o in zip(by_duration.values(), steps, cost, off_wall):
        print(f"| {name} | {tree} | {sim:g} | {n:.0f} | {statistics.median(on):.3f} | {o:.3f} | {1e3 * c:.1f} | "
              f"{_share_text(on, off)} |", flush=True)
    if len(set(steps)) < 2:
        print(f"| {name} | {tree} | fit | | | | | not fitted: every run ended after {steps[0]:.0f} control steps |")
        return
    design = np.column_stack([np.ones_like(steps), steps])
    (fixed, per_step), (off_fixed, off_per_step) = (np.linalg.lstsq(design, y, rcond=None)[0] for y in (cost, off_wall))
    print(f"| {name} | {tree} | fit | | | off: {1e3 * off_fixed:.1f} ms + {1e6 * off_per_step:.1f} us a step | "
          f"{1e3 * fixed:.1f} ms + {1e6 * per_step:.1f} us a step | "
          f"{_where_at_most_20(fixed, per_step, off_fixed, off_per_step, dt)} |", flush=True)


def _share_text(on: list, off: list) -> str:
    """Recording's share of a run, ``1 - off / on`` of each repeat: the median, and with two repeats
    or more the quartiles of the repeats (the spread one repeat has on a shared machine)."""
    shares = [100 * (1 - b / a) for a, b in zip(on, off)]
    text = f"{statistics.median(shares):.0f} %"
    if len(shares) < 2:
        return text
    q1, _, q3 = statistics.quantiles(shares, n=4)
    return f"{text} (quartiles {q1:.0f}-{q3:.0f})"


def _where_at_most_20(fixed: float, per_step: float, off_fixed: float, off_per_step: float, dt: float) -> str:
    """The run lengths at which recording is at most 20 % of a run, from the fitted lines
    cost = fixed + per_step n and off = off_fixed + off_per_step n (s, n control steps of dt s):
    cost / (off + cost) <= 0.2  <=>  cost <= off / 4  <=>  (per_step - off_per_step / 4) n <= off_fixed / 4 - fixed."""
    slope, room = per_step - off_per_step / 4, off_fixed / 4 - fixed
    if slope == 0:
        return "at most 20 % at any length" if room >= 0 else "above 20 % at any length"
    n = room / slope
    if slope < 0:  # holds from n on
        return "at most 20 % at any length" if n <= 0 else f"at most 20 % past {n:.0f} control steps ({n * dt:.0f} s of sim)"
    return "above 20 % at any length" if n < 0 else f"at most 20 % up to {n:.0f} control steps ({n * dt:.0f} s of sim)"


_OWN_PARTS = (  # (module, owner, attribute, part) timed by --own-time; a call inside another timed one counts to the outer
    ("recording", "McapRecorder", "__init__", "set-up"), ("recording", "RerunRecorder", "__init__", "set-up"),
    ("recording", "McapRecorder", "start", "set-up"), ("recording", "RerunRecorder", "start", "set-up"),
    ("runner", "Run", "_add_step", "rows"), ("recording", "McapRecorder", "log_steps", "MCAP steps"),
    ("recording", "RerunRecorder", "log_steps", "Rerun steps"), ("runner", "Run", "_final_record", "end"),
    ("runner", None, "_close_records", "end"))
OWN_PARTS = ("set-up", "rows", "MCAP steps", "Rerun steps", "end")


def _own_time_run(package: str, scenario) -> tuple[dict, float]:
    """(part -> s spent in it, wall s) of one recorded run (no plots) of ``package``: the recorders'
    own time, by the wall clock around their calls (``_OWN_PARTS``), undone after the run."""
    spent, depth, undo = dict.fromkeys(OWN_PARTS, 0.0), [0], []

    def timed(function, part):
        def wrapper(*args, **kwargs):
            depth[0] += 1
            t0 = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    spent[part] += time.perf_counter() - t0
        return wrapper

    for module_name, owner_name, attribute, part in _OWN_PARTS:
        module = importlib.import_module(f"{package}.app.{module_name}")
        owner = getattr(module, owner_name) if owner_name else module
        original = getattr(owner, attribute)
        setattr(owner, attribute, timed(original, part))
        undo.append((owner, attribute, original))
    try:
        wall = _timed_run(package, scenario, True, False)
    finally:
        for owner, attribute, original in undo:
            setattr(owner, attribute, original)
    return spent, wall


def bench_own_time(names, duration, repeats, baseline: str | None = None):
    """The recorders' own time in recorded runs, per part and tree, interleaved; with a baseline, the
    median of the per-repeat ratios of the totals (this / baseline) and the ratio of their minima."""
    trees = _trees(baseline)
    print("| scenario | tree | sim s | " + " | ".join(f"{p} (ms)" for p in OWN_PARTS) +
          " | total (ms) | total / run | this / baseline: median of ratios, of minima |")
    print("|---|---|---|" + "---|" * len(OWN_PARTS) + "---|---|---|")
    for name in names:
        scenarios = {tree: runs[duration] for tree, runs in _warmed_scenarios(trees, name, [duration], False).items()}
        runs = {tree: [] for tree in trees}
        for _ in range(repeats):
            for tree, package in trees.items():
                runs[tree].append(_own_time_run(package, scenarios[tree]))
        totals = {tree: [sum(spent.values()) for spent, _ in runs[tree]] for tree in trees}
        for tree in trees:
            parts = " | ".join(f"{1e3 * statistics.median(spent[p] for spent, _ in runs[tree]):.1f}" for p in OWN_PARTS)
            share = statistics.median(total / wall for total, (_, wall) in zip(totals[tree], runs[tree]))
            ratio = ""
            if baseline and tree == "this":
                ratio = (f"{statistics.median(a / b for a, b in zip(totals['this'], totals['baseline'])):.3f}, "
                         f"{min(totals['this']) / min(totals['baseline']):.3f}")
            print(f"| {name} | {tree} | {scenarios[tree].duration:g} | {parts} | "
                  f"{1e3 * statistics.median(totals[tree]):.1f} | {100 * share:.1f} % | {ratio} |", flush=True)
    print("load average (1, 5, 15 min) at the end: " + load_average())


NO_FLUSH_S = 1e6
"""The recorders' ``flush_seconds`` in a counted run: longer than any (a 60 s run takes under a
second outside valgrind, so its flushes come from its step counts alone; under valgrind's
50-150x slowdown wall-clock flushes would come in between and change what is counted)."""

_CLIENT_REQUESTS = r"""
#include <valgrind/callgrind.h>
void count_zero(void) { CALLGRIND_ZERO_STATS; }
void count_dump(void) { CALLGRIND_DUMP_STATS; }
"""

_COUNT = r"""
import ctypes, dataclasses, tempfile
from pathlib import Path
from uwsim.app.recording import McapRecorder, RerunRecorder
from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario

for recorder in (McapRecorder, RerunRecorder):  # no wall-clock flush, as in a run outside valgrind
    recorder.flush_seconds = {no_flush_s!r}
requests = ctypes.CDLL({library!r})
s = load_scenario({name!r})
s = s.with_changes(duration={duration!r} or s.duration)
s = dataclasses.replace(s, outputs=dataclasses.replace(s.outputs, mcap={on}, rrd={on}, plots=False))
for counted in (False, True):  # the first run warms this interpreter (compiled callback, imports)
    with tempfile.TemporaryDirectory() as out:
        if counted:
            requests.count_zero()
        summary = run_scenario(s, Path(out) / "run", progress=False)
        if counted:
            requests.count_dump()
    assert summary["status"] == "completed", summary["message"]
"""


def _client_requests(folder: Path) -> str:
    """The shared library of callgrind's zero and dump requests, built into ``folder``."""
    cc = find_compiler()
    if cc is None:
        raise SystemExit("--instructions: no C compiler found (tried $CC, cc, gcc, clang)")
    source, library = folder / "requests.c", folder / "requests.so"
    source.write_text(_CLIENT_REQUESTS)
    done = subprocess.run([cc, "-O1", "-shared", "-fPIC", "-o", str(library), str(source)], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"--instructions: cannot build the callgrind requests (is valgrind's callgrind.h "
                         f"installed?):\n{done.stderr}")
    return str(library)


def _counted_instructions(code: str, src: str | None, out: Path) -> int:
    """Instructions of the counted run of ``code`` (:data:`_COUNT`) under callgrind, its dumps at ``out``."""
    fresh_python(code, src, wrapper=("valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"),
                 env={"PYTHONHASHSEED": "0"})
    dump = out.with_name(f"{out.name}.1")  # the first dump, the counted run's (the process's rest goes to ``out``)
    totals = [line for line in dump.read_text().splitlines() if line.startswith("totals:")]
    if not totals:
        raise RuntimeError(f"{dump}: no 'totals:' line (not a callgrind dump of the counted run?)")
    return int(totals[0].split()[1])


def bench_instructions(names, duration, repeats: int, baseline: str | None):
    """Instructions of a run with records (MCAP and Rerun) and without, per scenario and tree,
    ``repeats`` fresh processes of each, counted in parallel, one process a core: the medians, and
    with two repeats or more the range of the repeats' shares (the counts are not exactly
    repeatable: Rust's hash tables are seeded at random and other threads run beside the loop)."""
    if shutil.which("valgrind") is None:
        raise SystemExit("--instructions: valgrind is not installed (Debian: apt-get install valgrind)")
    trees = {"this": None} | ({"baseline": baseline} if baseline else {})
    keys = [(name, tree, on, k) for k in range(repeats) for name in names for tree in trees for on in (True, False)]
    with tempfile.TemporaryDirectory() as folder, ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        library = _client_requests(Path(folder))

        def count(number: int, key: tuple) -> int:
            name, tree, on, _ = key
            code = _COUNT.format(no_flush_s=NO_FLUSH_S, library=library, name=name, duration=duration, on=on)
            return _counted_instructions(code, trees[tree], Path(folder) / f"callgrind.{number}")

        counts = dict(zip(keys, pool.map(count, range(len(keys)), keys)))
    print("| scenario | tree | instructions on (1e9) | off (1e9) | recording (on - off, 1e9) | share of run | "
          "this / baseline |")
    print("|---|---|---|---|---|---|---|")
    for name in names:
        on = {tree: [counts[name, tree, True, k] for k in range(repeats)] for tree in trees}
        off = {tree: [counts[name, tree, False, k] for k in range(repeats)] for tree in trees}
        cost = {tree: [a - b for a, b in zip(on[tree], off[tree])] for tree in trees}
        for tree in trees:
            shares = [100 * (1 - b / a) for a, b in zip(on[tree], off[tree])]
            spread = f" ({min(shares):.1f}-{max(shares):.1f})" if repeats > 1 else ""
            ratio = (f"{statistics.median(cost['this']) / statistics.median(cost['baseline']):.3f}"
                     if baseline and tree == "this" else "")
            print(f"| {name} | {tree} | {statistics.median(on[tree]) / 1e9:.3f} | "
                  f"{statistics.median(off[tree]) / 1e9:.3f} | {statistics.median(cost[tree]) / 1e9:.3f} | "
                  f"{statistics.median(shares):.1f} %{spread} | {ratio} |", flush=True)


def _startup_times(name: str, src: str | None) -> list[float]:
    """(import, build run, recorders, first step) in s, in a fresh interpreter (``src`` first on
    its path when given)."""
    return [float(v) for v in fresh_python(_STARTUP.format(name=name), src).split()]


def bench_startup(names, repeats, baseline: str | None):
    """The start-up split; with ``baseline`` (another source tree's src folder), that tree's too,
    the two alternating, and the median over the repeats of the ratio of the totals (this / baseline)."""
    trees = {"this": None} | ({"baseline": baseline} if baseline else {})
    print("| scenario | tree | import (s) | build run (s) | recorders (s) | first step (s) | total (s) |")
    print("|---|---|---|---|---|---|---|")
    for name in names:
        rows = {tree: [] for tree in trees}
        for _ in range(repeats):
            for tree, src in trees.items():
                rows[tree].append(_startup_times(name, src))
        for tree in trees:
            med = [statistics.median(c) for c in zip(*rows[tree])]
            total = statistics.median(sum(r) for r in rows[tree])
            print(f"| {name} | {tree} | " + " | ".join(f"{v:.3f}" for v in med) + f" | {total:.3f} |", flush=True)
        if baseline:
            ratio = statistics.median(sum(a) / sum(b) for a, b in zip(rows["this"], rows["baseline"]))
            print(f"| {name} | this / baseline (median of the repeats' ratios) | | | | | {ratio:.2f} |", flush=True)
    print("load average (1, 5, 15 min) at the end: " + load_average())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=DEFAULT)
    ap.add_argument("--duration", type=float, help="override each scenario's duration (s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-plots", action="store_true", help="MCAP and Rerun only, no PNG plots")
    ap.add_argument("--baseline", metavar="SRC", help="also another tree's src folder (e.g. main's), interleaved")
    ap.add_argument("--startup", action="store_true", help="measure the start-up instead")
    ap.add_argument("--own-time", action="store_true", help="the recorders' own time in a run, by part, instead")
    ap.add_argument("--instructions", action="store_true", help="count instructions under callgrind instead")
    ap.add_argument("--durations", metavar="D1,D2,...", help="fit the cost against run length over these sim durations (s)")
    args = ap.parse_args()
    if args.startup:
        bench_startup(args.scenarios, args.repeats, args.baseline)
    elif args.durations:
        durations = sorted({float(d) for d in args.durations.split(",")})
        if len(durations) < 2:
            ap.error("--durations: at least two durations, e.g. 10,60,300")
        bench_cost_model(args.scenarios, durations, args.repeats, not args.no_plots, args.baseline)
    elif args.instructions:
        bench_instructions(args.scenarios, args.duration, args.repeats, args.baseline)
    elif args.own_time:
        bench_own_time(args.scenarios, args.duration, args.repeats, args.baseline)
    else:
        bench_share(args.scenarios, args.duration, args.repeats, not args.no_plots, args.baseline)


if __name__ == "__main__":
    main()
