"""The default linear MPC step of this checkout against another revision's, in one process.

The other revision's package (``--baseline``: the ``src`` folder of another checkout, e.g. a
``git worktree`` of main) is imported as ``uwsim_before`` (``bench_step.load_before``) beside
``uwsim``. Each revision's default LinearMPCController flies bench_mpc.py's manoeuvre (LAUV from
1.5 m/s at 5 m depth to heading 30 deg, depth 8 m; dt = 0.1 s, N = 20) on its own Simulator of
this checkout (RK4, 10 ms), through bench_mpc's loop (``run_case``: the rows "linear MPC" and
"linear MPC baseline"): the two stepped in lockstep, one step of each in turn, so that machine
load hits them alike, each controller call inside ``blas_single_thread`` (BLAS and LAPACK on one
thread). Cases (``--inputs``):

* ``wrench``: 12 states, 6 body-wrench inputs, input bounds only (bench_mpc's WRENCH; the
  default QP solver there is DAQP);
* ``actuators``: propeller and four fins, actuator lags as states (17 states, 5 inputs), rate
  and soft bounds (bench_mpc's ACTUATORS; OSQP).

Per revision: the pipeline its info names, the median and p99 of the controller's wall time
per step, its phases (medians of ``qp_update_time``: the QP's data written, the condensing
included; ``qp_time``: the QP solver; the rest: model step, reference, glue), and the
closed-loop cost (bench_mpc's); then the median over steps of this / baseline at the same
step, the p99 ratio, the cost difference, and the load average before and after.

    python benchmarks/bench_linear_mpc.py --baseline ../main/src [--steps 300] [--inputs both]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import uwsim

sys.path.insert(0, str(Path(__file__).parent))
from _common import load_average  # noqa: E402
from bench_mpc import CASES, Loop, run_case  # noqa: E402
from bench_step import load_before  # noqa: E402


def run(baseline, inputs: str, steps: int) -> tuple[Loop, Loop]:
    """(this checkout's, the baseline's) default linear MPC over ``steps`` steps of one case."""
    loops = run_case(CASES[inputs], steps, skip_slow=True, only=["linear MPC", "linear MPC baseline"],
                     baseline=baseline, baseline_methods=("linear MPC",))
    return loops["linear MPC"], loops["linear MPC baseline"]


def _phases(loop: Loop, key: str) -> np.ndarray:
    """One phase's time per step (s): ``key`` of each step's info.extra."""
    return np.array([extra[key] for extra in loop.extras])


def report(inputs: str, this: Loop, base: Loop, load_at_start: str, steps: int):
    print(f"\n{inputs}: {CASES[inputs].title}; {steps} steps, interleaved; "
          f"load average (1, 5, 15 min) before ({load_at_start}), after ({load_average()})")
    for name, loop in (("this", this), ("baseline", base)):
        t = np.array(loop.times) * 1e3
        updates, solves = _phases(loop, "qp_update_time"), _phases(loop, "qp_time")
        upd, sol = np.median(updates) * 1e3, np.median(solves) * 1e3
        rest = np.median(t - (updates + solves) * 1e3)
        print(f"  {name:8}  median {np.median(t):.3f} ms  p99 {np.percentile(t, 99):.3f} ms   "
              f"qp update {upd:.3f}  qp solve {sol:.3f}  rest {rest:.3f} ms   "
              f"[{loop.extras[-1].get('pipeline', '')}]")
    ratio = np.array(this.times) / np.array(base.times)
    p99 = np.percentile(this.times, 99) / np.percentile(base.times, 99)
    ratio_upd = np.median(_phases(this, "qp_update_time") / _phases(base, "qp_update_time"))
    print(f"  this / baseline: median of per-step ratios {np.median(ratio):.3f} (quartiles "
          f"{np.percentile(ratio, 25):.3f}-{np.percentile(ratio, 75):.3f}), p99 ratio {p99:.3f}, "
          f"qp update {ratio_upd:.3f}; closed-loop cost this / baseline - 1 = {this.cost / base.cost - 1:+.1e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="src folder of the other checkout")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--inputs", choices=["wrench", "actuators", "both"], default="both")
    args = parser.parse_args()
    baseline = load_before(args.baseline)
    print(f"this: {Path(uwsim.__file__).parent}\nbaseline: {Path(baseline.__file__).parent}")
    for inputs in (("wrench", "actuators") if args.inputs == "both" else (args.inputs,)):
        load = load_average()
        this, base = run(baseline, inputs, args.steps)
        report(inputs, this, base, load, args.steps)


if __name__ == "__main__":
    main()
