"""Plan playback (seed 002): a motion planned before the run, executed as thrust commands.

Before the run the controller plans from the run's initial pose (``ControlContext.initial_eta``,
at rest) to ``target``: ``strategy`` "stpp" (time-efficient thrust arcs,
:mod:`uwsim.planning.stpp`) or a concatenation of decoupling vector fields ("vertical_only",
"horizontal_only", "pure_motions", :mod:`uwsim.planning.motions`). The runner calls
:meth:`PlanController.prepare` when it builds the run, so a plan that no timing makes feasible
is a bad scenario (:class:`uwsim.planning.PlanInfeasible`, a ConfigError: ``uwsim run`` exits 2
with the segment and the shortfall) before anything is recorded, not a controller error.

Open loop (the seed's pool tests) it commands each thruster c = T(t + dt/2) + tau_thr T'(t + dt/2):
the planned thrust at the middle of the control period plus the lead that cancels the
thruster's first-order lag, so the thrust follows the plan. ``closed_loop`` adds a PD on the
deviation from the planned pose and velocity (body frame), allocated to the same thrusters.
``command_scale`` multiplies the commands (a thruster mismatch between plan and vehicle), and
``planning_drag_scale`` scales the drag of the model the plan is computed with (a drag
estimate that is off): both for the seed's explanations of its deviations (Fig. 2).

Summary (``summary.json`` ``metrics.plan``): plan duration, executed final pose error, largest
deviation from the plan per component; ``plan_vs_execution.png`` in Fig. 2's layout.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np

from ..config import NonNegative, Vec
from ..errors import ConfigError
from ..dynamics.frames import rotation_from_euler, wrap_angle
from ..planning.dynamics import Actuation
from ..planning.motions import plan_motion
from ..planning.segments import Limits
from .base import Command, ControlContext, ControllerInfo

COMPONENTS = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class PlanSettings:
    strategy: Literal["stpp", "vertical_only", "horizontal_only", "pure_motions"] = "stpp"
    target_position: Annotated[tuple, Vec(3)] = (6.0, 4.0, 1.0)  # NED (m)
    target_euler_deg: Annotated[tuple, Vec(3)] = (0.0, 0.0, 0.0)
    buoyancy_max: Annotated[float, NonNegative()] = 0.0  # N, horizontal_only's buoyancy control
    max_parasitic_tilt_deg: Annotated[float, NonNegative()] = 3.0  # horizontal_only
    stpp_arcs: int = 3
    closed_loop: bool = False
    kp: Annotated[tuple, Vec(6)] = (100.0, 100.0, 100.0, 60.0, 60.0, 60.0)  # N/m, N m/rad
    kd: Annotated[tuple, Vec(6)] = (150.0, 150.0, 150.0, 20.0, 20.0, 20.0)  # N s/m, N m s/rad
    command_scale: tuple[float, ...] = ()  # per thruster; empty: all 1
    planning_drag_scale: Annotated[float, NonNegative()] = 1.0
    preview_s: Annotated[float, NonNegative()] = 3.0  # planned path logged ahead (predicted_eta)


def rotation_error_b(R_nb: np.ndarray, R_ref_nb: np.ndarray) -> np.ndarray:
    """Small-angle rotation vector (body frame) from R_nb to R_ref_nb: vee of the skew part of R^T R_ref."""
    E = R_nb.T @ R_ref_nb
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


class PlanController:
    """Plays a plan made on the first call (see the module docstring)."""

    Settings = PlanSettings

    def __init__(self, settings: PlanSettings):
        self.s = settings
        self.plan = None
        self._planned_for = None
        self.log_t, self.log_eta = [], []

    def prepare(self, context: ControlContext) -> None:
        """Plan from ``context.initial_eta`` (at rest) to the target; raises PlanInfeasible naming the
        segment and the shortfall. :meth:`reset` with the same context keeps this plan."""
        if context.initial_eta is None:
            raise ConfigError("the plan controller plans from the run's initial pose before the first step: "
                              "ControlContext.initial_eta is not set", field="initial_eta")
        if context.actuators is None:
            raise ConfigError("the plan controller needs the plant's actuators (ControlContext.actuators)",
                              field="actuators")
        n = len(context.actuators.thrusters)
        scale = self.s.command_scale or (1.0,) * n
        if len(scale) != n:
            raise ConfigError(f"command_scale needs {n} factors ({', '.join(context.actuator_names[:n])}), "
                              f"found {len(scale)}", field="command_scale")
        self.scale = np.array(scale, float)
        t0 = time.perf_counter()
        self.plan = self._make_plan(context, np.asarray(context.initial_eta, float))
        self.plan_time_s = time.perf_counter() - t0
        self._planned_for = context

    def reset(self, context: ControlContext) -> None:
        if self._planned_for is not context:
            self.prepare(context)
        self.context = context
        self.log_t, self.log_eta = [], []
        self.deviation = np.zeros(6)
        self.band_error = np.zeros(len(context.actuators.thrusters))

    # ------------------------------------------------------------------ planning
    def _make_plan(self, ctx: ControlContext, eta0: np.ndarray):
        s = self.s
        p = ctx.params
        if s.planning_drag_scale != 1.0:
            p = p.replace(D_l=p.D_l * s.planning_drag_scale, D_q=p.D_q * s.planning_drag_scale)
        target = np.r_[s.target_position, np.radians(s.target_euler_deg)]
        if s.strategy == "stpp":
            from ..planning.stpp import StppSettings, plan_stpp

            plan = plan_stpp(p, ctx.actuators, eta0, target, StppSettings(arcs=s.stpp_arcs))
            self.inputs_used = Actuation.from_actuators(ctx.actuators)
        else:
            plan = plan_motion(s.strategy, eta0, target, p, ctx.actuators, buoyancy_max=s.buoyancy_max,
                               limits=Limits(max_parasitic_tilt_deg=s.max_parasitic_tilt_deg
                                             if s.strategy == "horizontal_only" else 0.0))
            self.inputs_used = plan.actuation
        self.available = self.inputs_used.available
        self.buoyancy = self.inputs_used.buoyancy_max > 0
        self.act = Actuation.from_actuators(ctx.actuators)
        self.target = target
        return plan

    def _inputs(self, t: float) -> tuple[np.ndarray, float]:
        """(thrust commands of every thruster (N), buoyancy force (N)) at plan time t."""
        tq = min(t, self.plan.duration)
        u, du = self.plan.inputs(tq), self.plan.input_rates(tq)
        if t > self.plan.duration:
            du = np.zeros_like(du)
        n_av = int(self.available.sum())
        thrust = np.zeros(len(self.available))
        tau = self.act.time_constant[self.available]
        thrust[self.available] = u[:n_av] + tau * du[:n_av]
        return thrust, float(u[n_av]) if self.buoyancy else 0.0

    # ------------------------------------------------------------------ control
    def __call__(self, t, eta, nu):
        t0 = time.perf_counter()
        dt = self.context.dt
        thrust, buoy = self._inputs(t + dt / 2)
        eta_ref, nu_ref = self.plan.reference(min(t, self.plan.duration))
        R = rotation_from_euler(*eta[3:])
        if self.s.closed_loop:
            d_thrust, d_buoy = self._feedback(eta, nu, eta_ref, nu_ref, R)
            thrust, buoy = thrust + d_thrust, buoy + d_buoy
        wrench = np.zeros(6)
        if self.buoyancy:
            f_b = R[2, :] * float(np.clip(buoy, -self.s.buoyancy_max, self.s.buoyancy_max))
            wrench = np.r_[f_b, np.cross(self.context.params.r_b, f_b)]
        thrust = self._through_dead_band(np.clip(thrust * self.scale, self.act.thrust_min, self.act.thrust_max), dt)
        err = np.r_[eta[:3] - eta_ref[:3], wrap_angle(eta[3:] - eta_ref[3:])]
        self.deviation = np.maximum(self.deviation, np.abs(err))
        self.log_t.append(t)
        self.log_eta.append(np.array(eta, float))
        commands = np.zeros(len(self.context.actuator_names))
        commands[: len(thrust)] = thrust
        preview = np.array([self.plan.reference(min(tk, self.plan.duration))[0]
                            for tk in np.arange(t, t + self.s.preview_s + 1e-9, 0.1)])
        info = ControllerInfo(status="ok", solve_time=time.perf_counter() - t0, predicted_eta=preview,
                              extra={"reference_eta": eta_ref.tolist(), "plan_duration_s": self.plan.duration})
        return Command(wrench_b=wrench, actuators=commands), info

    def _through_dead_band(self, c: np.ndarray, dt: float) -> np.ndarray:
        """Commands inside a thruster's dead band (|c| < width gives no thrust) sent as pulses of +-width,
        sigma-delta style: the accumulated impulse error stays within one width x dt (N s)."""
        width = self.act.dead_band
        inside = (np.abs(c) < width) & (c != 0)
        wanted = c + self.band_error / dt
        pulse = np.where(np.abs(wanted) >= width / 2, np.sign(wanted) * width, 0.0)
        sent = np.where(inside, pulse, c)
        self.band_error = np.where(inside, self.band_error + (c - sent) * dt, 0.0)
        return sent

    def _feedback(self, eta, nu, eta_ref, nu_ref, R) -> tuple[np.ndarray, float]:
        """(thrusts, buoyancy force): a PD on the deviation from the plan through the plan's inputs (least
        norm): the available thrusters and, where the plan has one, the buoyancy control (the H set's
        only input on depth)."""
        e_b = np.r_[R.T @ (eta_ref[:3] - eta[:3]), rotation_error_b(R, rotation_from_euler(*eta_ref[3:]))]
        tau_b = np.array(self.s.kp) * e_b + np.array(self.s.kd) * (nu_ref - nu)
        u = np.linalg.pinv(self.inputs_used.input_columns(R, self.context.params.r_b)) @ tau_b
        n_av = int(self.available.sum())
        thrust = np.zeros(len(self.available))
        thrust[self.available] = u[:n_av]
        return thrust, float(u[n_av]) if self.buoyancy else 0.0

    # ------------------------------------------------------------------ run hooks
    def reference_path(self, dt: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
        """(t, eta) of the whole plan every ``dt`` s and at its end: the recorders' reference path."""
        t = np.append(np.arange(0.0, self.plan.duration, dt), self.plan.duration)
        return t, np.array([self.plan.reference(tk)[0] for tk in t])

    def summary_metrics(self) -> dict:
        """Plan duration, executed final pose error and largest deviation from the plan per component."""
        if self.plan is None or not self.log_eta:
            return {}
        final = self.log_eta[-1]
        err = np.r_[final[:3] - self.target[:3], wrap_angle(final[3:] - self.target[3:])]
        return {
            "strategy": self.s.strategy,
            "closed_loop": self.s.closed_loop,
            "plan_duration_s": self.plan.duration,
            "planning_time_s": self.plan_time_s,
            "segments": self.plan.segment_table(),
            "final_position_error_m": float(np.linalg.norm(err[:3])),
            "final_attitude_error_deg": dict(zip(COMPONENTS[3:], np.degrees(np.abs(err[3:])).tolist())),
            "largest_deviation": {c: (float(np.degrees(v)) if i >= 3 else float(v))
                                  for i, (c, v) in enumerate(zip(COMPONENTS, self.deviation))},
            "largest_deviation_units": "m for x, y, z; deg for roll, pitch, yaw",
        }

    def write_plots(self, out_dir) -> list:
        """plan_vs_execution.png: the six components, executed against prescribed (Fig. 2 layout)."""
        if self.plan is None or not self.log_eta:
            return []
        from pathlib import Path

        from ..planning.figures import write_fig2

        t_exec = np.array(self.log_t)
        t_plan = np.linspace(0.0, max(t_exec[-1], self.plan.duration), 2000)
        eta_plan = np.array([self.plan.reference(min(tk, self.plan.duration))[0] for tk in t_plan])
        mode = "closed loop" if self.s.closed_loop else "open loop"
        title = (f"{self.s.strategy} to {np.round(self.target[:3], 2).tolist()}, "
                 f"{np.round(np.degrees(self.target[3:]), 1).tolist()} deg ({mode}); plan {self.plan.duration:.1f} s")
        return [write_fig2(Path(out_dir) / "plan_vs_execution.png", t_exec, np.array(self.log_eta), t_plan,
                           eta_plan, title, plan_end=self.plan.duration)]
