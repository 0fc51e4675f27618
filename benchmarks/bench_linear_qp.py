"""The linear MPC QP, sparse (LinearMPCProblem) against condensed (CondensedMPCProblem).

The sequence is real: the LAUV linear MPC on its propeller and four fins (the
``lauv_linear_mpc`` case of tests/test_closed_loop.py's FINS_STEP: nx = 17, the 12
vehicle states and the 5 actuator outputs, nu = 5, N = 20, a soft bound on theta,
input box and rate bounds), closing the loop on
uwsim.Simulator (RK4, 10 ms) for ``--steps`` control periods of 0.1 s. Every
step's QP data (Ad, Bd, cd, x0, x_ref, u_ref, u_prev; the model is relinearized
each step, so the matrices change every step) is recorded from the controller's
own problem, then replayed into fresh problems of both formulations built with
the same arguments, each with its class's default OSQP settings (and again at
eps 1e-4), interleaved step by step (the order alternating) so machine load hits
both alike, BLAS on one thread. Reported: median and 99th percentile of
update + solve, of update, of solve (ms), OSQP iterations, the largest
difference of the first input u[0] between the formulations (relative to the
input bound), and the ratio of the medians (sparse / condensed).

    python benchmarks/bench_linear_qp.py [--steps 300] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from test_closed_loop import FINS_STEP, make_controller

from uwsim import Simulator
from uwsim.controllers.base import ControlContext
from uwsim.controllers.condensed_qp import CondensedMPCProblem
from uwsim.controllers.linear_mpc import LinearMPCProblem
from uwsim.controllers.mpc_common import blas_single_thread

PROBLEM_ARGS = ("Rd", "u_min", "u_max", "du_max", "soft", "slack_l2", "slack_l1", "Ad_mask", "Bd_mask",
                "u_scale")


def record(steps: int):
    """(construction arguments, [update arguments per step]) of the LAUV fins linear MPC in closed loop."""
    sim = Simulator("lauv", dt=0.01, integrator="RK4")
    sim.reset([0, 0, 5, 0, 0, 0], [1.5, 0, 0, 0, 0, 0])
    ctrl = make_controller("lauv_linear_mpc", FINS_STEP["lauv_linear_mpc"])
    ctrl.reset(ControlContext(params=sim.params, dt=0.1, actuator_names=sim.actuators.names))
    problem = ctrl.problem
    calls = []
    original = problem.update

    def recording_update(Ad, Bd, cd, x0, x_ref, u_ref, u_prev, update_matrices=True):
        calls.append(tuple(np.array(a, float) for a in (Ad, Bd, cd, x0, x_ref, u_ref, u_prev)))
        return original(Ad, Bd, cd, x0, x_ref, u_ref, u_prev, update_matrices=update_matrices)

    problem.update = recording_update
    for _ in range(steps):
        cmd, _ = ctrl(sim.time, sim.eta, sim.nu)
        sim.set_actuator_commands(cmd.actuators)
        sim.step(10)
    p = problem
    construction = dict(nx=p.nx, nu=p.nu, N=p.N, Q=p.Q, R=p.R, P=p.P_N,
                        **{name: getattr(p, name) for name in PROBLEM_ARGS})
    return construction, calls


def replay(construction, calls, settings, repeat):
    """Per formulation: arrays of update, solve times (s), iterations and u[0], over repeat x steps."""
    results = {"sparse": {}, "condensed": {}}
    for r in range(repeat):
        problems = {"sparse": LinearMPCProblem(**construction, osqp_settings=settings),
                    "condensed": CondensedMPCProblem(**construction, osqp_settings=settings)}
        for k, args in enumerate(calls):
            order = ("sparse", "condensed") if (k + r) % 2 == 0 else ("condensed", "sparse")
            for name in order:
                qp = problems[name]
                t0 = time.perf_counter()
                qp.update(*args)
                t1 = time.perf_counter()
                sol = qp.solve()
                t2 = time.perf_counter()
                rec = results[name]
                for key, value in (("update", t1 - t0), ("solve", t2 - t1), ("step", t2 - t0),
                                   ("iterations", sol.iterations), ("ok", sol.ok)):
                    rec.setdefault(key, []).append(value)
                rec.setdefault("u0", []).append(sol.u[0])
        for name, qp in problems.items():
            assert qp.setup_count == 1, name
    return {name: {key: np.array(v) for key, v in rec.items()} for name, rec in results.items()}


def report(label, results, u_scale):
    print(f"\n{label}")
    print(f"{'':10s} {'update+solve ms':>17s} {'update ms':>15s} {'solve ms':>15s} {'iterations':>16s} {'failed':>6s}")
    print(f"{'':10s} {'median':>8s} {'p99':>8s} {'median':>7s} {'p99':>7s} {'median':>7s} {'p99':>7s} "
          f"{'median':>7s} {'max':>8s}")
    for name, rec in results.items():
        cells = []
        for key in ("step", "update", "solve"):
            ms = rec[key] * 1e3
            cells.append(f"{np.median(ms):7.3f} {np.percentile(ms, 99):7.3f}")
        it = rec["iterations"]
        print(f"{name:10s} {cells[0]:>17s} {cells[1]:>15s} {cells[2]:>15s} {np.median(it):7.0f} {it.max():8d} "
              f"{int((~rec['ok']).sum()):6d}")
    s, c = results["sparse"], results["condensed"]
    ratio = {key: np.median(s[key]) / np.median(c[key]) for key in ("step", "update", "solve")}
    du = np.abs(s["u0"] - c["u0"]) / u_scale
    print(f"ratio of medians sparse / condensed: update+solve {ratio['step']:.2f}, update {ratio['update']:.2f}, "
          f"solve {ratio['solve']:.2f}")
    print(f"max |u0 sparse - u0 condensed| / u_scale: {du.max():.2e} (median {np.median(du.max(axis=1)):.1e})")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3, help="replays of the sequence (fresh problems each)")
    args = ap.parse_args()
    with blas_single_thread():
        construction, calls = record(args.steps)
        print(f"LAUV fins linear MPC: nx = {construction['nx']}, nu = {construction['nu']}, "
              f"N = {construction['N']}, {len(construction['soft'])} soft bound(s), {len(calls)} steps x "
              f"{args.repeat}; {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, BLAS 1 thread")
        for label, settings in (("default settings of each class", None),
                                ("eps_abs = eps_rel = 1e-4", dict(eps_abs=1e-4, eps_rel=1e-4))):
            report(label, replay(construction, calls, settings, args.repeat), construction["u_scale"])


if __name__ == "__main__":
    main()
