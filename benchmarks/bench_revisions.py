"""Steps per second of this checkout's Simulator against another revision's, in one process.

The other revision's package (``--baseline``: the ``src`` folder of another checkout, e.g. a
``git worktree`` of main) is imported under the name ``uwsim_before`` (``bench_step.load_before``)
beside ``uwsim``; each builds its own compiled library (the cache key is the source), so both run side by side,
interleaved, on the same machine and load. For each vehicle and integrator at dt = 1e-3 s,
from the same moving, turning start in a current as ``bench_step.py``:

* ``water native``: ``Simulator.step(N)``, compiled water callback, no actuators;
* ``actuators native``: every actuator commanded (``bench_step._start_actuated``), stepped in C
  in the compiled loop;
* ``actuators python``: the same actuators stepped in Python over the compiled water (a tenth
  of the steps).

The table shows each case's median microseconds per step for both revisions and the median
over the repeats of each repeat's ratio this / baseline (below 1: this revision is faster).

    python benchmarks/bench_revisions.py --baseline ../main/src [--steps 5000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import uwsim

sys.path.insert(0, str(Path(__file__).parent))
from bench_step import DT, _start, _start_actuated, load_before  # noqa: E402

VEHICLES = ("lauv", "odin", "bluerov2")
INTEGRATORS = ("Euler", "RK4")


def _timed(fn, n: int) -> float:
    t0 = time.perf_counter()
    fn(n)
    return (time.perf_counter() - t0) / n


def cases(package, vehicle: str, integrator: str, steps: int) -> dict:
    """name -> (step function, steps, simulator, start) for one revision."""
    current = [0.2, -0.1, 0.0]

    def sim(**paths):
        return package.Simulator(vehicle, dt=DT, integrator=integrator, current=current, native=True, **paths)

    water, act, act_py = sim(), sim(native_actuators=True), sim(native_actuators=False)
    assert act.compute_paths["actuators"] == "compiled" and act_py.compute_paths["actuators"] == "python"
    return {"water native": (water.step, steps, water, _start),
            "actuators native": (act.step, steps, act, _start_actuated),
            "actuators python": (act_py.step, max(steps // 10, 1), act_py, _start_actuated)}


def bench(baseline, vehicle: str, integrator: str, steps: int, repeats: int) -> dict:
    """Each case's (median s/step this, median s/step baseline, median ratio this / baseline)."""
    this, base = cases(uwsim, vehicle, integrator, steps), cases(baseline, vehicle, integrator, steps)
    times = {name: ([], []) for name in this}
    for _ in range(repeats):
        for name in this:
            for revision, out in ((this, times[name][0]), (base, times[name][1])):
                fn, n, sim, start = revision[name]
                start(sim)
                out.append(_timed(fn, n))
    return {name: (statistics.median(t), statistics.median(b), statistics.median(x / y for x, y in zip(t, b)))
            for name, (t, b) in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="src folder of the other checkout")
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--vehicles", nargs="+", default=list(VEHICLES))
    parser.add_argument("--integrators", nargs="+", default=list(INTEGRATORS))
    args = parser.parse_args()
    baseline = load_before(args.baseline)
    print(f"this: {Path(uwsim.__file__).parent}\nbaseline: {Path(baseline.__file__).parent}")
    print(f"dt = {DT} s, {args.repeats} interleaved repeats of {args.steps} steps, medians\n")
    row = "| {:8} | {:10} | {:16} | {:>12} | {:>16} | {:>17} |"
    print(row.format("vehicle", "integrator", "case", "us/step this", "us/step baseline", "this / baseline"))
    print(row.format("-" * 8, "-" * 10, "-" * 16, "-" * 12, "-" * 16, "-" * 17))
    for vehicle in args.vehicles:
        for integrator in args.integrators:
            for name, (t, b, ratio) in bench(baseline, vehicle, integrator, args.steps, args.repeats).items():
                print(row.format(vehicle, integrator, name, f"{t * 1e6:.2f}", f"{b * 1e6:.2f}", f"{ratio:.3f}"))


if __name__ == "__main__":
    main()
