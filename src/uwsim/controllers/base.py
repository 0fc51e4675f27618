"""What every controller takes and returns. Controllers never import MuJoCo."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np

from ..dynamics.params import VehicleParams


@dataclass(frozen=True)
class Target:
    """A goal pose: NED position (m), optional heading (rad), acceptance radius (m)."""

    position_n: np.ndarray
    tolerance: float = 1.0
    heading: float | None = None


@dataclass(frozen=True)
class ControlContext:
    """Everything fixed for a run that a controller may use.

    ship_positions(t) gives the NED [north, east] of every moving ship at time t
    (the obstacles a controller may predict). actuators is the plant's
    uwsim.plant.actuators.ActuatorSet (geometry and limits, to be read, not stepped;
    None: a controller builds its own from the vehicle's files), and
    actuator_outputs() gives the actuators' measured outputs now, in its order:
    thrust (N) of each thruster, then angle (rad) of each fin. current_forecast is the
    scenario's known current (a uwsim.dynamics.flow_forecast.FlowForecast, None: not given) and
    static_obstacles its spheres, boxes and cylinders (uwsim.app.scenario.Obstacle), for a
    controller that predicts them; vehicle_radius (m) bounds the vehicle's geoms about its
    origin (the distance its centre must keep from an obstacle's surface to clear it).
    initial_eta is the pose the run starts from (the scenario's [initial] eta; None where no
    run set it), for controllers that plan before the first step (uwsim.controllers.plan_playback).
    """

    params: VehicleParams
    dt: float
    targets: Sequence[Target] = ()
    ship_positions: Callable[[float], np.ndarray] | None = None
    actuator_names: Sequence[str] = ()
    actuators: object | None = None
    actuator_outputs: Callable[[], np.ndarray] | None = None
    current_forecast: object | None = None
    static_obstacles: Sequence[object] = ()
    vehicle_radius: float = 0.0
    initial_eta: np.ndarray | None = None


@dataclass
class Command:
    """A controller's output: a desired body wrench (FRD, N and N m, about the origin)
    and/or actuator commands in the vehicle's documented actuator order."""

    wrench_b: np.ndarray | None = None
    actuators: np.ndarray | None = None


@dataclass
class ControllerInfo:
    """What happened inside one control step (logged and summarised)."""

    status: str = "ok"
    solve_time: float = 0.0
    cost: float = math.nan
    predicted_eta: np.ndarray | None = None  # (N, 6) predicted poses, NED
    extra: dict = field(default_factory=dict)


class Controller(Protocol):
    """Controllers are called at the control rate with the measured state."""

    def reset(self, context: ControlContext) -> None: ...

    def __call__(self, t: float, eta: np.ndarray, nu: np.ndarray) -> tuple[Command, ControllerInfo]: ...
