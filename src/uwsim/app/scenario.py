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

from ..catalog import data_dir, declared_vehicle_name, is_path_like, vehicle_dir
from ..config import SAFE_NAME, NonNegative, Positive, Vec, check_safe_name, load_typed, read_toml
from ..errors import ConfigError, UnknownVehicleError

# Sane upper bounds. Past them a number is a typing error, not a scenario: nothing in the
# water is that big or fast, and the run would overflow or never end.
MAX_COORDINATE_M = 1e5
"""|coordinate| and size limit (m) of positions, paths and obstacles: 100 km. The records
(MCAP, Rerun) draw in single precision, whose step at 1e5 m is already 8 mm."""
MAX_SHIP_SPEED_M_S = 30.0
"""A ship's speed (m/s): 58 kn, beyond the fastest ferries (about 40-50 kn)."""
MAX_HULL_M = (500.0, 100.0)
"""A ship's length and beam (m): the largest ships are about 400 m by 62 m."""
MAX_DRAFT_M = 30.0
"""A ship's draft (m): the deepest tankers draw about 25 m."""
MAX_CURRENT_M_S = 10.0
"""A current's speed component (m/s): the strongest tidal streams (Saltstraumen) reach about 10."""
MAX_VEHICLE_SPEED_M_S = 30.0
"""The start's body speed components (m/s), well under the runner's divergence limit (100)."""
MAX_VEHICLE_TURN_DEG_S = 720.0
"""The start's angular speed components (deg/s): two turns a second."""
MAX_SUBSTEPS = 1_000_000
"""Physics steps per control step. A physics step takes about 8 us (LAUV and ODIN, compiled
water, a busy 2-core machine), so one control step then lasts about 8 s of wall time."""
MAX_PHYSICS_STEPS = 1_000_000_000
"""Physics steps in a whole run: about 2 h 15 min at 8 us a step before any controller or
record time; beyond it a run is a mistake (and 1e308 s overflows the step count)."""

def check_bound(values, limit: float, unit: str, field: str) -> None:
    """ConfigError naming ``field`` unless every |value| <= ``limit`` (see the MAX_* constants)."""
    worst = max((abs(v) for v in values), default=0.0)
    if worst > limit:
        raise ConfigError(f"found {list(values)}, expected values within +-{limit:g} {unit}", field=field)


def check_steps(duration: float, control_dt: float, physics_dt: float) -> None:
    """The run's time steps: control.dt an integer multiple of physics.dt and no longer than the
    run, at most MAX_SUBSTEPS physics steps per control step and MAX_PHYSICS_STEPS in all."""
    ratio = control_dt / physics_dt
    if ratio > MAX_SUBSTEPS:
        raise ConfigError(f"physics.dt = {physics_dt:g} s needs {ratio:.3g} physics steps per control step "
                          f"(control.dt = {control_dt:g} s), expected at most {MAX_SUBSTEPS:.0e}",
                          field="physics.dt")
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ConfigError(
            f"control.dt = {control_dt} s is not an integer multiple of physics.dt = "
            f"{physics_dt} s (ratio {ratio:.6g})", field="control.dt")
    if control_dt > duration * (1 + 1e-9):
        raise ConfigError(f"control.dt = {control_dt:g} s is longer than the whole run (duration = {duration:g} s)",
                          field="control.dt")
    if duration / physics_dt > MAX_PHYSICS_STEPS:
        raise ConfigError(f"duration = {duration:g} s is {duration / physics_dt:.3g} physics steps of "
                          f"{physics_dt:g} s, expected at most {MAX_PHYSICS_STEPS:.0e}", field="duration")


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
    and fins (uwsim.plant.allocation), with their limits, lags and faults. Actuator commands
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

    def __post_init__(self):
        check_bound(self.position, MAX_COORDINATE_M, "m", "position")
        check_bound(self.linear_velocity, MAX_VEHICLE_SPEED_M_S, "m/s", "linear_velocity")
        check_bound(self.angular_velocity_deg, MAX_VEHICLE_TURN_DEG_S, "deg/s", "angular_velocity_deg")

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
        check_bound(self.velocity, MAX_CURRENT_M_S, "m/s", "velocity")
        check_bound(self.amplitude, MAX_CURRENT_M_S, "m/s", "amplitude")
        if self.speed is not None:
            check_bound((self.speed.mean, self.speed.sigma), MAX_CURRENT_M_S, "m/s", "speed")
        check_bound((self.center_east, self.width), MAX_COORDINATE_M, "m", "center_east")


@dataclass(frozen=True)
class Waypoint:
    """A target: position (m, NED), optional heading (deg), acceptance radius (m)."""

    position: Vec3
    tolerance: PositiveFloat = 1.0
    heading_deg: float | None = None

    def __post_init__(self):
        check_bound(self.position, MAX_COORDINATE_M, "m", "position")
        check_bound((self.tolerance,), MAX_COORDINATE_M, "m", "tolerance")


@dataclass(frozen=True)
class Obstacle:
    """A static body (sphere, box, cylinder) or a surface ship moving along a path.

    Static: position (m, NED) and size (m: sphere [radius]; box [half x, y, z];
    cylinder [radius, half height]). Ship: hull [length, beam] (m), draft (m),
    path of NED [north, east] points (m), speed (m/s), loop (round the lane for ever, an open lane
    closed by a straight leg back to its start; else it stops at the lane's end).
    ``name`` matches :data:`uwsim.config.SAFE_NAME` and is no name of the vehicle's scene.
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
        check_safe_name(self.name, field="name")
        if self.type == "ship":
            if self.hull is None or len(self.path) < 2:
                raise ConfigError("a ship needs hull = [length, beam] and a path of >= 2 points",
                                  field="hull" if self.hull is None else "path")
            if min(self.hull) <= 0:
                raise ConfigError(f"hull sizes must be > 0, found {list(self.hull)}", field="hull")
            for size, limit, what in zip(self.hull, MAX_HULL_M, ("length", "beam")):
                if size > limit:
                    raise ConfigError(f"a hull {what} of {size:g} m is beyond any ship's (at most {limit:g} m)",
                                      field="hull")
            if self.draft > MAX_DRAFT_M:
                raise ConfigError(f"a draft of {self.draft:g} m is beyond any ship's (at most {MAX_DRAFT_M:g} m)",
                                  field="draft")
            if self.speed > MAX_SHIP_SPEED_M_S:
                raise ConfigError(f"a ship speed of {self.speed:g} m/s is beyond any ship's "
                                  f"(at most {MAX_SHIP_SPEED_M_S:g} m/s)", field="speed")
            for i, point in enumerate(self.path):
                check_bound(point, MAX_COORDINATE_M, "m", f"path[{i}]")
        else:
            if self.position is None:
                raise ConfigError(f"a {self.type} needs a position", field="position")
            need = {"sphere": 1, "box": 3, "cylinder": 2}[self.type]
            if len(self.size) != need or min(self.size) <= 0:
                raise ConfigError(f"a {self.type} needs size = {need} positive numbers, found {list(self.size)}",
                                  field="size")
            check_bound(self.position, MAX_COORDINATE_M, "m", "position")
            check_bound(self.size, MAX_COORDINATE_M, "m", "size")

    @property
    def scene_names(self) -> tuple[str, ...]:
        """The MJCF names this obstacle adds to the scene (see :func:`uwsim.app.world.compose_scene`)."""
        return (self.name, f"{self.name}_hull") if self.type == "ship" else (self.name,)


@dataclass(frozen=True)
class Fault:
    """From ``time`` (s) on, ``actuator`` is stuck at ``value`` (0: failed off)."""

    actuator: str
    time: NonNegativeFloat = 0.0
    value: float = 0.0


@dataclass(frozen=True)
class NavigationSpec:
    """[navigation]: the vehicle's sensors (``models/<vehicle>/sensors.toml``) and its
    error-state EKF (uwsim.navigation) run alongside; ``controller_input`` chooses what the
    controller is given: "truth" (the simulator's state) or "estimate" (the filter's).

    fix_period: seconds between USBL fixes (default: the sensor's rate); dvl_outages: sim-time
    windows [start, end] (s) without DVL bottom lock; initial_position_sigma (m) and
    initial_velocity_sigma (m/s): the filter's initial uncertainty, its initial error drawn
    from them with the seed; initial_current_sigma (m/s): the prior std of each horizontal
    component of the current the filter estimates (starting from 0); fuse_water_track: fuse the
    DVL's water-track readings (velocity through the water) when bottom lock is lost;
    latency_compensation: fuse each reading at the time it is valid for (False: as if valid on
    arrival).
    """

    controller_input: Literal["truth", "estimate"] = "truth"
    fix_period: PositiveFloat | None = None
    dvl_outages: tuple[Vec2, ...] = ()
    initial_position_sigma: NonNegativeFloat = 1.0
    initial_velocity_sigma: NonNegativeFloat = 0.05
    initial_current_sigma: PositiveFloat = 0.5
    fuse_water_track: bool = True
    latency_compensation: bool = True

    def __post_init__(self):
        for i, (a, b) in enumerate(self.dvl_outages):
            if not 0 <= a < b:
                raise ConfigError(f"expected [start, end] with 0 <= start < end, found [{a}, {b}]",
                                  field=f"dvl_outages[{i}]")


@dataclass(frozen=True)
class Outputs:
    """Which records a run writes (the summary is always written)."""

    mcap: bool = True
    rrd: bool = True
    plots: bool = True
    time: Literal["sim", "wall"] = "sim"  # MCAP stamps from 0, or from the wall clock at the run's start


@dataclass(frozen=True)
class Scenario:
    """A whole run: vehicle, start, water, goals, obstacles, controller, faults, outputs.

    ``name`` names the run folder: it matches :data:`uwsim.config.SAFE_NAME`.
    """

    name: str
    vehicle: str
    duration: PositiveFloat
    description: str = ""
    seed: Annotated[int, NonNegative()] = 0
    end_on_mission_complete: bool = False  # end the run at the control step after the last waypoint is reached
    physics: PhysicsSpec = PhysicsSpec()
    control: ControlSpec = ControlSpec()
    initial: InitialState = InitialState()
    current: CurrentSpec = CurrentSpec()
    waypoints: tuple[Waypoint, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    faults: tuple[Fault, ...] = ()
    outputs: Outputs = Outputs()
    navigation: NavigationSpec | None = None
    vehicle_overrides: dict = field(default_factory=dict)  # VehicleParams fields, e.g. r_g = [0, 0, 0]

    def __post_init__(self):
        check_safe_name(self.name, field="name")
        try:
            vehicle_dir(self.vehicle)
        except UnknownVehicleError as exc:
            raise UnknownVehicleError(exc.message, field="vehicle") from exc
        check_steps(self.duration, self.control.dt, self.physics.dt)
        if self.navigation is not None:  # the filter's current model must cover the scenario's
            from ..navigation.ekf import current_random_walk

            current_random_walk(self.current)
        names = [n for o in self.obstacles for n in o.scene_names]
        if len(set(names)) != len(names):
            raise ConfigError(f"obstacle names must be unique (a ship also adds '<name>_hull'), found {names}",
                              field="obstacles")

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
        try:
            return dataclasses.replace(self, **changes)
        except ConfigError as exc:  # e.g. a duration shorter than the control period
            raise ConfigError(f"{exc.field}: {exc.message}", field="--duration") from exc

    def with_outputs(self, **switches) -> "Scenario":
        """The scenario with some of its :class:`Outputs` changed, e.g. ``with_outputs(mcap=False,
        rrd=False, plots=False)`` for a run that writes only its summary."""
        return dataclasses.replace(self, outputs=dataclasses.replace(self.outputs, **switches))


def scenario_names() -> list[str]:
    """Names of the scenarios uwsim ships."""
    return sorted(p.stem for p in data_dir("scenarios").glob("*.toml"))


def resolve_scenario_path(name_or_path: str) -> Path:
    """A path to a scenario file, or a shipped scenario name ("lauv_dive").

    A folder is never a scenario file: a folder ``./lauv_seed003`` (left by ``--out``) does
    not hide the shipped scenario of that name.
    """
    path = Path(name_or_path)
    if path.is_file() or (path.suffix == ".toml" and not path.exists()):
        return path  # a missing .toml is reported by read_toml, naming it
    shipped = data_dir("scenarios") / f"{name_or_path}.toml"
    if SAFE_NAME.fullmatch(name_or_path) and shipped.is_file():
        return shipped
    what = "is a folder, not a scenario file, and names no" if path.is_dir() else "is no scenario file and no"
    raise ConfigError(f"{what} shipped scenario; shipped: {', '.join(scenario_names())}", file=name_or_path)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario (a shipped name or a file path), against its vehicle too:
    controller settings, fault values, obstacle names and the start clear of obstacles.

    A vehicle or controller given as a relative path is taken from the scenario file's folder.
    """
    path = resolve_scenario_path(str(name_or_path))
    return scenario_from_table(read_toml(path), path)


def scenario_from_table(table: dict, path: Path) -> Scenario:
    """:func:`load_scenario` of a scenario table read from (or changed after reading) ``path``."""
    file = str(path)
    table = _paths_from_file(table, path)
    scenario = load_typed(Scenario, table, file=file)
    from ..controllers import load_controller_config  # validates the name and the settings

    _, settings = load_controller_config(scenario.control.controller, scenario.control.settings,
                                         file=file, field="control",
                                         vehicle=declared_vehicle_name(scenario.vehicle))
    for check in (_check_vehicle_overrides, _check_controller, _check_faults, _check_obstacle_names,
                  _check_start_clear):
        try:
            check(scenario, settings)
        except ConfigError as exc:
            if exc.file is not None:
                raise
            raise ConfigError(exc.message, file=file, field=exc.field) from exc
    return scenario


def _paths_from_file(table, path: Path):
    """The scenario table with a vehicle folder or controller file given by a relative path
    made absolute from the scenario file's folder."""
    if not isinstance(table, dict):
        return table
    vehicle = table.get("vehicle")
    if isinstance(vehicle, str) and is_path_like(vehicle):
        try:
            table = {**table, "vehicle": str(vehicle_dir(vehicle, relative_to=path.parent))}
        except UnknownVehicleError as exc:
            raise UnknownVehicleError(exc.message, file=str(path), field="vehicle") from exc
    control = table.get("control")
    controller = control.get("controller") if isinstance(control, dict) else None
    if isinstance(controller, str) and (controller.endswith(".toml") or is_path_like(controller)):
        table = {**table, "control": {**control, "controller": str(path.parent / Path(controller).expanduser())}}
    return table


def _check_vehicle_overrides(scenario: Scenario, settings) -> None:
    """``vehicle_overrides`` are VehicleParams fields of the right shape (as the Simulator takes them)."""
    if not scenario.vehicle_overrides:
        return
    from ..plant.vehicle_files import load_params

    try:
        load_params(scenario.vehicle).replace(**scenario.vehicle_overrides)
    except ConfigError as exc:
        key = exc.field if exc.field in scenario.vehicle_overrides else None
        raise ConfigError(exc.message, field="vehicle_overrides" + (f".{key}" if key else "")) from exc


def _check_controller(scenario: Scenario, settings) -> None:
    """The settings' vector lengths and bounds against the vehicle's inputs, as the controller's
    reset sizes them (open loop: actuator commands; MPCs: one weight and bound per input)."""
    from ..controllers import shipped_type_of

    kind = shipped_type_of(settings)
    if kind == "open_loop":
        names = actuator_names(scenario.vehicle)
        for i, entry in enumerate(settings.schedule):
            if entry.actuators is not None and len(entry.actuators) != len(names):
                raise ConfigError(f"expected {len(names)} actuator commands ({', '.join(names)}), "
                                  f"found {len(entry.actuators)}", field=f"control.settings.schedule[{i}].actuators")
    if kind not in ("linear_mpc", "nmpc"):
        return
    n_u = mpc_input_count(settings, scenario.vehicle)
    inputs = "actuators" if settings.inputs == "actuators" else "body-wrench inputs"
    for name, allow_empty in (("r_diag", False), ("rd_diag", True)):
        found = len(getattr(settings, name))
        if found != n_u and not (allow_empty and found == 0):
            raise ConfigError(f"expected {n_u} weights (one per input: {n_u} {inputs} of '{scenario.vehicle}')"
                              f"{' or none' if allow_empty else ''}, found {found}", field=f"control.settings.{name}")


def mpc_input_count(settings, vehicle: str) -> int:
    """The number of inputs an MPC with these settings has on ``vehicle`` (6 body-wrench inputs,
    or one per actuator), through the controllers' own ``input_setup``, which also checks the
    input bounds (lengths, and input_min <= input_max with the actuators' own limits).

    The state weights are always 12 (``q_diag``): the lagged actuator outputs that
    ``actuator_dynamics = "states"`` adds to the model state are weighed through R, not Q."""
    from ..plant.actuators import actuator_set_for
    from ..controllers.mpc_common import input_setup
    from ..plant.vehicle_files import load_params

    try:
        input_map, *_ = input_setup(settings, load_params(vehicle), None, actuator_set_for(vehicle))
    except ConfigError as exc:
        raise ConfigError(exc.message, field=f"control.settings.{exc.field}") from exc
    return input_map.n_u


def _check_faults(scenario: Scenario, settings) -> None:
    """Each fault names an actuator of the vehicle and a stuck value within its range."""
    from ..plant.actuators import actuator_set_for

    if not scenario.faults:
        return
    actuators = actuator_set_for(scenario.vehicle)
    for i, fault in enumerate(scenario.faults):
        if fault.actuator not in actuators.names:
            raise ConfigError(f"unknown actuator '{fault.actuator}' of vehicle '{scenario.vehicle}'; "
                              f"expected one of {list(actuators.names)}", field=f"faults[{i}].actuator")
        try:
            actuators.set_fault(fault.actuator, fault.value, fault.time)  # the run's own check
        except ConfigError as exc:
            raise ConfigError(exc.message, field=f"faults[{i}].value") from exc


def _check_obstacle_names(scenario: Scenario, settings) -> None:
    """Obstacle names must not be names of the vehicle's scene (its bodies, geoms, sites...)."""
    taken = scene_names(scenario.vehicle)
    for i, o in enumerate(scenario.obstacles):
        clash = [n for n in o.scene_names if n in taken]
        if clash:
            raise ConfigError(f"'{clash[0]}' is already a name in the scene of vehicle '{scenario.vehicle}'; "
                              f"expected a name not among {sorted(taken)}", field=f"obstacles[{i}].name")


def _check_start_clear(scenario: Scenario, settings) -> None:
    """No obstacle (a ship where it is at t = 0) may touch the vehicle's bounding sphere at the start."""
    from .world import ship_from_obstacle

    radius = vehicle_radius(scenario.vehicle)
    p = np.asarray(scenario.initial.position, float)
    for i, o in enumerate(scenario.obstacles):
        if o.type == "ship":
            ship = ship_from_obstacle(o)
            center, psi = ship.pose_at(0.0)
            c, s = math.cos(psi), math.sin(psi)
            d = p - (center + ship.box_center_n)
            local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])  # into the hull's frame
            gap = box_gap(local, ship.half_size_mj)
        else:
            gap = obstacle_gap(o, p)
        if gap < radius:
            raise ConfigError(f"the vehicle starts at {list(scenario.initial.position)}, {max(gap, 0.0):.3g} m from "
                              f"this {o.type}: it must start clear of it by its bounding radius "
                              f"({radius:.3g} m)", field=f"obstacles[{i}]")


def box_gap(d: np.ndarray, half: np.ndarray) -> float:
    """Distance (m) from a point at offset d from a box's centre (in its axes) to the box (0 inside)."""
    return float(np.linalg.norm(np.maximum(np.abs(d) - half, 0.0)))


def obstacle_gap(o: Obstacle, p_n: np.ndarray) -> float:
    """Distance (m) from NED point p_n to a static obstacle (0 inside). Boxes are axis-aligned and
    cylinders vertical (MuJoCo's world axes are NED's up to signs, so half sizes carry over)."""
    d = np.asarray(p_n, float) - np.asarray(o.position, float)
    if o.type == "sphere":
        return max(float(np.linalg.norm(d)) - o.size[0], 0.0)
    if o.type == "box":
        return box_gap(d, np.asarray(o.size, float))
    radial = max(float(np.hypot(d[0], d[1])) - o.size[0], 0.0)
    axial = max(abs(float(d[2])) - o.size[1], 0.0)
    return float(np.hypot(radial, axial))


def scene_names(vehicle: str) -> frozenset[str]:
    """Every name in a vehicle's compiled scene.xml (bodies, geoms, sites, joints, materials...)."""
    from ..plant.mjutil import compile_model

    model = compile_model(path=str(vehicle_dir(vehicle) / "scene.xml"))
    return frozenset(n.decode() for n in model.names.split(b"\0") if n)


def vehicle_radius(vehicle: str) -> float:
    """Radius (m) of a sphere about the vehicle's body origin enclosing all its geoms."""
    import mujoco

    from ..plant.mjutil import compile_model
    from ..plant.vehicle_files import load_params

    model = compile_model(path=str(vehicle_dir(vehicle) / "scene.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, load_params(vehicle).body)
    origin = data.xpos[body]
    return max(float(np.linalg.norm(data.geom_xpos[g] - origin) + model.geom_rbound[g])
               for g in range(model.ngeom) if model.geom_bodyid[g] == body)


def actuator_names(vehicle: str) -> tuple[str, ...]:
    """A vehicle's actuator names in their documented order (thrusters, then fins)."""
    from ..plant.actuators import load_actuator_file

    path = vehicle_dir(vehicle) / "actuators.toml"
    if not path.is_file():
        return ()
    spec = load_actuator_file(path)
    return tuple(t.name or t.site for t in spec.thruster) + tuple(f.name or f.site for f in spec.fin)
