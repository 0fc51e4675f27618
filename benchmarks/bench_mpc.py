"""Solve time per control step of uwsim's MPCs, each solver option, and do-mpc on the same problem.

The problem (LAUV, 12 states, 6 body-wrench inputs until the fin model lands, RK4 at the
control period dt = 0.1 s, N = 20): from 1.5 m/s at 5 m depth and heading 0, track
heading 30 deg, depth 8 m, speed 1.5 m/s, roll and pitch 0 (the LAUV_STEP case of the
closed-loop tests); quadratic tracking cost with the DARE terminal weight, box input
bounds, no rate bounds and no soft bounds (so that do-mpc gets exactly the same problem),
no current. Each method closes the loop on its own uwsim.Simulator (RK4, 10 ms), and
all methods are stepped in lockstep in one process (interleaved, so machine load hits
them alike). Reported per method: median and 99th percentile of the controller's wall
time per step, closed-loop cost sum_k |x_k - r|_Q^2 + |u_k - u_ss|_R^2 relative to IPOPT,
RMS heading / depth / speed error, real-time factor of the loop (controller + physics),
and the statuses (anything but "ok" is a fallback).

Methods:
  linear MPC       OSQP, relinearized and exactly discretized every step (Ax updated in place)
  linear MPC /5    the same, Jacobians renewed every 5th step (q, l, u and cd every step)
  linear MPC /0    linearized once (first step): only q, l, u change, OSQP never refactors
  NMPC ipopt       CasADi nlpsol IPOPT, exact Hessian, shifted warm start
  NMPC sqp-osqp    CasADi sqpmethod, Gauss-Newton Hessian, OSQP, 1 iteration per step
  NMPC sqp-qrqp    the same with qrqp (active set)
  NMPC rti         real-time iteration: one Gauss-Newton QP per step, OSQP updated in place
  do-mpc ipopt     do-mpc 5.x MPC on the same discrete model (our RK4 as a CasADi function),
                   same horizon, weights, bounds, start state and IPOPT options

    python benchmarks/bench_mpc.py [--steps 100] [--skip-slow]
"""

from __future__ import annotations

import argparse
import math
import platform
import time
import warnings

import numpy as np

from uwsim import Simulator, frames, load_params
from uwsim.controllers.base import ControlContext
from uwsim.controllers.linear_mpc import (
    LinearMPCController,
    LinearMPCSettings,
    dare_terminal_weight,
)
from uwsim.controllers.mpc_common import Setpoint, blas_single_thread
from uwsim.controllers.nmpc import NMPCController, NMPCSettings
from uwsim.prediction import PredictionModel, model_parameters

DT, N = 0.1, 20
Q = (0.0, 0.0, 1.0, 10.0, 1.0, 10.0, 10.0, 1.0, 1.0, 0.1, 0.1, 0.1)
R = (0.01,) * 6
U_MAX = np.array([20.0, 5.0, 5.0, 1.0, 5.0, 5.0])
SETPOINT = Setpoint(position=(0.0, 0.0, 8.0), euler_deg=(0.0, 0.0, 30.0), nu=(1.5, 0, 0, 0, 0, 0))
ETA0, NU0 = np.array([0.0, 0, 5.0, 0, 0, 0]), np.array([1.5, 0, 0, 0, 0, 0])
IPOPT = {"max_iter": 100, "tol": 1e-6, "acceptable_tol": 1e-4, "mu_strategy": "adaptive", "print_level": 0,
         "sb": "yes"}

COMMON = dict(horizon=N, q_diag=Q, r_diag=R, input_min=tuple(-U_MAX), input_max=tuple(U_MAX), soft_bounds=(),
              setpoint=SETPOINT, reference_kind="course", cruise_speed=1.5, terminal="dare")


class DoMpcController:
    """do-mpc's MPC on the same problem, behind uwsim's Controller protocol."""

    def __init__(self):
        import do_mpc

        self.do_mpc = do_mpc

    def reset(self, context: ControlContext):
        import casadi as ca

        do_mpc = self.do_mpc
        params = context.params
        model = PredictionModel(params)
        F = model.rk4(DT, 1)
        x_ref = SETPOINT.state()
        x_ref[0:2] = 0.0
        p0 = model_parameters()
        u_ss = np.clip(model.steady_input(x_ref, p0), -U_MAX, U_MAX)
        Ad, Bd, _ = model.discrete_linearization(x_ref, u_ss, p0, DT)
        P, _ = dare_terminal_weight(Ad, Bd, np.diag(Q), np.diag(R))
        m = do_mpc.model.Model("discrete", "SX")
        x = m.set_variable("_x", "x", (12, 1))
        u = m.set_variable("_u", "u", (6, 1))
        r = m.set_variable("_tvp", "r", (12, 1))  # the reference (course mode moves x, y)
        m.set_rhs("x", F(x, u, ca.DM(p0)))
        m.setup()
        mpc = do_mpc.controller.MPC(m)
        mpc.settings.n_horizon = N
        mpc.settings.t_step = DT
        mpc.settings.state_discretization = "discrete"
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"expand": True, "print_time": 0, **{f"ipopt.{k}": v for k, v in IPOPT.items()}}
        e = x - r
        lterm = ca.bilin(ca.DM(np.diag(Q)), e, e) + ca.bilin(ca.DM(np.diag(R)), u - u_ss, u - u_ss)
        mterm = ca.bilin(ca.DM(P), e, e)
        mpc.set_objective(lterm=lterm, mterm=mterm)
        mpc.bounds["lower", "_u", "u"] = -U_MAX
        mpc.bounds["upper", "_u", "u"] = U_MAX
        template = mpc.get_tvp_template()
        self._ref = x_ref.copy()

        def tvp_fun(t_now):
            for k in range(N + 1):
                template["_tvp", k, "r"] = self._ref
            return template

        mpc.set_tvp_fun(tvp_fun)
        mpc.setup()
        mpc.x0 = np.concatenate([ETA0, NU0])
        mpc.u0 = u_ss
        mpc.set_initial_guess()
        self.mpc = mpc

    def __call__(self, t, eta, nu):
        from uwsim.controllers.base import Command, ControllerInfo

        x = np.concatenate([eta, nu])
        ref = SETPOINT.state()
        ref[0:2] = x[0:2]
        ref[5] = x[5] + frames.wrap_angle(ref[5] - x[5])
        self._ref = ref
        t0 = time.perf_counter()
        u = np.asarray(self.mpc.make_step(x)).ravel()
        stats = self.mpc.solver_stats
        ok = bool(stats.get("success")) or stats.get("return_status") == "Solved_To_Acceptable_Level"
        return Command(wrench_b=np.clip(u, -U_MAX, U_MAX)), ControllerInfo(
            status="ok" if ok else "not_solved", solve_time=time.perf_counter() - t0)


def methods(skip_slow: bool):
    out = {
        "linear MPC": LinearMPCController(LinearMPCSettings(**COMMON)),
        "linear MPC /5": LinearMPCController(LinearMPCSettings(relinearize_every=5, **COMMON)),
        "linear MPC /0": LinearMPCController(LinearMPCSettings(relinearize_every=0, warm_start="previous",
                                                               **COMMON)),
        "NMPC rti": NMPCController(NMPCSettings(solver="rti", **COMMON)),
        "NMPC sqp-osqp": NMPCController(NMPCSettings(solver="sqp", qpsol="osqp", sqp_iterations=1, **COMMON)),
    }
    if not skip_slow:
        out["NMPC sqp-qrqp"] = NMPCController(NMPCSettings(solver="sqp", qpsol="qrqp", sqp_iterations=1, **COMMON))
        out["NMPC ipopt"] = NMPCController(NMPCSettings(solver="ipopt", ipopt_max_iter=IPOPT["max_iter"],
                                                        ipopt_tol=IPOPT["tol"], **COMMON))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out["do-mpc ipopt"] = DoMpcController()
        except ImportError:
            print("do-mpc is not installed (pip install 'uwsim[bench]'): skipped")
    return out


def stage_cost(x, u, u_ss):
    ref = SETPOINT.state()
    e = x - ref
    e[0:2] = 0.0
    e[3:6] = frames.wrap_angle(e[3:6])
    du = u - u_ss
    return float(e @ np.diag(Q) @ e + du @ np.diag(R) @ du)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--skip-slow", action="store_true", help="leave out IPOPT, qrqp and do-mpc")
    args = ap.parse_args()
    params = load_params("lauv")
    model = PredictionModel(params)
    x_ref = SETPOINT.state()
    u_ss = np.clip(model.steady_input(x_ref, model_parameters()), -U_MAX, U_MAX)
    ctrls = methods(args.skip_slow)
    sims, logs = {}, {}
    for name, c in ctrls.items():
        sim = Simulator("lauv", dt=0.01, integrator="RK4")
        sim.reset(ETA0, NU0)
        t0 = time.perf_counter()
        c.reset(ControlContext(params=sim.params, dt=DT))
        logs[name] = {"times": [], "cost": 0.0, "err": [], "status": {}, "build": time.perf_counter() - t0,
                      "wall": 0.0}
        sims[name] = sim
    for _ in range(args.steps):
        for name, c in ctrls.items():  # interleaved: every method sees the same machine load
            sim, log = sims[name], logs[name]
            w0 = time.perf_counter()
            eta, nu = sim.eta, sim.nu
            t0 = time.perf_counter()
            with blas_single_thread():
                cmd, info = c(sim.time, eta, nu)
            log["times"].append(time.perf_counter() - t0)
            log["status"][info.status] = log["status"].get(info.status, 0) + 1
            x = np.concatenate([eta, nu])
            log["cost"] += stage_cost(x, cmd.wrench_b, u_ss)
            log["err"].append([math.degrees(frames.wrap_angle(x[5] - math.radians(30))), x[2] - 8.0, x[6] - 1.5])
            sim.apply_body_wrench(cmd.wrench_b)
            sim.step(10)
            log["wall"] += time.perf_counter() - w0
    ref_cost = logs.get("NMPC ipopt", logs["linear MPC"])["cost"]
    print(f"uwsim MPC benchmark: LAUV, 12 states, 6 wrench inputs, N = {N}, dt = {DT} s, {args.steps} "
          f"closed-loop steps ({args.steps * DT:.0f} s), methods interleaved")
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    hdr = (f"{'method':<15} {'median ms':>9} {'p99 ms':>8} {'cost vs ipopt':>13} {'rms psi deg':>11} "
           f"{'rms z m':>8} {'rms u m/s':>9} {'RTF':>6} {'build s':>7}  statuses")
    print(hdr)
    print("-" * len(hdr))
    medians = {}
    for name, log in logs.items():
        ts = np.array(log["times"]) * 1e3
        err = np.array(log["err"])
        rms = np.sqrt(np.mean(err ** 2, axis=0))
        medians[name] = np.median(ts)
        rel = 100.0 * (log["cost"] / ref_cost - 1.0)
        print(f"{name:<15} {np.median(ts):>9.2f} {np.percentile(ts, 99):>8.2f} {rel:>+12.2f}% {rms[0]:>11.3f} "
              f"{rms[1]:>8.4f} {rms[2]:>9.4f} {args.steps * DT / log['wall']:>6.1f} {log['build']:>7.2f}  "
              f"{log['status']}")
    if "do-mpc ipopt" in medians:
        fastest = min((m for n, m in medians.items() if n.startswith("NMPC")))
        print(f"\ndo-mpc / NMPC ipopt median time: {medians['do-mpc ipopt'] / medians['NMPC ipopt']:.2f}x; "
              f"do-mpc / fastest NMPC option: {medians['do-mpc ipopt'] / fastest:.1f}x")


if __name__ == "__main__":
    main()
