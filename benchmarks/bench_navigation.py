"""Per-control-step time of the navigation filter with and without latency compensation.

The LAUV's sensor suite reads an analytic level circle (1.5 m/s, 40 m radius, 11 m depth) once
per control step (``--dt``, 0.1 s by default) for ``--steps`` control steps, with a USBL fix
every 30 s; the readings are drawn once (seed 3) and then fed to
:class:`uwsim.navigation.ekf.ErrorStateEkf` (18 error states) built as a run builds it (history
of ``max_lag_s``: the USBL's largest latency plus one control step, 1.73 s at dt 0.1):

* ``compensated``: each reading fused at its own time (state history, H Phi^-1);
* ``on arrival``: ``compensate_latency=False`` (no history: only the present state is kept).

The two cases run in one process, interleaved over ``--repeats`` repeats. Prints the median
microseconds per control step of each and their ratio. ``--dt``: the control step (s), at which
the IMU is read too (0.01: 100 Hz, a history of ~165 entries). ``--before DIR``: the same two
cases on the ``uwsim`` package in DIR (the src folder of another checkout, loaded as
``uwsim_before`` by ``bench_step.load_before``), interleaved with the rest, and the ratios
after / before.

    python benchmarks/bench_navigation.py [--steps 600] [--repeats 5] [--dt 0.1] [--before DIR]
"""

from __future__ import annotations

import argparse
import importlib
import math
import time

import numpy as np

from uwsim.dynamics import frames
from uwsim.navigation.loop import max_lag_s
from uwsim.navigation.sensors import SensorSuite, TruthSample, specific_force_b
from uwsim.navigation.specs import load_sensor_specs

G, RHO, DT = 9.81, 1025.0, 0.1


def circle_truth(t: float, speed=1.5, radius=40.0, depth=11.0) -> TruthSample:
    """Level circle at constant speed and depth, psi = speed t / radius."""
    psi = speed / radius * t
    nu = np.array([speed, 0.0, 0.0, 0.0, 0.0, speed / radius])
    R = frames.rotation_from_euler(0.0, 0.0, psi)
    eta = np.array([radius * math.sin(psi), radius * (1.0 - math.cos(psi)), depth, 0.0, 0.0, psi])
    return TruthSample(t, eta, nu, specific_force_b(R, nu, np.zeros(6), G), np.array([0.2, 0.1, 0.0]), 30.0)


def time_filter(spec, readings, compensate: bool, dt: float = DT, ekf_module=None) -> float:
    """Median microseconds per control step of one pass over the readings; ekf_module: the
    ``navigation.ekf`` module whose filter runs (this tree's when None)."""
    ekf_module = ekf_module or importlib.import_module("uwsim.navigation.ekf")
    ekf = ekf_module.ErrorStateEkf(ekf_module.FilterNoise.from_specs(spec, RHO, G), G,
                                   ekf_module.LeverArms.from_specs(spec, (0.0, 0.0, 0.0)),
                                   history_s=max_lag_s(spec, dt), compensate_latency=compensate)
    t0 = circle_truth(0.0)
    ekf.initialize(0.0, t0.eta_n[:3], t0.R_nb @ t0.nu_b[:3], t0.R_nb, 1.0, 0.05, np.full(3, 0.01))
    times = []
    for step in readings:
        start = time.perf_counter()
        for m in step:
            ekf.process(m)
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--dt", type=float, default=DT, help="control step (s), the IMU read at each")
    ap.add_argument("--before", metavar="DIR", help="a folder holding an earlier uwsim package to compare")
    args = ap.parse_args()
    spec = load_sensor_specs("lauv")
    suite = SensorSuite(spec, seed=3, rho=RHO, g=G, fix_period=30.0)
    readings = [suite.sample(circle_truth(args.dt * k)) for k in range(args.steps)]
    modules = {"": None}
    if args.before is not None:
        from bench_step import load_before

        load_before(args.before)
        modules[", before"] = importlib.import_module("uwsim_before.navigation.ekf")
    results = {(c, tree): [] for tree in modules for c in (True, False)}
    for _ in range(args.repeats):
        for tree, module in modules.items():
            for compensate in (True, False):
                results[compensate, tree].append(time_filter(spec, readings, compensate, args.dt, module))
    med = {key: float(np.median(v)) for key, v in results.items()}
    print(f"filter per control step (dt {args.dt} s), median of {args.repeats} repeats x {args.steps} steps:")
    for tree in modules:
        on, off = med[True, tree], med[False, tree]
        print(f"  compensated{tree:9s} {on:8.1f} us")
        print(f"  on arrival{tree:10s} {off:8.1f} us")
        print(f"  ratio compensated / on arrival{tree}: {on / off:.2f}")
    if args.before is not None:
        for c, name in ((True, "compensated"), (False, "on arrival")):
            print(f"  {name}: after / before = {med[c, ''] / med[c, ', before']:.3f}")


if __name__ == "__main__":
    main()
