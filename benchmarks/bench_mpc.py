"""Solve time per control step of uwsim's MPCs, each solver option, and do-mpc on the same problem.

Two cases (``--inputs``, default both, one after the other, each its own table). Both fly
the LAUV_STEP manoeuvre of the closed-loop tests: from 1.5 m/s at 5 m depth and heading 0,
track heading 30 deg, depth 8 m, speed 1.5 m/s, roll and pitch 0 (set-point, course
reference, follow_targets false), no current, no disturbance estimator, control period
dt = 0.1 s, N = 20, RK4 prediction at dt.

wrench: 12 states, 6 body-wrench inputs [X, Y, Z, K, M, N] bounded by +-(20, 5, 5, 1, 5, 5)
  N, N m; quadratic tracking cost with the DARE terminal weight, no rate bounds and no soft
  bounds (so that do-mpc gets exactly the same problem). The commands go to
  sim.apply_body_wrench.
    linear MPC         the defaults: condensed QP, relinearized and exactly discretized every
                       step, the model step compiled (CasADi code generation), qp_solver "auto"
                       (DAQP here: input bounds only)
    linear MPC daqp / osqp / proxsuite / piqp    the same on that QP solver
    linear MPC osqp python    OSQP, model step in Python (CasADi call, scipy expm): the default
                       before code generation and DAQP
    linear MPC numpy   the default's QP solver with the model step and the condensing in numpy
                       (codegen false: the path without a C compiler), H from the block Toeplitz
                       sums of one model
    linear MPC Y'Y     the same numpy path with the condensed Hessian as Y' Y (Y = blkdiag(F_k) Su),
                       the general path, instead of the block Toeplitz sums
    linear MPC sparse  the same, sparse QP (states and inputs as variables, Ax updated in place)
    linear MPC /5      condensed, Jacobians renewed every 5th step (q, l, u and cd every step)
    linear MPC /0      condensed, linearized once (first step): only q, l, u change, OSQP never
                       refactors
    NMPC rti           real-time iteration: one Gauss-Newton QP per step, OSQP updated in place
    NMPC rti_compiled  the same QP built whole in generated C (stage Jacobians, backward
                       condensing), solved by DAQP after a guessed active set (the bounds the
                       warm start sits on); "proxsuite" / "piqp": on those dense solvers
    NMPC sqp-osqp      CasADi sqpmethod, Gauss-Newton Hessian, OSQP, 1 iteration per step
    NMPC sqp-qrqp      the same with qrqp (active set)                              (slow)
    NMPC ipopt         CasADi nlpsol IPOPT, exact Hessian, shifted warm start       (slow)
    NMPC fatrop        CasADi nlpsol FATROP on the same NLP posed stage-wise (the structure-
                       exploiting interior point), same iteration limit and tolerance, shifted
                       warm start; slow like IPOPT: the time is the CasADi evaluations of the
                       exact Hessian and Jacobian, not the solver's linear algebra   (slow)
    do-mpc ipopt       do-mpc 5.x MPC on the same discrete model (our RK4 as a CasADi function),
                       same horizon, weights, bounds, start state and IPOPT options (slow)

actuators: the LAUV on its propeller thrust (N) and four fin angles (rad), 5 inputs
  (inputs = "actuators"), with the weights of tests/test_closed_loop.py's FINS_STEP
  (q_diag, r_diag, rd_diag on the change per step, terminal weight = stage weight) and a
  soft bound theta within +-45 deg; input bounds and rate limits are the actuators' own
  (thrust +-50 N, fins within the 25 deg stall angle, fin rate 90 deg/s). The commands go to
  sim.set_actuator_commands, and the measured actuator outputs (sim.thrusts, sim.fin_angles)
  to the controllers through ControlContext.actuator_outputs. actuator_dynamics = "states"
  (the default) makes the fin servo and rotor lags model states (17 states, the inputs their
  commands); "none" takes the inputs as applied at once (the issue's 12 states, 5 inputs).
    linear MPC none         actuator_dynamics "none", condensed
    linear MPC none sparse  actuator_dynamics "none", sparse
    linear MPC              actuator_dynamics "states", condensed
    linear MPC sparse       actuator_dynamics "states", sparse
    linear MPC /5           actuator_dynamics "states", condensed, Jacobians every 5th step
    NMPC rti / sqp-osqp / sqp-qrqp (slow) / ipopt (slow) / fatrop (slow)   as above, actuator_dynamics
                            "states" (FATROP's layout lifts copies of u_{k-1} into the states, as
                            the fin rate limits and the Rd cost couple neighbouring inputs)
    NMPC rti none           RTI with actuator_dynamics "none"
  do-mpc is not run here: its MPC bounds each stage's inputs but has no hard bound on their
  change between stages (only a penalty, rterm; its constraints see one stage's x and u), so
  the fin rate limits could only be had by a model augmented with the previous input: a
  different NLP, not the same problem.

Each method closes the loop on its own uwsim.Simulator (RK4, 10 ms), and all methods of a
case are stepped in lockstep in one process (interleaved, so machine load hits them alike):
one step of each in turn, or with ``--block K`` K steps of each in turn. One step at a time, a
fast method's step follows IPOPT's or do-mpc's, which leave its data out of the CPU caches (the
compiled RTI's step measured up to 2x slower so); K steps at a time it runs as it does alone in a
closed loop, and the load still hits all methods alike every K steps.
Columns per method:
  nx          the prediction model's state count
  median ms, p99 ms   the controller's wall time per step (median, 99th percentile)
  solver ms   median of the solver's own time per step, as the controller reports it
              (linear MPC: info.extra qp_update_time + qp_time, writing the step's QP into
              OSQP, its refactorization included, and the OSQP solve; nlp_time: the CasADi
              solver call, or for the RTI its
              QP data and OSQP; do-mpc: its solve(), the nlpsol call and the unpacking of
              its result)
  cost vs ref the closed-loop cost sum_k |x_k - r|_Q^2 + |u_k - u_ss|_R^2 + |u_k - u_{k-1}|_Rd^2
              (the inputs info.extra["u"], u_ss the steady input of the case's input map at
              the set-point, within the bounds; Rd = 0 for wrench inputs), relative to the
              reference method named under the header (NMPC ipopt when run, else the first)
  rms psi deg, rms z m, rms u m/s   RMS heading, depth and speed error over the run
  RTF         real-time factor of the loop (controller + physics)
  build s     the controller's reset (model, solver set-up and compilation)
  statuses    step counts per status; anything but "ok" is a fallback

    python benchmarks/bench_mpc.py [--steps 100] [--inputs {wrench,actuators,both}] [--skip-slow]
                                   [--methods NAME ...] [--baseline SRC]

``--baseline SRC``: another checkout's ``src`` folder (e.g. main's), imported as ``uwsim_before``
(``bench_step.load_before``); its NMPC rti_compiled on the same settings runs as the row
"NMPC rti_compiled baseline", interleaved with the others (name it in ``--methods`` too when
filtering). Also printed then: the median of the per-step ratios this / baseline.

Also printed: the median over steps of each method's time over the first method's at the same
step (the figure to compare on a loaded machine).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib
import math
import platform
import sys
import time
import warnings
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uwsim import Simulator
from uwsim.dynamics import frames
from uwsim.controllers.base import Command, ControlContext, ControllerInfo
from uwsim.controllers.linear_mpc import (
    LinearMPCController,
    LinearMPCSettings,
)
from uwsim.controllers.weights import dare_terminal_weight
from uwsim.controllers.mpc_common import (
    Setpoint,
    SoftBound,
    blas_single_thread,
    input_setup,
    wrap_error,
)
from uwsim.controllers.nmpc import NMPCController, NMPCSettings
from uwsim.dynamics.prediction import PredictionModel, model_parameters

DT, N = 0.1, 20
SETPOINT = Setpoint(position=(0.0, 0.0, 8.0), euler_deg=(0.0, 0.0, 30.0), nu=(1.5, 0, 0, 0, 0, 0))
ETA0, NU0 = np.array([0.0, 0, 5.0, 0, 0, 0]), np.array([1.5, 0, 0, 0, 0, 0])
IPOPT = {"max_iter": 100, "tol": 1e-6, "acceptable_tol": 1e-4, "mu_strategy": "adaptive", "print_level": 0,
         "sb": "yes"}
MANOEUVRE = {"horizon": N, "setpoint": SETPOINT, "reference_kind": "course", "cruise_speed": 1.5,
             "follow_targets": False}

# wrench inputs (the LAUV_STEP weights)
Q = (0.0, 0.0, 1.0, 10.0, 1.0, 10.0, 10.0, 1.0, 1.0, 0.1, 0.1, 0.1)
R = (0.01,) * 6
U_MAX = np.array([20.0, 5.0, 5.0, 1.0, 5.0, 5.0])
WRENCH = MANOEUVRE | {"q_diag": Q, "r_diag": R, "input_min": tuple(-U_MAX), "input_max": tuple(U_MAX),
                      "soft_bounds": (), "terminal": "dare"}

# actuator inputs (FINS_STEP of tests/test_closed_loop.py): propeller thrust, 4 fin angles
ACTUATORS = MANOEUVRE | {"inputs": "actuators",
                         "q_diag": (0.0, 0.0, 1.0, 10.0, 3.0, 10.0, 10.0, 1.0, 1.0, 1.0, 1.0, 1.0),
                         "r_diag": (0.01, 1.0, 1.0, 1.0, 1.0), "rd_diag": (0.001, 10.0, 10.0, 10.0, 10.0),
                         "terminal": "stage", "soft_bounds": (SoftBound("theta", -45.0, 45.0),)}


# ------------------------------------------------------------------ do-mpc
class DoMpcController:
    """do-mpc's MPC on the wrench problem, behind uwsim's Controller protocol."""

    def __init__(self):
        import do_mpc

        self.do_mpc = do_mpc

    def reset(self, context: ControlContext):
        import casadi as ca

        do_mpc = self.do_mpc
        self.model = model = PredictionModel(context.params)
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
        with warnings.catch_warnings():  # do-mpc's own: rterm not set (on purpose), numpy on casadi values
            warnings.simplefilter("ignore")
            mpc.setup()
        mpc.x0 = np.concatenate([ETA0, NU0])
        mpc.u0 = u_ss
        mpc.set_initial_guess()
        self.mpc = mpc
        self.nlp_time = math.nan
        solve = mpc.solve

        def timed_solve():  # make_step calls solve(): the nlpsol call and its unpacking
            t0 = time.perf_counter()
            solve()
            self.nlp_time = time.perf_counter() - t0

        mpc.solve = timed_solve

    def __call__(self, t, eta, nu):
        x = np.concatenate([eta, nu])
        ref = SETPOINT.state()
        ref[0:2] = x[0:2]
        ref[5] = x[5] + frames.wrap_angle(ref[5] - x[5])
        self._ref = ref
        t0 = time.perf_counter()
        u = np.clip(np.asarray(self.mpc.make_step(x)).ravel(), -U_MAX, U_MAX)
        stats = self.mpc.solver_stats
        ok = bool(stats.get("success")) or stats.get("return_status") == "Solved_To_Acceptable_Level"
        return Command(wrench_b=u), ControllerInfo(
            status="ok" if ok else "not_solved", solve_time=time.perf_counter() - t0,
            extra={"u": u, "nlp_time": self.nlp_time})


# ----------------------------------------------------------------- methods
def linear(settings: dict, **kw) -> LinearMPCController:
    return LinearMPCController(LinearMPCSettings(**{**settings, **kw}))


def nmpc(settings: dict, **kw) -> NMPCController:
    return NMPCController(NMPCSettings(**{**settings, **kw}))


class ProductHessianMPC(LinearMPCController):
    """The numpy-path linear MPC with the condensed Hessian as Y' Y (the general path before the
    block Toeplitz one for a single model; the compiled condensing has its own)."""

    def reset(self, context: ControlContext) -> None:
        super().reset(context)
        self.problem.structured_hessian = False


def linear_variants(settings: dict, **kw) -> dict:
    """The condensed linear MPC's QP solvers and pipelines beside the default (DAQP, compiled):
    OSQP on the compiled pipeline, the other dense solvers, and the Python pipeline on OSQP
    (the state before code generation and DAQP)."""
    out = {f"linear MPC {name}": linear(settings, qp_solver=name, **kw)
           for name in ("daqp", "osqp", "proxsuite", "piqp")}
    out["linear MPC osqp python"] = linear(settings, qp_solver="osqp", codegen=False, **kw)
    out["linear MPC numpy"] = linear(settings, codegen=False, **kw)
    out["linear MPC Y'Y"] = ProductHessianMPC(LinearMPCSettings(**{**settings, **kw, "codegen": False}))
    return out


def nmpc_methods(settings: dict, skip_slow: bool, **kw) -> dict:
    """The NMPC's solver options on one problem: RTI, SQP on OSQP (and on qrqp, IPOPT and FATROP)."""
    out = {"NMPC rti": nmpc(settings, solver="rti", **kw),
           "NMPC rti_compiled": nmpc(settings, solver="rti_compiled", **kw),
           **{f"NMPC rti_compiled {qp}": nmpc(settings, solver="rti_compiled", dense_qp=qp, **kw)
              for qp in ("proxsuite", "piqp")},
           "NMPC sqp-osqp": nmpc(settings, solver="sqp", qpsol="osqp", sqp_iterations=1, **kw)}
    if not skip_slow:
        out["NMPC sqp-qrqp"] = nmpc(settings, solver="sqp", qpsol="qrqp", sqp_iterations=1, **kw)
        out["NMPC ipopt"] = nmpc(settings, solver="ipopt", ipopt_max_iter=IPOPT["max_iter"], ipopt_tol=IPOPT["tol"],
                                 **kw)
        out["NMPC fatrop"] = nmpc(settings, solver="fatrop", ipopt_max_iter=IPOPT["max_iter"],
                                  ipopt_tol=IPOPT["tol"], **kw)
    return out


# method -> (its module in uwsim.controllers, controller class, settings class, settings beyond the case's)
BASELINE_METHODS = {
    "NMPC rti_compiled": ("nmpc", "NMPCController", "NMPCSettings", {"solver": "rti_compiled"}),
    "linear MPC": ("linear_mpc", "LinearMPCController", "LinearMPCSettings", {}),  # the default linear MPC
}


def baseline_controller(package, method: str, settings: dict):
    """``package``'s (another checkout's uwsim) controller of ``method`` (a BASELINE_METHODS name)
    with ``settings``, its setpoint and soft bounds rebuilt from that package's own classes."""
    module, controller_class, settings_class, extra = BASELINE_METHODS[method]
    common = importlib.import_module(f"{package.__name__}.controllers.mpc_common")
    controllers = importlib.import_module(f"{package.__name__}.controllers.{module}")

    def own(value):
        return getattr(common, type(value).__name__)(**dataclasses.asdict(value))

    converted = settings | {"setpoint": own(settings["setpoint"]),
                            "soft_bounds": tuple(own(b) for b in settings["soft_bounds"])}
    return getattr(controllers, controller_class)(getattr(controllers, settings_class)(**converted, **extra))


def with_baseline(controllers: dict, package, settings: dict, methods=("NMPC rti_compiled",)) -> dict:
    """``controllers`` with "<method> baseline" (``package``'s) right after each of ``methods``."""
    out = {}
    for name, controller in controllers.items():
        out[name] = controller
        if name in methods:
            out[f"{name} baseline"] = baseline_controller(package, name, settings)
    return out


def wrench_methods(skip_slow: bool) -> dict:
    out = {
        "linear MPC": linear(WRENCH),
        **linear_variants(WRENCH),
        "linear MPC sparse": linear(WRENCH, formulation="sparse"),
        "linear MPC /5": linear(WRENCH, relinearize_every=5),
        "linear MPC /0": linear(WRENCH, relinearize_every=0, warm_start="previous"),
        **nmpc_methods(WRENCH, skip_slow),
    }
    if not skip_slow:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out["do-mpc ipopt"] = DoMpcController()
        except ImportError:
            print("do-mpc is not installed (pip install 'uwsim[bench]'): skipped")
    return out


def actuator_methods(skip_slow: bool) -> dict:
    return {
        "linear MPC none": linear(ACTUATORS, actuator_dynamics="none"),
        "linear MPC none sparse": linear(ACTUATORS, actuator_dynamics="none", formulation="sparse"),
        "linear MPC": linear(ACTUATORS, actuator_dynamics="states"),  # qp_solver auto: OSQP (rate, soft bounds)
        **linear_variants(ACTUATORS, actuator_dynamics="states"),
        "linear MPC sparse": linear(ACTUATORS, actuator_dynamics="states", formulation="sparse"),
        "linear MPC /5": linear(ACTUATORS, actuator_dynamics="states", relinearize_every=5),
        **nmpc_methods(ACTUATORS, skip_slow, actuator_dynamics="states"),
        "NMPC rti none": nmpc(ACTUATORS, solver="rti", actuator_dynamics="none"),
    }


# ------------------------------------------------------------------- cases
def measured_outputs(sim: Simulator) -> np.ndarray:
    """The actuators' outputs now, in ControlContext.actuator_outputs order: thrusts, fin angles."""
    return np.concatenate([sim.thrusts, sim.fin_angles])


@dataclass(frozen=True)
class Case:
    """One benchmark problem: shared controller settings, its methods, and how the loop is wired."""

    inputs: str  # "wrench" or "actuators"
    settings: dict
    methods: Callable[[bool], dict]
    title: str
    note: str = ""

    def context(self, sim: Simulator) -> ControlContext:
        if self.inputs == "wrench":
            return ControlContext(params=sim.params, dt=DT)
        return ControlContext(params=sim.params, dt=DT, actuator_names=sim.actuators.names,
                              actuators=sim.actuators, actuator_outputs=functools.partial(measured_outputs, sim))

    def weights(self):
        """(Q (12 x 12), R, Rd (nu x nu)) of the closed-loop cost."""
        s = self.settings
        r = np.asarray(s["r_diag"], float)
        rd = np.asarray(s.get("rd_diag", np.zeros_like(r)), float)
        return np.diag(np.asarray(s["q_diag"], float)), np.diag(r), np.diag(rd)

    def steady_input(self, sim: Simulator) -> np.ndarray:
        """u_ss: the input of this case's input map holding the set-point, within the input bounds."""
        input_map, u_min, u_max, _ = input_setup(LinearMPCSettings(**self.settings), sim.params,
                                                 actuators=sim.actuators)
        model = PredictionModel(sim.params, input_map)
        return np.clip(model.steady_input(SETPOINT.state(), model_parameters()), u_min, u_max)


CASES = {
    "wrench": Case("wrench", WRENCH, wrench_methods, "LAUV, 12 states, 6 body-wrench inputs"),
    "actuators": Case("actuators", ACTUATORS, actuator_methods,
                      "LAUV on propeller and 4 fins, 5 inputs, 12 states (actuator_dynamics none) "
                      "or 17 (states)",
                      "do-mpc not run on actuator inputs: it has no hard bound on the input change "
                      "between stages (the fin rate limits), so it cannot pose the same problem."),
}


# -------------------------------------------------------------------- loop
class Loop:
    """One method closing the loop on its own simulator, and its log."""

    def __init__(self, controller, case: Case, u_ss: np.ndarray):
        self.controller, self.u_ss = controller, u_ss
        self.Q, self.R, self.Rd = case.weights()
        self.sim = Simulator("lauv", dt=0.01, integrator="RK4")
        self.sim.reset(ETA0, NU0)
        t0 = time.perf_counter()
        controller.reset(case.context(self.sim))
        self.build = time.perf_counter() - t0
        self.u_prev = np.zeros(self.R.shape[0])
        self.times, self.solver_times, self.errors = [], [], []
        self.extras = []  # each step's info.extra
        self.statuses = Counter()
        self.cost = self.wall = 0.0

    @property
    def nx(self) -> int:
        return self.controller.model.nx

    def stage_cost(self, x, u) -> float:
        e = wrap_error(x - SETPOINT.state())
        e[0:2] = 0.0  # course reference: position north and east are free
        du, dd = u - self.u_ss, u - self.u_prev
        return float(e @ self.Q @ e + du @ self.R @ du + dd @ self.Rd @ dd)

    def step(self):
        sim = self.sim
        w0 = time.perf_counter()
        eta, nu = sim.eta, sim.nu
        t0 = time.perf_counter()
        with blas_single_thread():
            command, info = self.controller(sim.time, eta, nu)
        self.times.append(time.perf_counter() - t0)
        extra = info.extra
        self.extras.append(extra)
        self.solver_times.append(extra["qp_update_time"] + extra["qp_time"] if "qp_time" in extra
                                 else extra.get("nlp_time", math.nan))
        self.statuses[info.status] += 1
        x = np.concatenate([eta, nu])
        u = np.asarray(info.extra["u"], float)
        self.cost += self.stage_cost(x, u)
        self.u_prev = u
        self.errors.append([math.degrees(frames.wrap_angle(x[5] - math.radians(30))), x[2] - 8.0, x[6] - 1.5])
        if command.actuators is not None:
            sim.set_actuator_commands(command.actuators)
        else:
            sim.apply_body_wrench(command.wrench_b)
        sim.step(10)
        self.wall += time.perf_counter() - w0


def run_case(case: Case, steps: int, skip_slow: bool, only: list[str] | None = None, baseline=None,
             block: int = 1, baseline_methods=("NMPC rti_compiled",)) -> dict[str, Loop]:
    """The case's methods (``only`` those, when given; with ``baseline``, another checkout's
    package, each of ``baseline_methods`` on it too), stepped in lockstep ``block`` steps at a time."""
    controllers = case.methods(skip_slow)
    if baseline is not None:
        controllers = with_baseline(controllers, baseline, case.settings, baseline_methods)
    if only:
        unknown = sorted(set(only) - set(controllers))
        if unknown:
            raise SystemExit(f"--methods: unknown {unknown}; the {case.inputs} case has {list(controllers)}")
        controllers = {name: controllers[name] for name in only}
    u_ss = case.steady_input(Simulator("lauv", dt=0.01, integrator="RK4"))
    loops = {name: Loop(c, case, u_ss) for name, c in controllers.items()}
    for start in range(0, steps, block):
        for loop in loops.values():  # interleaved: every method sees the same machine load
            for _ in range(min(block, steps - start)):
                loop.step()
    return loops


# ------------------------------------------------------------------ report
def report(case: Case, loops: dict[str, Loop], steps: int, block: int = 1):
    ref_name = "NMPC ipopt" if "NMPC ipopt" in loops else next(iter(loops))
    ref_cost = loops[ref_name].cost
    print(f"\nuwsim MPC benchmark, {case.inputs} inputs: {case.title}, N = {N}, dt = {DT} s, {steps} "
          f"closed-loop steps ({steps * DT:.0f} s), methods interleaved {block} step{'s' if block > 1 else ''} at a time")
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}; "
          f"cost reference: {ref_name}")
    w = max(len(n) for n in loops)
    hdr = (f"{'method':<{w}} {'nx':>3} {'median ms':>9} {'p99 ms':>8} {'solver ms':>9} {'cost vs ref':>11} "
           f"{'rms psi deg':>11} {'rms z m':>8} {'rms u m/s':>9} {'RTF':>6} {'build s':>7}  statuses")
    print(hdr)
    print("-" * len(hdr))
    for name, loop in loops.items():
        ts = np.array(loop.times) * 1e3
        solver = np.nanmedian(np.array(loop.solver_times) * 1e3)
        rms = np.sqrt(np.mean(np.array(loop.errors) ** 2, axis=0))
        rel = 100.0 * (loop.cost / ref_cost - 1.0)
        print(f"{name:<{w}} {loop.nx:>3} {np.median(ts):>9.2f} {np.percentile(ts, 99):>8.2f} {solver:>9.2f} "
              f"{rel:>+10.2f}% {rms[0]:>11.3f} {rms[1]:>8.4f} {rms[2]:>9.4f} {steps * DT / loop.wall:>6.1f} "
              f"{loop.build:>7.2f}  {dict(loop.statuses)}")
    first = next(iter(loops))
    print(f"\nmedian of the per-step ratios of the controller's time to {first}'s (same step, same load): " +
          ", ".join(f"{name} {np.median(np.array(loop.times) / np.array(loops[first].times)):.2f}"
                    for name, loop in loops.items() if name != first))
    for name in [n for n in loops if f"{n} baseline" in loops]:
        ratio = np.array(loops[name].times) / np.array(loops[f"{name} baseline"].times)
        print(f"\n{name} this tree / baseline, median of the per-step ratios: {np.median(ratio):.3f}")
    medians = {name: float(np.median(loop.times)) for name, loop in loops.items()}
    if "do-mpc ipopt" in medians:
        fastest = min(m for n, m in medians.items() if n.startswith("NMPC"))
        print(f"\ndo-mpc / NMPC ipopt median time: {medians['do-mpc ipopt'] / medians['NMPC ipopt']:.2f}x; "
              f"do-mpc / fastest NMPC option: {medians['do-mpc ipopt'] / fastest:.1f}x")
    if case.note:
        print(f"\n{case.note}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--inputs", choices=["wrench", "actuators", "both"], default="both",
                    help="which case to run (both: wrench, then actuators)")
    ap.add_argument("--skip-slow", action="store_true", help="leave out IPOPT, FATROP, qrqp and do-mpc")
    ap.add_argument("--methods", nargs="+", metavar="NAME", help="only these methods (names as printed)")
    ap.add_argument("--baseline", metavar="SRC", help="another checkout's src folder: its rti_compiled runs too")
    ap.add_argument("--block", type=int, default=1, metavar="K", help="interleave the methods K steps at a time")
    args = ap.parse_args()
    baseline = None
    if args.baseline:
        sys.path.insert(0, str(Path(__file__).parent))
        from bench_step import load_before

        baseline = load_before(args.baseline)
    names = list(CASES) if args.inputs == "both" else [args.inputs]
    for name in names:
        case = CASES[name]
        report(case, run_case(case, args.steps, args.skip_slow, args.methods, baseline, args.block), args.steps,
               args.block)


if __name__ == "__main__":
    main()
