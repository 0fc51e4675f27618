"""Open-loop control: a schedule of body wrenches and/or actuator commands."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np

from ..config import NonNegative, Vec
from ..errors import ConfigError
from .base import Command, ControlContext, ControllerInfo


@dataclass(frozen=True)
class ScheduleEntry:
    """From ``time`` (s) on, hold ``wrench`` (FRD [X, Y, Z, K, M, N]) and/or ``actuators``.

    Actuators keep their last commands until an entry gives new ones (like a real
    vehicle's set-points); write zeros to stop them.
    """

    time: Annotated[float, NonNegative()]
    wrench: Annotated[tuple, Vec(6)] | None = None
    actuators: tuple[float, ...] | None = None


@dataclass(frozen=True)
class OpenLoopSettings:
    schedule: tuple[ScheduleEntry, ...] = ()

    def __post_init__(self):
        times = [e.time for e in self.schedule]
        if times != sorted(times):
            raise ConfigError(f"schedule times must increase, found {times}", field="schedule")


class OpenLoopController:
    """Plays its schedule: at time t the last entry with entry.time <= t holds."""

    def __init__(self, settings: OpenLoopSettings):
        self.settings = settings

    def reset(self, context: ControlContext) -> None:
        n = len(context.actuator_names)
        for i, e in enumerate(self.settings.schedule):
            if e.actuators is not None and len(e.actuators) != n:
                raise ConfigError(f"expected {n} actuator commands ({', '.join(context.actuator_names)}), "
                                  f"found {len(e.actuators)}", field=f"schedule[{i}].actuators")

    def __call__(self, t, eta, nu):
        active = None
        for entry in self.settings.schedule:
            if entry.time <= t + 1e-12:
                active = entry
        if active is None:
            return Command(wrench_b=np.zeros(6)), ControllerInfo()
        wrench = None if active.wrench is None else np.array(active.wrench)
        act = None if active.actuators is None else np.array(active.actuators)
        return Command(wrench_b=wrench, actuators=act), ControllerInfo()
