"""Steps per second of a hydrodynamic Simulator against plain MuJoCo.

For each vehicle ("lauv", "odin") and integrator ("Euler", "RK4") at dt = 1e-3, on
the Simulator's own MjModel/MjData:

* ``mj_step loop``: plain ``mujoco.mj_step(m, d)`` in a Python loop, no callback
  (the model of a Simulator, gravity off so the unbuoyed body stays clear of the seabed);
* ``mj_step nstep``: plain ``mujoco.mj_step(m, d, nstep=N)``, no callback, no Python loop;
* ``Simulator python``: ``Simulator.step(N)`` with the Python water callback (native=False);
* ``native, Python loop``: the compiled callback installed and ``mj_step`` called N times
  from Python (the body-wrench step before the loop moved into C);
* ``Simulator native``: ``Simulator.step(N)`` with the compiled callback (the loop in C);
* ``native step(1) loop``: ``Simulator.step(1)`` called N times (per-call overhead included);
* ``actuators step(1) loop``: the same through the actuators stepped in C;
* with ``--before DIR``: ``... , before``, the two step(1) loops on the ``uwsim`` package in
  ``DIR`` (e.g. ``git archive`` of an earlier commit's ``src``), loaded alongside as
  ``uwsim_before`` and interleaved with the rest: a before/after ratio from one run;
* ``actuators python``: ``Simulator.step(N)`` through the vehicle's actuators (all of them
  commanded, LAUV: propeller and four fins; ODIN: eight thrusters) stepped in Python every
  physics step over the compiled callback (``native_actuators=False``: the path before);
* ``actuators native``: the same with the actuators stepped in C in the compiled loop;
* ``GM python``: ``Simulator.step(N)`` in a Gauss-Markov current (speed, direction and
  vertical angle sampled every 0.5 s, joined linearly), Python callback (native=False);
* ``GM native``: the same current on the compiled callback (segments handed over from
  Python before the steps that need them).

The constant-current cases use the current [0.2, -0.1, 0] m/s (NED).
All in one process, the cases interleaved, ``--repeats`` repeats of ``--steps`` steps
(the Python callback and Python actuator cases run a tenth of them, they are slow); the
table shows the median microseconds per step, steps per second, and the median over the
repeats of each repeat's ratio to the mj_step loop (robust to a machine whose load
changes between repeats).

    python benchmarks/bench_step.py [--steps 5000] [--repeats 5] [--dt 0.001] [--before DIR]
"""

from __future__ import annotations

import argparse
import importlib.util
import platform
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

import uwsim

VEHICLES = ("lauv", "odin")
INTEGRATORS = ("Euler", "RK4")
DT = 1e-3


def _start(sim: uwsim.Simulator) -> None:
    """A moving, turning vehicle in a current with a held wrench (same for every case)."""
    sim.reset(eta=[0.0, 0.0, 5.0, 0.1, -0.1, 0.3], nu=[1.0, 0.1, -0.1, 0.05, 0.1, -0.05])
    sim.apply_body_wrench([20.0, 1.0, -1.0, 0.1, 0.5, -0.5])


def _start_actuated(sim: uwsim.Simulator) -> None:
    """:func:`_start`, and every actuator commanded to 40 % of its range, signs alternating."""
    _start(sim)
    act = sim.actuators
    highs = [t.command_max for t in act.thrusters] + [f.angle_limit for f in act.fins]
    sim.set_actuator_commands([0.4 * hi * (-1) ** i for i, hi in enumerate(highs)])


def _timed(fn, n: int) -> float:
    t0 = time.perf_counter()
    fn(n)
    return (time.perf_counter() - t0) / n


def gauss_markov() -> uwsim.GaussMarkovCurrent:
    """A slowly wandering current about 0.3 m/s (a new one per Simulator: each owns its path)."""
    return uwsim.GaussMarkovCurrent(
        speed=uwsim.GaussMarkovChannel(mean=0.3, sigma=0.1, tau=20.0, lo=0.0, hi=0.6),
        direction=uwsim.GaussMarkovChannel(mean=0.5, sigma=0.3, tau=30.0),
        vertical=uwsim.GaussMarkovChannel(mean=0.0, sigma=0.05, tau=30.0, lo=-0.2, hi=0.2),
        sample_period=0.5,
    )


def load_before(folder: str):
    """The ``uwsim`` package in ``folder`` (its ``uwsim/__init__.py``), imported as ``uwsim_before``."""
    name = "uwsim_before"
    init = Path(folder) / "uwsim" / "__init__.py"
    if not init.is_file():
        raise SystemExit(f"{folder}: no uwsim/__init__.py there (give the src folder of another checkout)")
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(init.parent)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def step_one_loop(sim):
    """``sim.step(1)`` called n times."""
    def loop(n):
        for _ in range(n):
            sim.step(1)

    return loop


def bench(vehicle: str, integrator: str, steps: int, repeats: int, dt: float,
          before=None) -> dict[str, tuple[float, float]]:
    """Each case's (median seconds per step, median ratio to the mj_step loop); ``before``: an
    earlier uwsim package (:func:`load_before`) whose step(1) loops run too."""
    current = [0.2, -0.1, 0.0]
    py = uwsim.Simulator(vehicle, dt=dt, integrator=integrator, current=current, native=False)
    nat = uwsim.Simulator(vehicle, dt=dt, integrator=integrator, current=current, native=True)
    act_py = uwsim.Simulator(vehicle, dt=dt, integrator=integrator, current=current, native=True,
                             native_actuators=False)
    act_nat = uwsim.Simulator(vehicle, dt=dt, integrator=integrator, current=current, native=True,
                              native_actuators=True)
    gm_py = uwsim.Simulator(vehicle, dt=dt, integrator=integrator, current=gauss_markov(), native=False)
    gm_nat = uwsim.Simulator(vehicle, dt=dt, integrator=integrator, current=gauss_markov(), native=True)
    assert nat.native and gm_nat.native and not py.native and not gm_py.native
    assert act_py.compute_paths["actuators"] == "python" and act_nat.compute_paths["actuators"] == "compiled"
    # the plain baseline: the same model without water, and without gravity so that the
    # unbuoyed body does not fall onto the seabed (contacts would add cost of their own)
    plain = uwsim.Simulator(vehicle, dt=dt, integrator=integrator, current=current, native=False)
    plain.model.opt.gravity[:] = 0.0
    m, d = plain.model, plain.data

    def mj_loop(n):
        for _ in range(n):
            mujoco.mj_step(m, d)

    def mj_nstep(n):
        mujoco.mj_step(m, d, nstep=n)

    def native_python_loop(n):
        with nat.water.installed():
            for _ in range(n):
                mujoco.mj_step(nat.model, nat.data)

    few = max(steps // 10, 1)
    cases = {
        "mj_step loop": (mj_loop, steps, plain, _start),
        "mj_step nstep": (mj_nstep, steps, plain, _start),
        "Simulator python": (py.step, few, py, _start),
        "native, Python loop": (native_python_loop, steps, nat, _start),
        "Simulator native": (nat.step, steps, nat, _start),
        "native step(1) loop": (step_one_loop(nat), steps, nat, _start),
        "actuators step(1) loop": (step_one_loop(act_nat), steps, act_nat, _start_actuated),
        "actuators python": (act_py.step, few, act_py, _start_actuated),
        "actuators native": (act_nat.step, steps, act_nat, _start_actuated),
        "GM python": (gm_py.step, few, gm_py, _start),
        "GM native": (gm_nat.step, steps, gm_nat, _start),
    }
    if before is not None:
        for name, start in (("native step(1) loop, before", _start), ("actuators step(1) loop, before", _start_actuated)):
            sim = before.Simulator(vehicle, dt=dt, integrator=integrator, current=current, native=True,
                                   native_actuators=True)
            cases[name] = (step_one_loop(sim), steps, sim, start)
    times = {name: [] for name in cases}
    for _ in range(repeats):
        for name, (fn, n, sim, start) in cases.items():
            start(sim)  # no callback is installed outside step(): mj_step stays plain
            times[name].append(_timed(fn, n))
    base = times["mj_step loop"]
    return {name: (statistics.median(t), statistics.median(x / b for x, b in zip(t, base)))
            for name, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--dt", type=float, default=DT)
    parser.add_argument("--vehicles", nargs="+", default=list(VEHICLES))
    parser.add_argument("--integrators", nargs="+", default=list(INTEGRATORS))
    parser.add_argument("--before", metavar="DIR", help="a folder holding an earlier uwsim package to compare")
    args = parser.parse_args()
    before = None if args.before is None else load_before(args.before)

    print(f"mujoco {mujoco.__version__}, numpy {np.__version__}, Python {platform.python_version()}, "
          f"{platform.machine()} {platform.processor() or ''}".rstrip())
    print(f"dt = {args.dt} s, {args.repeats} interleaved repeats of {args.steps} steps, medians\n")
    row = "| {:7} | {:10} | {:30} | {:>8} | {:>9} | {:>14} |"
    print(row.format("vehicle", "integrator", "case", "us/step", "steps/s", "x mj_step loop"))
    print(row.format("-" * 7, "-" * 10, "-" * 30, "-" * 8, "-" * 9, "-" * 14))
    for vehicle in args.vehicles:
        for integrator in args.integrators:
            result = bench(vehicle, integrator, args.steps, args.repeats, args.dt, before)
            for name, (t, ratio) in result.items():
                print(row.format(vehicle, integrator, name, f"{t * 1e6:.2f}", f"{1 / t:.0f}", f"{ratio:.2f}"))
            for name in [n for n in result if n.endswith(", before")]:
                after, was = result[name.removesuffix(", before")][1], result[name][1]
                print(f"{vehicle} {integrator} {name.removesuffix(', before')}: after / before = {after / was:.3f}")


if __name__ == "__main__":
    main()
