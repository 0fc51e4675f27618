"""Per-call time of ODIN's control allocation: clipped pseudo-inverse against OSQP.

ODIN's eight thrusters, allocation matrix from the model's sites, thrust bounds from
``models/odin/actuators.toml``. Two wrench sequences, ``--calls`` calls each:

* ``smooth``: a slowly turning wrench, as a control loop at 20 Hz would ask for
  (consecutive problems alike: OSQP's warm start helps); about a third of the calls
  saturate a thruster;
* ``random``: independent random wrenches (consecutive problems unrelated: the warm
  start is of little use); most of them saturate.

Cases, in one process, interleaved over ``--repeats`` repeats:

* ``pinv``: :class:`uwsim.plant.allocation.PseudoInverseAllocator` ``.solve`` (clipped);
* ``qp``: :class:`uwsim.plant.allocation.QPAllocator` ``.solve``: OSQP set up once,
  ``update(q=...)`` in place, warm-started, then polished to the exact optimum;
* ``qp vehicle``: :meth:`uwsim.plant.allocation.ActuatorAllocator.allocate` (bounds from
  faults and speed, commands out): what ``Simulator.set_desired_wrench`` calls.

Prints median and 99th percentile microseconds per call, OSQP's median iterations,
and how often the QP's weighted error beat the clipped pseudo-inverse's.

    python benchmarks/bench_allocation.py [--calls 5000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import osqp

import uwsim
from uwsim.plant.allocation import ActuatorAllocator, PseudoInverseAllocator, QPAllocator

TARGET_US = 100.0
"""Target median time of the OSQP allocator per call (microseconds)."""


def sequences(calls: int, seed: int = 0) -> dict[str, np.ndarray]:
    """The wrench sequences (calls x 6, N and N m)."""
    rng = np.random.default_rng(seed)
    t = np.arange(calls) * 0.05
    phase = rng.uniform(0, 2 * np.pi, 6)
    amplitude = np.array([90.0, 90.0, 100.0, 25.0, 25.0, 25.0])
    smooth = amplitude * np.sin(0.2 * t[:, None] * np.array([1.0, 1.3, 0.7, 1.1, 0.9, 1.7]) + phase)
    random = rng.normal(size=(calls, 6)) * np.array([80.0, 80.0, 80.0, 20.0, 20.0, 20.0])
    return {"smooth": smooth, "random": random}


def timed(fn, taus) -> tuple[np.ndarray, list]:
    out, results = np.empty(len(taus)), []
    for k, tau in enumerate(taus):
        t0 = time.perf_counter()
        r = fn(tau)
        out[k] = time.perf_counter() - t0
        results.append(r)
    return out, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    sim = uwsim.Simulator("odin")
    act = sim.actuators
    B = act.B_thrusters
    lo = np.array([t.thrust_min for t in act.thrusters])
    hi = np.array([t.thrust_max for t in act.thrusters])
    pinv = PseudoInverseAllocator(B, names=act.names)
    qp = QPAllocator(B, names=act.names, effort=act.allocation.effort)
    vehicle = ActuatorAllocator(act, "qp")
    nu0 = np.zeros(6)
    cases = {
        "pinv": lambda tau: pinv.solve(tau, lo, hi),
        "qp": lambda tau: qp.solve(tau, lo, hi),
        "qp vehicle": lambda tau: vehicle.allocate(tau, nu0, 0.0),
    }
    print(f"uwsim {uwsim.__version__}, osqp {osqp.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}, {platform.machine()}")
    print(f"ODIN, 8 thrusters, thrust in [{lo[0]:.0f}, {hi[0]:.0f}] N; {args.calls} calls x {args.repeats} repeats\n")
    print(f"{'sequence':<8} {'case':<11} {'median us':>10} {'p99 us':>8} {'OSQP iter':>9} {'saturated':>9}")
    for name, taus in sequences(args.calls).items():
        samples = {case: [] for case in cases}
        results = {}
        for _ in range(args.repeats):
            for case, fn in cases.items():
                t, res = timed(fn, taus)
                samples[case].append(t)
                results[case] = res
        for case in cases:
            t = np.concatenate(samples[case]) * 1e6
            res = results[case]
            iters = np.median([r.iterations for r in res]) if case != "pinv" else 0
            sat = np.mean([bool(r.saturated) for r in res])
            print(f"{name:<8} {case:<11} {np.median(t):>10.1f} {np.percentile(t, 99):>8.1f} {iters:>9.0f} {sat:>9.0%}")
        J_qp = np.array([r.weighted_error for r in results["qp"]])
        J_pinv = np.array([r.weighted_error for r in results["pinv"]])
        worse = np.mean(J_qp > J_pinv * (1 + 1e-9) + 1e-9)
        better = np.mean(J_qp < J_pinv * (1 - 1e-6) - 1e-9)
        print(f"{name:<8} QP weighted error below the clipped pseudo-inverse's in {better:.0%} of the calls, "
              f"above it in {worse:.0%}\n")
    print(f"target: OSQP median under {TARGET_US:.0f} us per call in Python")


if __name__ == "__main__":
    main()
