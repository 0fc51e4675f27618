"""Cost per control step of holding odin_nmpc_traffic's attitude bounds: the shipped settings
against the previous ones and against the shipped ones without the midpoint rows.

Three ODIN closed loops in one process, stepped interleaved (one control step of each in turn),
from the start of odin_goal_ship_traffic (0, 0, 2 m) to its goal (30, 0) with its crossing ship,
no current; reports each variant's median controller time per step and its ratio to "before".

    before      q 100 per rad^2 on roll and pitch, slack 1e5 / 1e3, rd (0.01, 0.1), nodes only
    shipped     controllers/odin_nmpc_traffic.toml (q 1e4, slack 1e6 / 1e5, rd (0.1, 1), midpoints)
    no_mid      shipped with soft_bounds_midpoints = false

    PYTHONPATH=src python benchmarks/bench_soft_bounds.py [--steps 250]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from uwsim import Simulator
from uwsim.app.world import Ship, ships_positions_ne
from uwsim.controllers import make_controller
from uwsim.controllers.base import ControlContext, Target

VARIANTS = {
    "before": {"q_diag": [10.0, 10.0, 1000.0, 100.0, 100.0, 100.0] + [1.0] * 6,
               "rd_diag": [0.01, 0.01, 0.01, 0.1, 0.1, 0.1], "slack_weight": 1e5, "slack_weight_l1": 1e3,
               "soft_bounds_midpoints": False},
    "shipped": {},
    "no_mid": {"soft_bounds_midpoints": False},
}


def main(steps: int) -> dict:
    ship = Ship("ship", np.array([[15.0, -30.0], [15.0, 30.0]]), 1.5, False, 12.0, 4.0, 3.0)
    loops = {}
    for name, overrides in VARIANTS.items():
        sim = Simulator("odin", dt=0.01, integrator="RK4")
        sim.reset([0.0, 0.0, 2.0, 0.0, 0.0, 0.0], np.zeros(6))
        ctrl = make_controller("odin_nmpc_traffic", overrides)
        ctrl.reset(ControlContext(params=sim.params, dt=0.1, targets=[Target(np.array([30.0, 0.0, 2.0]), 0.5, 0.0)],
                                  ship_positions=lambda t: ships_positions_ne([ship], t)))
        loops[name] = (sim, ctrl, [])
    for _ in range(steps):
        for sim, ctrl, times in loops.values():
            t0 = time.perf_counter()
            cmd, _ = ctrl(sim.time, sim.eta, sim.nu)
            times.append(time.perf_counter() - t0)
            sim.apply_body_wrench(cmd.wrench_b)
            sim.step(10)
    median = {name: float(np.median(times)) for name, (_, _, times) in loops.items()}
    for name, m in median.items():
        print(f"{name:8s} median {1e3 * m:6.1f} ms/step   ratio to before {m / median['before']:.2f}")
    return median


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=250)
    main(parser.parse_args().steps)
