"""Scenario files (``scenarios/*.toml``) validated into typed objects.

Units are SI; angles are degrees at this edge (fields ending in ``_deg``) and
radians everywhere inside. Positions are NED (m). The README's "Scenario files"
section shows every field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np

from .catalog import data_dir, declared_vehicle_name, is_path_like, vehicle_dir
from .config import NonNegative, Positive, Vec, load_typed, read_toml
from .errors import ConfigError, UnknownVehicleError

Vec2 = Annotated[tuple, Vec(2)]
Vec3 = Annotated[tuple, Vec(3)]
PositiveFloat = Annotated[float, Positive()]
NonNegativeFloat = Annotated[float, NonNegative()]


@dataclass(frozen=True)
class PhysicsSpec:
    """dt: physics step (s); integrator: MuJoCo's name."""

    dt: PositiveFloat = 0.005
    integrator: Literal["Euler", "RK4", "implicitfast", "implicit"] = "RK4"


@dataclass(frozen=True)
class ControlSpec:
    """dt: control step (s), an integer multiple of the physics step; controller: a
    name from ``controllers/*.toml``; settings: per-scenario overrides of its settings;
    allocator: what becomes of a controller's body wrench: "none" applies it to the body
    as it is (ideal actuation), "qp" or "pinv" shares it out to the vehicle's thrusters
    and fins (uwsim.allocation), with their limits, lags and faults. Actuator commands
    from a controller go to the actuators directly, whatever the allocator."""

    controller: str = "open_loop"
    dt: PositiveFloat = 0.05
    settings: dict = field(default_factory=dict)
    allocator: Literal["none", "qp", "pinv"] = "none"


@dataclass(frozen=True)
class InitialState:
    """position (m, NED), euler_deg (roll, pitch, yaw in degrees), body velocities (FRD)."""

    position: Vec3 = (0.0, 0.0, 0.0)
    euler_deg: Vec3 = (0.0, 0.0, 0.0)
    linear_velocity: Vec3 = (0.0, 0.0, 0.0)
    angular_velocity_deg: Vec3 = (0.0, 0.0, 0.0)

    @property
    def eta(self) -> np.ndarray:
        return np.concatenate([self.position, np.radians(self.euler_deg)])

    @property
    def nu(self) -> np.ndarray:
        return np.concatenate([self.linear_velocity, np.radians(self.angular_velocity_deg)])


@dataclass(frozen=True)
class GaussMarkovSpec:
    """One Gauss-Markov channel: mean, stationary sigma, time constant tau (s), bounds."""

    mean: float
    sigma: NonNegativeFloat = 0.0
    tau: PositiveFloat = 60.0
    lo: float = -math.inf
    hi: float = math.inf


@dataclass(frozen=True)
class CurrentSpec:
    """The water's motion.

    type = "none" | "constant" (velocity, m/s NED) | "gauss_markov" (speed, m/s;
    direction_deg, from north towards east; sample_period, s) | "tidal" (velocity
    + amplitude * sin(2 pi t / period)) | "jet" (seed 001: a northward jet
    amplitude * exp(-((y - center_east) / width)^2) * cos(2 pi t / period)).
    """

    type: Literal["none", "constant", "gauss_markov", "tidal", "jet"] = "none"
    velocity: Vec3 = (0.0, 0.0, 0.0)
    amplitude: Vec3 = (0.0, 0.0, 0.0)
    period: PositiveFloat = 60.0
    speed: GaussMarkovSpec | None = None
    direction_deg: GaussMarkovSpec | None = None
    sample_period: PositiveFloat = 1.0
    center_east: float = 0.0
    width: PositiveFloat = 1.0

    def __post_init__(self):
        if self.type == "gauss_markov" and (self.speed is None or self.direction_deg is None):
            raise ConfigError("type 'gauss_markov' needs [current.speed] and [current.direction_deg]",
                              field="type")
        for name in ("speed", "direction_deg"):
            ch = getattr(self, name)
            if ch is not None and not (ch.lo <= ch.mean <= ch.hi):
                raise ConfigError(f"need lo <= mean <= hi, found lo = {ch.lo}, mean = {ch.mean}, hi = {ch.hi}",
                                  field=name)
        if self.speed is not None and self.speed.mean < 0:
            raise ConfigError(f"a speed must be >= 0, found mean = {self.speed.mean}", field="speed.mean")


@dataclass(frozen=True)
class Waypoint:
    """A target: position (m, NED), optional heading (deg), acceptance radius (m)."""

    position: Vec3
    tolerance: PositiveFloat = 1.0
    heading_deg: float | None = None


@dataclass(frozen=True)
class Obstacle:
    """A static body (sphere, box, cylinder) or a surface ship moving along a path.

    Static: position (m, NED) and size (m: sphere [radius]; box [half x, y, z];
    cylinder [radius, half height]). Ship: hull [length, beam] (m), draft (m),
    path of NED [north, east] points (m), speed (m/s), loop (restart at the start).
    """

    name: str
    type: Literal["ship", "sphere", "box", "cylinder"]
    position: Vec3 | None = None
    size: tuple[float, ...] = ()
    hull: Vec2 | None = None
    draft: PositiveFloat = 1.0
    path: tuple[Vec2, ...] = ()
    speed: NonNegativeFloat = 0.0
    loop: bool = True

    def __post_init__(self):
        if self.type == "ship":
            if self.hull is None or len(self.path) < 2:
                raise ConfigError("a ship needs hull = [length, beam] and a path of >= 2 points",
                                  field="hull" if self.hull is None else "path")
            if min(self.hull) <= 0:
                raise ConfigError(f"hull sizes must be > 0, found {list(self.hull)}", field="hull")
        else:
            if self.position is None:
                raise ConfigError(f"a {self.type} needs a position", field="position")
            need = {"sphere": 1, "box": 3, "cylinder": 2}[self.type]
            if len(self.size) != need or min(self.size) <= 0:
                raise ConfigError(f"a {self.type} needs size = {need} positive numbers, found {list(self.size)}",
                                  field="size")


@dataclass(frozen=True)
class Fault:
    """From ``time`` (s) on, ``actuator`` is stuck at ``value`` (0: failed off)."""

    actuator: str
    time: NonNegativeFloat = 0.0
    value: float = 0.0


@dataclass(frozen=True)
class Outputs:
    """Which records a run writes (the summary is always written)."""

    mcap: bool = True
    rrd: bool = True
    plots: bool = True


@dataclass(frozen=True)
class Scenario:
    """A whole run: vehicle, start, water, goals, obstacles, controller, faults, outputs."""

    name: str
    vehicle: str
    duration: PositiveFloat
    description: str = ""
    seed: Annotated[int, NonNegative()] = 0
    physics: PhysicsSpec = PhysicsSpec()
    control: ControlSpec = ControlSpec()
    initial: InitialState = InitialState()
    current: CurrentSpec = CurrentSpec()
    waypoints: tuple[Waypoint, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    faults: tuple[Fault, ...] = ()
    outputs: Outputs = Outputs()

    def __post_init__(self):
        try:
            vehicle_dir(self.vehicle)
        except UnknownVehicleError as exc:
            raise UnknownVehicleError(exc.message, field="vehicle") from exc
        ratio = self.control.dt / self.physics.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ConfigError(
                f"control.dt = {self.control.dt} s is not an integer multiple of physics.dt = "
                f"{self.physics.dt} s (ratio {ratio:.6g})", field="control.dt")
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise ConfigError(f"obstacle names must be unique, found {names}", field="obstacles")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.control.dt / self.physics.dt)

    def with_changes(self, *, duration: float | None = None, seed: int | None = None) -> "Scenario":
        """The scenario with a command-line duration or seed put in (validated)."""
        changes: dict[str, Any] = {}
        if duration is not None:
            if not (math.isfinite(duration) and duration > 0):
                raise ConfigError(f"must be > 0 s, found {duration}", field="--duration")
            changes["duration"] = float(duration)
        if seed is not None:
            if seed < 0:
                raise ConfigError(f"must be >= 0, found {seed}", field="--seed")
            changes["seed"] = int(seed)
        return dataclasses.replace(self, **changes)


def scenario_names() -> list[str]:
    """Names of the scenarios uwsim ships."""
    return sorted(p.stem for p in data_dir("scenarios").glob("*.toml"))


def resolve_scenario_path(name_or_path: str) -> Path:
    """A shipped scenario name ("lauv_dive") or a path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    shipped = data_dir("scenarios") / f"{name_or_path}.toml"
    if shipped.is_file():
        return shipped
    raise ConfigError(f"no scenario file or shipped scenario named '{name_or_path}'; "
                      f"shipped: {', '.join(scenario_names())}", file=name_or_path)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario (a shipped name or a file path).

    A vehicle or controller given as a relative path is taken from the scenario file's folder.
    """
    path = resolve_scenario_path(str(name_or_path))
    table = read_toml(path)
    vehicle = table.get("vehicle") if isinstance(table, dict) else None
    if isinstance(vehicle, str) and is_path_like(vehicle):  # a folder next to the scenario file
        try:
            table = {**table, "vehicle": str(vehicle_dir(vehicle, relative_to=path.parent))}
        except UnknownVehicleError as exc:
            raise UnknownVehicleError(exc.message, file=str(path), field="vehicle") from exc
    control = table.get("control") if isinstance(table, dict) else None
    controller = control.get("controller") if isinstance(control, dict) else None
    if isinstance(controller, str) and (controller.endswith(".toml") or is_path_like(controller)):
        table = {**table, "control": {**control, "controller": str(path.parent / Path(controller).expanduser())}}
    scenario = load_typed(Scenario, table, file=str(path))
    from .controllers import load_controller_config  # validates the name and the settings

    from .controllers.open_loop import OpenLoopSettings

    _, settings = load_controller_config(scenario.control.controller, scenario.control.settings,
                                         file=str(path), field="control",
                                         vehicle=declared_vehicle_name(scenario.vehicle))
    names = actuator_names(scenario.vehicle)
    if isinstance(settings, OpenLoopSettings):
        for i, entry in enumerate(settings.schedule):
            if entry.actuators is not None and len(entry.actuators) != len(names):
                raise ConfigError(f"expected {len(names)} actuator commands ({', '.join(names)}), "
                                  f"found {len(entry.actuators)}", file=str(path),
                                  field=f"control.settings.schedule[{i}].actuators")
    for i, fault in enumerate(scenario.faults):
        if fault.actuator not in names:
            raise ConfigError(f"unknown actuator '{fault.actuator}' of vehicle '{scenario.vehicle}'; "
                              f"expected one of {list(names)}", file=str(path), field=f"faults[{i}].actuator")
    return scenario


def actuator_names(vehicle: str) -> tuple[str, ...]:
    """A vehicle's actuator names in their documented order (thrusters, then fins)."""
    from .actuators import load_actuator_file

    path = vehicle_dir(vehicle) / "actuators.toml"
    if not path.is_file():
        return ()
    spec = load_actuator_file(path)
    return tuple(t.name or t.site for t in spec.thruster) + tuple(f.name or f.site for f in spec.fin)
