"""Steps per second of a hydrodynamic Simulator against plain MuJoCo.

For each vehicle ("lauv", "odin") and integrator ("Euler", "RK4") at dt = 1e-3, on
the Simulator's own MjModel/MjData:

* ``mj_step loop``: plain ``mujoco.mj_step(m, d)`` in a Python loop, no callback
  (the model of a Simulator, gravity off so the unbuoyed body stays clear of the seabed);
* ``mj_step nstep``: plain ``mujoco.mj_step(m, d, nstep=N)``, no callback, no Python loop;
* ``Simulator python``: ``Simulator.step(N)`` with the Python water callback (native=False);
* ``Simulator native``: ``Simulator.step(N)`` with the compiled callback;
* ``native step(1) loop``: ``Simulator.step(1)`` called N times (per-call overhead included);
* ``GM python``: ``Simulator.step(N)`` in a Gauss-Markov current (speed, direction and
  vertical angle sampled every 0.5 s, joined linearly), Python callback (native=False);
* ``GM native``: the same current on the compiled callback (segments handed over from
  Python before the steps that need them).

The constant-current cases use the current [0.2, -0.1, 0] m/s (NED).
All in one process, the cases interleaved, ``--repeats`` repeats of ``--steps`` steps
(the Python callback cases run a tenth of them, they are slow); the table shows the
median microseconds per step, steps per second, and the ratio to the mj_step loop.

    python benchmarks/bench_step.py [--steps 5000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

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


def bench(vehicle: str, integrator: str, steps: int, repeats: int) -> dict[str, float]:
    """Median seconds per step of each case."""
    current = [0.2, -0.1, 0.0]
    py = uwsim.Simulator(vehicle, dt=DT, integrator=integrator, current=current, native=False)
    nat = uwsim.Simulator(vehicle, dt=DT, integrator=integrator, current=current, native=True)
    gm_py = uwsim.Simulator(vehicle, dt=DT, integrator=integrator, current=gauss_markov(), native=False)
    gm_nat = uwsim.Simulator(vehicle, dt=DT, integrator=integrator, current=gauss_markov(), native=True)
    assert nat.native and gm_nat.native and not py.native and not gm_py.native
    # the plain baseline: the same model without water, and without gravity so that the
    # unbuoyed body does not fall onto the seabed (contacts would add cost of their own)
    plain = uwsim.Simulator(vehicle, dt=DT, integrator=integrator, current=current, native=False)
    plain.model.opt.gravity[:] = 0.0
    m, d = plain.model, plain.data

    def mj_loop(n):
        for _ in range(n):
            mujoco.mj_step(m, d)

    def mj_nstep(n):
        mujoco.mj_step(m, d, nstep=n)

    def native_loop(n):
        for _ in range(n):
            nat.step(1)

    cases = {
        "mj_step loop": (mj_loop, steps, plain),
        "mj_step nstep": (mj_nstep, steps, plain),
        "Simulator python": (py.step, max(steps // 10, 1), py),
        "Simulator native": (nat.step, steps, nat),
        "native step(1) loop": (native_loop, steps, nat),
        "GM python": (gm_py.step, max(steps // 10, 1), gm_py),
        "GM native": (gm_nat.step, steps, gm_nat),
    }
    times = {name: [] for name in cases}
    for _ in range(repeats):
        for name, (fn, n, sim) in cases.items():
            _start(sim)  # no callback is installed outside step(): mj_step stays plain
            times[name].append(_timed(fn, n))
    return {name: statistics.median(t) for name, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    print(f"mujoco {mujoco.__version__}, numpy {np.__version__}, Python {platform.python_version()}, "
          f"{platform.machine()} {platform.processor() or ''}".rstrip())
    print(f"dt = {DT} s, {args.repeats} interleaved repeats of {args.steps} steps, medians\n")
    row = "| {:7} | {:10} | {:20} | {:>8} | {:>9} | {:>14} |"
    print(row.format("vehicle", "integrator", "case", "us/step", "steps/s", "x mj_step loop"))
    print(row.format("-" * 7, "-" * 10, "-" * 20, "-" * 8, "-" * 9, "-" * 14))
    for vehicle in VEHICLES:
        for integrator in INTEGRATORS:
            result = bench(vehicle, integrator, args.steps, args.repeats)
            base = result["mj_step loop"]
            for name, t in result.items():
                print(row.format(vehicle, integrator, name, f"{t * 1e6:.2f}", f"{1 / t:.0f}", f"{t / base:.2f}"))


if __name__ == "__main__":
    main()
