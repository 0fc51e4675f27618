"""PID baselines producing a body wrench (FRD, N and N m, about the body origin).

* :class:`LauvPidController`: seed 003's baseline for a torpedo AUV. Speed
  (surge force X), depth through pitch (an outer depth loop commands pitch, an
  inner pitch loop commands M), roll (K) and heading (N). Sway and heave
  forces stay zero: a torpedo makes them only through its fins.
* :class:`OdinPidController`: position (a PID on the NED position error,
  rotated into the body frame) and attitude (a PID on the Euler angle errors)
  for a fully actuated vehicle, with the restoring wrench fed forward.

Every loop has output limits and anti-windup by conditional integration: the
integrator stops while the output is saturated in the direction of the error,
and is clamped to the output range (Astrom and Hagglund, *Advanced PID
control*, 2006, section 3.5). Derivatives act on the measurement (no kick on
set-point steps).

References: the settings' set-point, or with ``follow_targets`` the
scenario's targets one after another (LAUV: line-of-sight heading to the
target and its depth; ODIN: the target's position and heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from ..dynamics import frames, terms
from ..config import NonNegative, Positive, Vec, load_typed
from ..errors import ConfigError
from ..dynamics.prediction import state_from
from .base import Command, ControlContext, ControllerInfo
from .files import controller_names, read_controller_file
from .mpc_common import ReferenceSource


def _restoring_feedforward(p, R_nb: np.ndarray) -> np.ndarray:
    """g(eta) (6): the wrench that cancels weight and buoyancy (:func:`uwsim.dynamics.terms.restoring_wrench`)."""
    return -terms.restoring_wrench(p.W, p.B, p.r_g, p.r_b, R_nb[2, :]).full().ravel()


@dataclass(frozen=True)
class PidGains:
    """kp, ki, kd of one loop (units: output per unit error, per unit error s, per unit rate)."""

    kp: Annotated[float, NonNegative()] = 0.0
    ki: Annotated[float, NonNegative()] = 0.0
    kd: Annotated[float, NonNegative()] = 0.0


class Pid:
    """One PID loop with output limits and conditional-integration anti-windup.

    ``__call__(error, rate, dt, feedforward)``: ``rate`` is the measured rate of
    the controlled variable (the derivative term is -kd rate).
    """

    def __init__(self, gains: PidGains, limit: float):
        self.gains = gains
        self.limit = float(limit)
        self.integral = 0.0

    def reset(self):
        self.integral = 0.0

    def __call__(self, error: float, rate: float, dt: float, feedforward: float = 0.0) -> float:
        g, lim = self.gains, self.limit
        unsat = feedforward + g.kp * error + g.ki * self.integral - g.kd * rate
        saturated_same_way = (unsat > lim and error > 0) or (unsat < -lim and error < 0)
        if g.ki > 0 and not saturated_same_way:
            self.integral += error * dt
            i_max = 2.0 * lim / g.ki  # the integral alone never exceeds twice the output range
            self.integral = min(max(self.integral, -i_max), i_max)
        out = feedforward + g.kp * error + g.ki * self.integral - g.kd * rate
        return min(max(out, -lim), lim)


# ----------------------------------------------------------------- LAUV
@dataclass(frozen=True)
class LauvPidSettings:
    """Seed 003's PID baseline: speed 1.5 m/s, roll 0, depth 11 m (and a heading loop).

    Limits: ``wrench_max`` = [X, Y, Z, K, M, N] (N, N m), Y and Z unused.
    ``max_pitch_deg`` bounds the pitch the depth loop may command.
    """

    speed: float = 1.5
    depth: float = 11.0
    roll_deg: float = 0.0
    heading_deg: float = 0.0
    follow_targets: bool = False
    speed_gains: PidGains = PidGains(kp=20.0, ki=2.0)
    depth_gains: PidGains = PidGains(kp=0.3, ki=0.005, kd=0.3)
    pitch_gains: PidGains = PidGains(kp=20.0, ki=1.0, kd=6.0)
    roll_gains: PidGains = PidGains(kp=2.0, ki=0.2, kd=0.3)
    heading_gains: PidGains = PidGains(kp=12.0, ki=0.05, kd=12.0)
    max_pitch_deg: Annotated[float, Positive()] = 25.0
    wrench_max: Annotated[tuple, Vec(6)] = (20.0, 10.0, 10.0, 1.0, 5.0, 5.0)
    drag_feedforward: bool = True
    compensate_restoring: bool = True

    def __post_init__(self):
        if not all(w > 0 for w in self.wrench_max):
            raise ConfigError(f"every limit must be > 0 (N, N m), found {list(self.wrench_max)}", field="wrench_max")


class _ReferenceTracker:
    """Shared call of the PID controllers: state and reference in, ``track``'s wrench out."""

    def __call__(self, t, eta, nu):
        x = state_from(eta, nu)
        x_ref = self.reference(t, x)
        return self.track(x, x_ref), ControllerInfo(extra={"reference": x_ref})


class LauvPidController(_ReferenceTracker):
    """Speed, depth/pitch, roll and heading PID loops of a torpedo AUV (body wrench)."""

    def __init__(self, settings: LauvPidSettings = LauvPidSettings()):
        self.settings = s = settings
        lim = np.array(s.wrench_max, float)
        self.speed = Pid(s.speed_gains, lim[0])
        self.depth = Pid(s.depth_gains, math.radians(s.max_pitch_deg))
        self.pitch = Pid(s.pitch_gains, lim[4])
        self.roll = Pid(s.roll_gains, lim[3])
        self.heading = Pid(s.heading_gains, lim[5])
        setpoint = np.zeros(12)
        setpoint[2], setpoint[3], setpoint[5], setpoint[6] = s.depth, math.radians(s.roll_deg), \
            math.radians(s.heading_deg), s.speed
        self.reference = ReferenceSource(setpoint, follow_targets=s.follow_targets, kind="course",
                                         cruise_speed=s.speed)
        self.params = None
        self.dt = 0.1

    def reset(self, context: ControlContext) -> None:
        self.params = context.params
        self.dt = context.dt
        self.reference.reset(context)
        for loop in (self.speed, self.depth, self.pitch, self.roll, self.heading):
            loop.reset()

    def track(self, x: np.ndarray, x_ref: np.ndarray) -> Command:
        """The wrench steering x towards the speed, depth, roll and heading of x_ref."""
        s, p, dt = self.settings, self.params, self.dt
        eta, nu = x[:6], x[6:]
        R = frames.rotation_from_euler(*eta[3:])
        z_dot = float((R @ nu[:3])[2])
        u = nu[0]
        ff_x = p.D_l[0, 0] * x_ref[6] + p.D_q[0, 0] * abs(x_ref[6]) * x_ref[6] if s.drag_feedforward else 0.0
        X = self.speed(x_ref[6] - u, 0.0, dt, ff_x)
        theta_ref = -self.depth(x_ref[2] - eta[2], z_dot, dt)
        ff = _restoring_feedforward(p, R) if s.compensate_restoring else np.zeros(6)
        M = self.pitch(theta_ref - eta[4], nu[4], dt, ff[4])
        K = self.roll(frames.wrap_angle(x_ref[3] - eta[3]), nu[3], dt, ff[3])
        N = self.heading(float(frames.wrap_angle(x_ref[5] - eta[5])), nu[5], dt)
        return Command(wrench_b=np.array([X, 0.0, 0.0, K, M, N]))


# ----------------------------------------------------------------- ODIN
@dataclass(frozen=True)
class OdinPidSettings:
    """Position and attitude PID of a fully actuated vehicle.

    ``position`` (NED, m) and ``euler_deg`` (ZYX) are the set-point;
    ``wrench_max`` = [X, Y, Z, K, M, N] (N, N m) limits each axis.
    """

    position: Annotated[tuple, Vec(3)] = (0.0, 0.0, 5.0)
    euler_deg: Annotated[tuple, Vec(3)] = (0.0, 0.0, 0.0)
    follow_targets: bool = False
    position_gains: PidGains = PidGains(kp=120.0, ki=15.0, kd=180.0)
    attitude_gains: PidGains = PidGains(kp=40.0, ki=5.0, kd=15.0)
    wrench_max: Annotated[tuple, Vec(6)] = (100.0, 100.0, 150.0, 40.0, 40.0, 40.0)
    compensate_restoring: bool = True

    def __post_init__(self):
        if not all(w > 0 for w in self.wrench_max):
            raise ConfigError(f"every limit must be > 0 (N, N m), found {list(self.wrench_max)}", field="wrench_max")


class OdinPidController(_ReferenceTracker):
    """Position PID in NED (its integral kept in NED, so a constant current is a constant
    force), rotated into the body, and three Euler-angle PID loops."""

    def __init__(self, settings: OdinPidSettings = OdinPidSettings()):
        self.settings = s = settings
        lim = np.array(s.wrench_max, float)
        self.attitude = [Pid(s.attitude_gains, lim[3 + i]) for i in range(3)]
        self.limit = lim
        setpoint = np.concatenate([np.array(s.position, float), np.radians(s.euler_deg), np.zeros(6)])
        self.reference = ReferenceSource(setpoint, follow_targets=s.follow_targets, kind="pose")
        self.params = None
        self.dt = 0.1
        self._integral_n = np.zeros(3)

    def reset(self, context: ControlContext) -> None:
        self.params = context.params
        self.dt = context.dt
        self.reference.reset(context)
        for loop in self.attitude:
            loop.reset()
        self._integral_n[:] = 0.0

    def track(self, x: np.ndarray, x_ref: np.ndarray) -> Command:
        s, p, dt = self.settings, self.params, self.dt
        eta, nu = x[:6], x[6:]
        R = frames.rotation_from_euler(*eta[3:])
        g = s.position_gains
        e_n = x_ref[:3] - eta[:3]
        v_n = R @ nu[:3]
        # NED-frame PID (a constant current is a constant NED force), then into the body frame
        f_unsat = g.kp * e_n + g.ki * self._integral_n - g.kd * (v_n - R @ x_ref[6:9])
        f_b_unsat = R.T @ f_unsat
        saturated = np.abs(f_b_unsat) > self.limit[:3]
        if g.ki > 0 and not np.any(saturated):
            self._integral_n += e_n * dt
            i_max = 2.0 * self.limit[:3].max() / g.ki
            self._integral_n = np.clip(self._integral_n, -i_max, i_max)
        f_n = g.kp * e_n + g.ki * self._integral_n - g.kd * (v_n - R @ x_ref[6:9])
        ff = _restoring_feedforward(p, R) if s.compensate_restoring else np.zeros(6)
        f_b = np.clip(R.T @ f_n + ff[:3], -self.limit[:3], self.limit[:3])
        e_att = frames.wrap_angle(x_ref[3:6] - eta[3:6])
        m_b = np.array([self.attitude[i](float(e_att[i]), nu[3 + i], dt, ff[3 + i]) for i in range(3)])
        return Command(wrench_b=np.concatenate([f_b, m_b]))


SAFE_CONTROLLER_TYPES: dict[str, tuple[type, type]] = {
    "lauv_pid": (LauvPidSettings, LauvPidController),
    "odin_pid": (OdinPidSettings, OdinPidController),
}
"""Controller types an MPC may fall back to (they have ``track(x, x_ref)``): type -> (settings, class)."""


def safe_controller_for(params, name: str = ""):
    """The PID that takes over when an MPC cannot solve: the controller settings file ``name``
    (an MPC's ``fallback.controller``), or, with none named, the one shipped file of a
    :data:`SAFE_CONTROLLER_TYPES` type that declares ``vehicle = params.name``."""
    field = "fallback.controller"
    if not name:
        declared = [n for n in controller_names() if _declares_safe_controller(n, params.name)]
        if len(declared) != 1:
            raise ConfigError(f"no fallback controller named, and {len(declared)} PID settings files declare "
                              f"vehicle '{params.name}' ({declared}): name one in {field}", field=field)
        name = declared[0]
    path, spec = read_controller_file(name, field=field)
    if spec.type not in SAFE_CONTROLLER_TYPES:
        raise ConfigError(f"controller '{name}' has type '{spec.type}'; a fallback must be one of "
                          f"{list(SAFE_CONTROLLER_TYPES)}", file=str(path), field="type")
    if spec.vehicle is not None and spec.vehicle != params.name:
        raise ConfigError(f"fallback controller '{name}' is tuned for vehicle '{spec.vehicle}', "
                          f"not '{params.name}'", field=field)
    settings_cls, controller_cls = SAFE_CONTROLLER_TYPES[spec.type]
    return controller_cls(load_typed(settings_cls, spec.settings or {}, file=str(path), path="settings"))


def _declares_safe_controller(name: str, vehicle: str) -> bool:
    _, spec = read_controller_file(name)
    return spec.type in SAFE_CONTROLLER_TYPES and spec.vehicle == vehicle


__all__ = [
    "LauvPidController",
    "LauvPidSettings",
    "OdinPidController",
    "OdinPidSettings",
    "Pid",
    "PidGains",
    "SAFE_CONTROLLER_TYPES",
    "safe_controller_for",
]
