"""The actuation of one Simulator: its actuators, their allocators, faults and fin visuals.

Once a command, a desired wrench or a fault has been given (:attr:`Actuation.on`),
each physics step first advances the thrusters and fins over dt
(:meth:`Actuation.step`), their wrench computed from their new states and the
vehicle's velocity through the water at the step's start (fins: lift and drag from
the flow); the Simulator holds the sum of the user's body wrench and that actuator
wrench over the step (zero-order hold). Until then the vehicle is driven by the body
wrench alone, exactly as without actuators.

The actuators step in C (:class:`uwsim.plant.native.NativeActuators`, inside the compiled
loop of physics steps) whenever the water callback runs compiled, unless asked otherwise;
else in Python (:class:`uwsim.plant.actuators.ActuatorSet`, the fallback). Both evaluate the
same Functions (:mod:`uwsim.plant.actuator_kernel`) and give the same run to round-off.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from .actuators import ActuatorSet, ActuatorState, load_actuators
from .allocation import ALLOCATORS, ActuatorAllocator, AllocationResult
from .native import NativeActuators, NativeUnavailable
from ..config import real_number
from ..dynamics import frames
from ..errors import ConfigError


class Actuation:
    """Actuators of a vehicle folder placed in a compiled model.

    Args:
        folder: the vehicle folder (its ``actuators.toml``; none: no actuators).
        model: the compiled scene; body: the vehicle body; rho: water density (kg/m^3).
        vehicle: the vehicle's name, for messages.
    """

    def __init__(self, folder: Path, model: mujoco.MjModel, body: str, rho: float, vehicle: str):
        self.actuators: ActuatorSet = load_actuators(folder, model, body, rho)
        self.model, self.vehicle = model, vehicle
        self.on = False
        """True once commands, a desired wrench or a fault were given (since the last reset)."""
        self.native: NativeActuators | None = None
        """The compiled actuator step, or None (Python): see :meth:`choose_path`."""
        self.native_reason: str | None = "not chosen yet"
        """Why the actuators step in Python (None when they step compiled)."""
        self._allocators: dict[str, ActuatorAllocator] = {}
        self._fin_visuals = _FinVisuals(model, self.actuators)

    def choose_path(self, choice: bool | None, water_reason: str | None, tau_user_b: np.ndarray) -> None:
        """Step compiled or in Python: ``choice`` None (compiled when the water callback is,
        ``water_reason`` None), True (required: ConfigError otherwise) or False (Python).
        ``tau_user_b``: the Simulator's held body wrench (FRD), applied besides the actuators'."""
        if choice is False:
            self.native, self.native_reason = None, "native_actuators=False was asked for"
        elif water_reason is not None:
            self.native, self.native_reason = None, f"the water callback runs in Python: {water_reason}"
        else:
            try:
                self.native, self.native_reason = NativeActuators(self.actuators, tau_user_b), None
            except NativeUnavailable as exc:
                self.native, self.native_reason = None, str(exc)
        if choice and self.native is None:
            raise ConfigError(f"compiled actuators unavailable: {self.native_reason}", field="native_actuators")

    def reset(self) -> None:
        """Clear commands and states (scheduled faults are kept: then actuation stays on)."""
        self.actuators.reset()
        self.on = bool(self.actuators.faults)
        self._fin_visuals.shown = None  # whatever the model holds now, show the fins anew
        self.show_fins()

    def set_commands(self, values) -> None:
        """Command the actuators until changed (array in name order, or a dict by name)."""
        if self.actuators.n == 0:
            raise ConfigError(f"vehicle '{self.vehicle}' has no actuators ({self.actuators.source})",
                              field="commands")
        self.actuators.set_commands(values)
        self.on = True

    def allocator(self, method: str = "qp") -> ActuatorAllocator:
        """The allocator for ``method`` ("qp" or "pinv"), built once."""
        if not isinstance(method, str) or method not in ALLOCATORS:
            raise ConfigError(f"unknown allocator {method!r}; expected one of {list(ALLOCATORS)}",
                              field="allocator")
        if method not in self._allocators:
            self._allocators[method] = ActuatorAllocator(self.actuators, method)
        return self._allocators[method]

    def set_desired_wrench(self, tau_b: np.ndarray, nu_r_b: np.ndarray, t: float,
                           allocator: str = "qp") -> AllocationResult:
        """Allocate tau_b (FRD) at the velocity through the water nu_r_b and time t; hold its commands."""
        result = self.allocator(allocator).allocate(tau_b, nu_r_b, t)
        self.set_commands(result.commands)
        return result

    def set_fault(self, name: str, value: float, time: float) -> None:
        """From ``time`` (s) on, actuator ``name`` is stuck at ``value`` (its command units)."""
        self.actuators.set_fault(name, real_number(value, "value"), real_number(time, "time", non_negative=True))
        self.on = True

    def clear_faults(self, name: str | None = None) -> None:
        """Repair one actuator (by name) or all."""
        self.actuators.clear_faults(name)

    def step(self, dt: float, t: float, nu_r_b: np.ndarray) -> np.ndarray:
        """Advance the actuators over dt from time t; their wrench (FRD, about the origin)."""
        return self.actuators.step(dt, t, nu_r_b)

    def state(self, t: float) -> ActuatorState:
        """Commands, outputs, thrusts (N), fin angles (rad) and the applied actuator wrench."""
        return self.actuators.state(t)

    @property
    def wrench_b(self) -> np.ndarray:
        """Actuator wrench (FRD, about the origin) of the last physics step; zeros when off."""
        return self.actuators.wrench_b if self.on else np.zeros(6)

    def show_fins(self) -> None:
        """Turn the fins' visual geoms to their angles (appearance only)."""
        self._fin_visuals.show(self.model, self.actuators.fin_angles)


class _FinVisuals:
    """The fins' visual geoms turned about their hinges by the fin angles (appearance only).

    A turn by delta about the unit hinge a (FLU) is the quaternion q_t = [cos(delta/2),
    sin(delta/2) a], and the quaternion product is bilinear, so the geom's quaternion
    q_t q_0 = cos(delta/2) q_0 + sin(delta/2) ([0, a] q_0) for its quaternion q_0 at zero
    angle: [0, a] q_0 is computed once, and each showing is two scaled sums (skipped when the
    angles are those shown last: a step(1) loop with the fins at rest pays nothing).
    """

    def __init__(self, model: mujoco.MjModel, actuators: ActuatorSet):
        shown = [j for j, fin in enumerate(actuators.fins) if fin.geom_id >= 0]
        self.fins = np.array(shown, dtype=int)
        self.geoms = np.array([actuators.fins[j].geom_id for j in shown], dtype=int)
        self.q0 = model.geom_quat[self.geoms].copy()
        self.q_hinge = np.zeros_like(self.q0)
        for k, j in enumerate(shown):
            hinge = np.concatenate([[0.0], frames.vector_flu_from_frd(actuators.fins[j].hinge_b)])
            mujoco.mju_mulQuat(self.q_hinge[k], hinge, self.q0[k])
        self.shown: bytes | None = None
        """The fin angles (their bytes) last shown; None: show whatever they are."""

    def show(self, model: mujoco.MjModel, fin_angles: np.ndarray) -> None:
        shown = fin_angles.tobytes()
        if len(self.geoms) and shown != self.shown:
            self.shown = shown
            half = 0.5 * fin_angles[self.fins, None]
            model.geom_quat[self.geoms] = np.cos(half) * self.q0 + np.sin(half) * self.q_hinge
