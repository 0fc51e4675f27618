"""Per-control-step time of the navigation filter with and without latency compensation.

The LAUV's sensor suite reads an analytic level circle (1.5 m/s, 40 m radius, 11 m depth) at
10 Hz for ``--steps`` control steps, with a USBL fix every 30 s; the readings are drawn once
(seed 3) and then fed to :class:`uwsim.navigation.ekf.ErrorStateEkf` (18 error states) built as
a run builds it (history of 2.07 s: the USBL's largest latency plus one control step):

* ``compensated``: each reading fused at its own time (state history, H Phi^-1);
* ``on arrival``: ``compensate_latency=False`` (no history: only the present state is kept).

The two cases run in one process, interleaved over ``--repeats`` repeats. Prints the median
microseconds per control step of each and their ratio.

    python benchmarks/bench_navigation.py [--steps 600] [--repeats 5]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from uwsim.dynamics import frames
from uwsim.navigation.ekf import ErrorStateEkf, FilterNoise, LeverArms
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


def time_filter(spec, readings, compensate: bool) -> float:
    """Median microseconds per control step of one pass over the readings."""
    ekf = ErrorStateEkf(FilterNoise.from_specs(spec, RHO, G), G, LeverArms.from_specs(spec, (0.0, 0.0, 0.0)),
                        history_s=max_lag_s(spec, DT), compensate_latency=compensate)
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
    args = ap.parse_args()
    spec = load_sensor_specs("lauv")
    suite = SensorSuite(spec, seed=3, rho=RHO, g=G, fix_period=30.0)
    readings = [suite.sample(circle_truth(DT * k)) for k in range(args.steps)]
    results = {True: [], False: []}
    for _ in range(args.repeats):
        for compensate in (True, False):
            results[compensate].append(time_filter(spec, readings, compensate))
    on, off = np.median(results[True]), np.median(results[False])
    print(f"filter per control step, median of {args.repeats} repeats x {args.steps} steps:")
    print(f"  compensated   {on:8.1f} us")
    print(f"  on arrival    {off:8.1f} us")
    print(f"  ratio compensated / on arrival: {on / off:.2f}")


if __name__ == "__main__":
    main()
