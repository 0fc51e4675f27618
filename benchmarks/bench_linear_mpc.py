"""The default linear MPC step of this checkout against another revision's, in one process.

The other revision's package (``--baseline``: the ``src`` folder of another checkout, e.g. a
``git worktree`` of main) is imported as ``uwsim_before`` (``bench_step.load_before``) beside
``uwsim``. Each revision flies bench_mpc.py's manoeuvre (LAUV from 1.5 m/s at 5 m depth to
heading 30 deg, depth 8 m; dt = 0.1 s, N = 20) with its own default LinearMPCController on
its own Simulator (RK4, 10 ms), the two stepped in lockstep (interleaved, the order swapped
every step), so that machine load hits them alike. Cases (``--inputs``):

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
import dataclasses
import importlib
import os
import sys
import time
from pathlib import Path

import numpy as np

import uwsim

sys.path.insert(0, str(Path(__file__).parent))
from bench_mpc import ACTUATORS, CASES, DT, ETA0, NU0, SETPOINT, WRENCH, wrap_error  # noqa: E402
from bench_step import load_before  # noqa: E402

SETTINGS = {"wrench": WRENCH, "actuators": ACTUATORS}


def _settings(package, settings: dict):
    """bench_mpc's settings as ``package``'s LinearMPCSettings (its own Setpoint and SoftBound)."""
    common = _module(package, "controllers.mpc_common")
    own = {}
    for key, value in settings.items():
        if dataclasses.is_dataclass(value):
            value = getattr(common, type(value).__name__)(**dataclasses.asdict(value))
        elif isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
            value = tuple(getattr(common, type(v).__name__)(**dataclasses.asdict(v)) for v in value)
        own[key] = value
    return _module(package, "controllers.linear_mpc").LinearMPCSettings(**own)


def _module(package, name: str):
    return importlib.import_module(f"{package.__name__}.{name}")


class Loop:
    """One revision's default linear MPC closing the loop on its own simulator, and its log."""

    def __init__(self, package, inputs: str):
        base = _module(package, "controllers.base")
        self.case = CASES[inputs]
        self.controller = _module(package, "controllers.linear_mpc").LinearMPCController(
            _settings(package, SETTINGS[inputs]))
        self.sim = sim = package.Simulator("lauv", dt=0.01, integrator="RK4")
        sim.reset(ETA0, NU0)
        context = (base.ControlContext(params=sim.params, dt=DT) if inputs == "wrench" else
                   base.ControlContext(params=sim.params, dt=DT, actuator_names=sim.actuators.names,
                                       actuators=sim.actuators,
                                       actuator_outputs=lambda: np.concatenate([sim.thrusts, sim.fin_angles])))
        self.controller.reset(context)
        self.Q, self.R, self.Rd = self.case.weights()
        self.u_ss = self.case.steady_input(uwsim.Simulator("lauv", dt=0.01, integrator="RK4"))
        self.u_prev = np.zeros(self.R.shape[0])
        self.times, self.updates, self.solves = [], [], []
        self.cost, self.pipeline = 0.0, ""

    def step(self):
        sim = self.sim
        eta, nu = sim.eta, sim.nu
        t0 = time.perf_counter()
        command, info = self.controller(sim.time, eta, nu)
        self.times.append(time.perf_counter() - t0)
        self.updates.append(info.extra["qp_update_time"])
        self.solves.append(info.extra["qp_time"])
        self.pipeline = info.extra.get("pipeline", "")
        u = np.asarray(info.extra["u"], float)
        x = np.concatenate([eta, nu])
        e = wrap_error(x - SETPOINT.state())
        e[0:2] = 0.0  # course reference: position north and east are free
        du, dd = u - self.u_ss, u - self.u_prev
        self.cost += float(e @ self.Q @ e + du @ self.R @ du + dd @ self.Rd @ dd)
        self.u_prev = u
        if command.actuators is not None:
            sim.set_actuator_commands(command.actuators)
        else:
            sim.apply_body_wrench(command.wrench_b)
        sim.step(10)


def run(baseline, inputs: str, steps: int) -> tuple[Loop, Loop]:
    this, base = Loop(uwsim, inputs), Loop(baseline, inputs)
    for k in range(steps):
        for loop in ((this, base) if k % 2 == 0 else (base, this)):
            loop.step()
    return this, base


def report(inputs: str, this: Loop, base: Loop, load_at_start: tuple, steps: int):
    print(f"\n{inputs}: {CASES[inputs].title}; {steps} steps, interleaved; "
          f"load average (1, 5, 15 min) before {load_at_start}, after {tuple(round(x, 2) for x in os.getloadavg())}")
    for name, loop in (("this", this), ("baseline", base)):
        t = np.array(loop.times) * 1e3
        upd, sol = np.median(loop.updates) * 1e3, np.median(loop.solves) * 1e3
        rest = np.median(t - (np.array(loop.updates) + np.array(loop.solves)) * 1e3)
        print(f"  {name:8}  median {np.median(t):.3f} ms  p99 {np.percentile(t, 99):.3f} ms   "
              f"qp update {upd:.3f}  qp solve {sol:.3f}  rest {rest:.3f} ms   [{loop.pipeline}]")
    ratio = np.array(this.times) / np.array(base.times)
    p99 = np.percentile(this.times, 99) / np.percentile(base.times, 99)
    ratio_upd = np.median(np.array(this.updates) / np.array(base.updates))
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
        load = tuple(round(x, 2) for x in os.getloadavg())
        this, base = run(baseline, inputs, args.steps)
        report(inputs, this, base, load, args.steps)


if __name__ == "__main__":
    main()
