"""Actuators: thrusters and control fins, their dynamics, forces and faults.

A vehicle's actuators are listed in ``models/<vehicle>/actuators.toml``; where
they sit and which way they point is read from the compiled MJCF, one site per
actuator (one source of truth per number):

* a **thruster** pushes the vehicle along its site's z axis for positive thrust,
  at the site's position, so its moment r x F about the body origin comes from
  the geometry (Fossen 2011, Ch. 12: the columns [e; r x e] of the thrust
  configuration matrix);
* a **fin** turns about its site's z axis (the hinge axis); its chord at zero
  angle lies along the body x axis, and a positive angle is a right-hand turn
  about the hinge axis. Its lift and drag come from the flow over the fin
  relative to the water (current included).

Actuator dynamics are simulated once per physics step, and the resulting body wrench
is held over that step (zero-order hold). The arithmetic is one definition
(:mod:`uwsim.dynamics.actuator_models`, through the per-actuator CasADi Functions of
:mod:`uwsim.plant.actuator_kernel`), run here in Python (:meth:`ActuatorSet.step`: those
Functions evaluated in place, the path without a C compiler) or as their generated C
inside the compiled loop of physics steps (``native/actuators.c``, driven by
:class:`uwsim.plant.native.NativeActuators` on this set's own arrays). For each step of
``dt`` each actuator

1. takes its command, saturated (thrust, rotor speed or angle limits) and with
   its dead band applied (a command inside the band asks for zero);
2. moves toward it with a first-order lag, integrated exactly over dt
   (``x + (1 - exp(-dt / tau)) (target - x)``: the lag's zero-order-hold
   discretisation, exact for a command held over the step);
3. is rate limited (its change over dt is at most ``rate_limit dt``);
4. unless it has failed: a failed actuator is stuck at its fault value from the
   fault's time on.

The wrench is then computed from the new states. Everything is FRD (Fossen),
about the body origin, SI units, radians; the TOML file gives angles in degrees
(``*_deg``) and they are converted once, here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal, Mapping

import mujoco
import numpy as np

from ..dynamics import frames
from ..config import NonNegative, Positive, load_typed, read_toml
from ..errors import ConfigError
from ..dynamics.actuator_models import (FAULT_TIME_TOLERANCE, cross_rows, lag_gain, rotor_speed_for_thrust,
                                        thrust_of_state, wrench_columns)
from ..dynamics.numeric import BufferedFunction
from .actuator_kernel import (FIN_BN, FIN_BX, FIN_PARAMETERS, THRUSTER_B, THRUSTER_PARAMETERS, set_output_function,
                              set_step_function, set_thrust_function)

COMPONENTS = ("X", "Y", "Z", "K", "M", "N")
"""Names of the body wrench components, FRD, about the origin (N, N m)."""


# ------------------------------------------------------------------ the file
def _finite_or_none(value, name):
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"must be a positive number, found {value!r}", field=name)


@dataclass(frozen=True)
class ThrusterSpec:
    """One ``[[thruster]]`` of actuators.toml (units as in the file).

    site: MJCF site (z axis = direction of the force on the vehicle for positive thrust).
    type: "thrust" (command = thrust set-point, N) or "rotor" (command = rotor speed,
        rad/s, with T = rotor_constant omega |omega|).
    time_constant: first-order lag of the thrust (type thrust) or rotor speed (type rotor), s.
    rate_limit: largest rate of change, N/s (thrust) or rad/s^2 (rotor); absent: none.
    thrust_max, thrust_min: forward (> 0) and reverse (< 0) thrust limits, N (asymmetric).
    dead_band: commands of smaller magnitude give no thrust, in command units (N or rad/s).
    rotor_constant: k of T = k omega |omega| (N s^2/rad^2); required for type rotor only.
    name: defaults to the site name.
    """

    site: str
    type: Literal["thrust", "rotor"]
    time_constant: Annotated[float, Positive()]
    thrust_max: Annotated[float, Positive()]
    thrust_min: float
    rate_limit: float | None = None
    dead_band: Annotated[float, NonNegative()] = 0.0
    rotor_constant: float | None = None
    name: str | None = None

    def __post_init__(self):
        if not self.thrust_min < 0:
            raise ConfigError(f"must be < 0 (reverse thrust limit, N), found {self.thrust_min!r}",
                              field="thrust_min")
        _finite_or_none(self.rate_limit, "rate_limit")
        _finite_or_none(self.rotor_constant, "rotor_constant")
        if self.type == "rotor" and self.rotor_constant is None:
            raise ConfigError("a thruster of type 'rotor' needs rotor_constant (T = k w|w|)",
                              field="rotor_constant")
        if self.type == "thrust" and self.rotor_constant is not None:
            raise ConfigError("rotor_constant applies to type 'rotor' only; this thruster is "
                              "commanded in thrust", field="rotor_constant")


@dataclass(frozen=True)
class FinSpec:
    """One ``[[fin]]`` of actuators.toml (units as in the file).

    site: MJCF site at the fin's centre of pressure; its z axis is the hinge axis, which
        must be normal to the body x axis (the chord at zero angle).
    area: planform area A, m^2. lift_coefficient: C_L, lift slope per rad (C_L(alpha) =
        C_L alpha); drag_coefficient: C_D, per rad^2 (C_D(alpha) = C_D alpha^2).
    stall_angle_deg: lift is held at its value at this angle of attack beyond it.
    angle_limit_deg: mechanical limit of the fin angle (symmetric). rate_limit_deg_s:
        largest servo speed. time_constant: first-order servo lag, s.
    geom: optional visual geom turned with the fin angle (appearance only).
    """

    site: str
    area: Annotated[float, Positive()]
    lift_coefficient: Annotated[float, Positive()]
    drag_coefficient: Annotated[float, NonNegative()]
    stall_angle_deg: Annotated[float, Positive()]
    angle_limit_deg: Annotated[float, Positive()]
    time_constant: Annotated[float, Positive()]
    rate_limit_deg_s: float | None = None
    geom: str | None = None
    name: str | None = None

    def __post_init__(self):
        _finite_or_none(self.rate_limit_deg_s, "rate_limit_deg_s")
        if not self.stall_angle_deg < 90.0:
            raise ConfigError(f"must be below 90 deg, found {self.stall_angle_deg!r}", field="stall_angle_deg")
        if not self.angle_limit_deg <= 90.0:
            raise ConfigError(f"must be at most 90 deg, found {self.angle_limit_deg!r}", field="angle_limit_deg")


@dataclass(frozen=True)
class AllocationSpec:
    """``[allocation]`` of actuators.toml: how a desired wrench is shared out.

    weights: per wrench component (X, Y, Z, K, M, N) in the allocation error; 0 marks a
        component the allocator does not try to meet (e.g. the LAUV's sway and heave).
    effort: weight of the squared actuator forces (N^-2) against the weighted error.
    min_fin_speed: below this surge speed through the water (m/s) the fins get no share.
    """

    weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    effort: Annotated[float, NonNegative()] = 1e-8
    min_fin_speed: Annotated[float, Positive()] = 0.2

    def __post_init__(self):
        if len(self.weights) != 6 or any(not (math.isfinite(w) and w >= 0) for w in self.weights):
            raise ConfigError(f"expected 6 numbers >= 0 (X, Y, Z, K, M, N), found {list(self.weights)}",
                              field="weights")
        if not any(w > 0 for w in self.weights):
            raise ConfigError("at least one weight must be > 0", field="weights")


@dataclass(frozen=True)
class ActuatorFile:
    """The whole of actuators.toml. Actuator order: thrusters, then fins, each in file order."""

    thruster: tuple[ThrusterSpec, ...] = ()
    fin: tuple[FinSpec, ...] = ()
    allocation: AllocationSpec = field(default_factory=AllocationSpec)


def load_actuator_file(path: Path) -> ActuatorFile:
    """Read and check an actuators.toml (ConfigError naming the file and field)."""
    return load_typed(ActuatorFile, read_toml(path), file=str(path))


# ------------------------------------------------------------------ runtime
@dataclass(frozen=True)
class Thruster:
    """A thruster placed on the vehicle (FRD, about the body origin, SI)."""

    name: str
    site: str
    type: str
    r_b: np.ndarray
    e_b: np.ndarray
    time_constant: float
    rate_limit: float  # inf when none; N/s or rad/s^2
    thrust_min: float
    thrust_max: float
    dead_band: float
    rotor_constant: float | None

    @property
    def command_min(self) -> float:
        """Most negative useful command (N, or rad/s for a rotor)."""
        if self.type == "rotor":
            return -math.sqrt(-self.thrust_min / self.rotor_constant)
        return self.thrust_min

    @property
    def command_max(self) -> float:
        """Largest useful command (N, or rad/s for a rotor)."""
        if self.type == "rotor":
            return math.sqrt(self.thrust_max / self.rotor_constant)
        return self.thrust_max

    def thrust_of(self, state: float) -> float:
        """Thrust (N) produced at a state (thrust, or rotor speed)."""
        return float(thrust_of_state(state, float(self.type == "thrust"), self.rotor_constant or 0.0,
                                     self.thrust_min, self.thrust_max))

    def command_for_thrust(self, thrust: float) -> float:
        """The command (N or rad/s) whose steady state gives ``thrust`` (N)."""
        if self.type == "rotor":
            return float(rotor_speed_for_thrust(thrust, self.rotor_constant))
        return float(thrust)


@dataclass(frozen=True)
class Fin:
    """A control fin placed on the vehicle (FRD, about the body origin, SI, rad)."""

    name: str
    site: str
    r_b: np.ndarray
    hinge_b: np.ndarray
    chord_b: np.ndarray
    area: float
    lift_coefficient: float
    drag_coefficient: float
    stall_angle: float
    angle_limit: float
    rate_limit: float  # rad/s, inf when none
    time_constant: float
    lift_constant: float  # 0.5 rho A C_L
    drag_constant: float  # 0.5 rho A C_D
    geom_id: int = -1

    @property
    def lift_direction_b(self) -> np.ndarray:
        """Direction of the lift of a positive angle in forward flow: hinge x chord."""
        return frames.cross3(self.hinge_b, self.chord_b)


@dataclass(frozen=True)
class Fault:
    """An actuator stuck at ``value`` (its command units: N, rad/s or rad) from ``time`` (s) on."""

    value: float
    time: float


@dataclass(frozen=True)
class ActuatorState:
    """A snapshot of the actuators (arrays in :attr:`ActuatorSet.names` order unless named).

    commands: last commands (N, rad/s for rotors, rad for fins); outputs: actual states in
    the same units; thrust: per thruster (N); fin_angles: per fin (rad); fin_alpha: angle
    of attack per fin in the last step (rad); wrench_b: actuator wrench held over the last
    physics step (FRD, about the origin); failed: names stuck by a fault now.
    """

    time: float
    names: tuple[str, ...]
    commands: np.ndarray
    outputs: np.ndarray
    thrust: np.ndarray
    fin_angles: np.ndarray
    fin_alpha: np.ndarray
    wrench_b: np.ndarray
    failed: tuple[str, ...]


class ActuatorSet:
    """A vehicle's thrusters and fins with their states, commands and faults.

    Order (:attr:`names`): thrusters, then fins, each in the order of actuators.toml.
    Commands: thrust (N) for a thruster of type "thrust", rotor speed (rad/s) for type
    "rotor", angle (rad) for a fin. Build it with :meth:`from_model`.
    """

    def __init__(self, thrusters: tuple[Thruster, ...], fins: tuple[Fin, ...],
                 allocation: AllocationSpec, rho: float, source: str = "(built in code)"):
        self.thrusters = tuple(thrusters)
        self.fins = tuple(fins)
        self.allocation = allocation
        self.rho = float(rho)
        self.source = source
        self.names: tuple[str, ...] = tuple(a.name for a in self.thrusters + self.fins)
        if len(set(self.names)) != len(self.names):
            raise ConfigError(f"actuator names must be unique, found {list(self.names)}", file=source)
        self._index = {name: i for i, name in enumerate(self.names)}
        nt = len(self.thrusters)
        self.n_thrusters = nt
        self.n_fins = len(self.fins)
        th, fi = self.thrusters, self.fins
        self._t_tau = np.array([t.time_constant for t in th])
        self._t_rate = np.array([t.rate_limit for t in th])
        self._f_tau = np.array([f.time_constant for f in fi])
        self._f_rate = np.array([f.rate_limit for f in fi])
        self.B_thrusters = wrench_columns(np.array([t.r_b for t in th]), np.array([t.e_b for t in th]))
        """6 x n_thrusters: wrench of 1 N of thrust of each thruster (FRD, about the origin)."""
        r_f, h_f, c_f = (np.array([getattr(f, k) for f in fi]).reshape(-1, 3) for k in ("r_b", "hinge_b", "chord_b"))
        self.B_fin_chord = wrench_columns(r_f, c_f)
        """6 x n_fins: wrench of a unit force along each fin's chord at its centre (FRD, about the origin)."""
        self.B_fin_normal = wrench_columns(r_f, cross_rows(h_f, c_f))
        """6 x n_fins: the same along n = hinge x chord. Transposed, the two give each fin's velocity
        in its flow plane: v_x = B_fin_chord^T nu_r, v_n = B_fin_normal^T nu_r."""
        # the coefficients of each actuator, one row each (uwsim.plant.actuator_kernel): the
        # compiled step (uwsim.plant.native) and the Python step read these same arrays
        self._t_theta = np.zeros((nt, len(THRUSTER_PARAMETERS)))
        self._f_theta = np.zeros((self.n_fins, len(FIN_PARAMETERS)))
        t_col = {name: self._t_theta[:, i] for i, name in enumerate(THRUSTER_PARAMETERS)}
        f_col = {name: self._f_theta[:, i] for i, name in enumerate(FIN_PARAMETERS)}
        for name, values in (("command_min", [t.command_min for t in th]), ("command_max", [t.command_max for t in th]),
                             ("dead_band", [t.dead_band for t in th]), ("linear", [t.type == "thrust" for t in th]),
                             ("rotor_constant", [t.rotor_constant or 0.0 for t in th]),
                             ("thrust_min", [t.thrust_min for t in th]), ("thrust_max", [t.thrust_max for t in th])):
            t_col[name][:] = values
        self._t_theta[:, THRUSTER_B] = self.B_thrusters.T
        for name, values in (("angle_limit", [f.angle_limit for f in fi]),
                             ("lift_constant", [f.lift_constant for f in fi]),
                             ("drag_constant", [f.drag_constant for f in fi]),
                             ("stall_angle", [f.stall_angle for f in fi])):
            f_col[name][:] = values
        self._f_theta[:, FIN_BX] = self.B_fin_chord.T
        self._f_theta[:, FIN_BN] = self.B_fin_normal.T
        # per-step constants and faults: views into those rows (written in place)
        self._t_gain, self._t_step = t_col["gain"], t_col["max_step"]
        self._f_gain, self._f_step = f_col["gain"], f_col["max_step"]
        self._fault_times = (t_col["fault_time"], f_col["fault_time"])
        self._fault_values = (t_col["fault_value"], f_col["fault_value"])
        for column in self._fault_times:
            column[:] = math.inf  # never
        self._faults: dict[int, Fault] = {}
        # the states and commands live in these arrays for the set's life (written in place):
        # the compiled step reads and writes them too
        self._cmd = np.zeros(self.n)
        self._x = np.zeros(nt)
        self._delta = np.zeros(self.n_fins)
        self._alpha = np.zeros(self.n_fins)
        self._wrench = np.zeros(6)
        self._step_fn = BufferedFunction(set_step_function(nt, self.n_fins), bind={
            0: self._cmd, 1: self._x, 2: self._delta, 5: self._t_theta.reshape(-1), 6: self._f_theta.reshape(-1)})
        self._output_fn = BufferedFunction(set_output_function(nt, self.n_fins), bind={
            3: self._t_theta.reshape(-1), 4: self._f_theta.reshape(-1)})
        self._thrust_fn = BufferedFunction(set_thrust_function(nt), bind={  # at the states now
            0: self._x, 1: self._t_theta.reshape(-1)})
        self._lag_dt: float | None = None
        self.reset()

    def copy_specification(self) -> "ActuatorSet":
        """A new set of the same actuators (specifications shared) with fresh states and no faults."""
        return ActuatorSet(self.thrusters, self.fins, self.allocation, self.rho, self.source)

    # ------------------------------------------------------------ building
    @classmethod
    def from_model(cls, model: mujoco.MjModel, body: str, file: Path, rho: float) -> "ActuatorSet":
        """The actuators of ``file`` (actuators.toml) placed at their sites in a compiled model.

        Sites must belong to ``body`` (the vehicle); fin hinge axes must be normal to the
        body x axis. ``rho`` (kg/m^3) is the water density of the vehicle's parameters.
        """
        spec = load_actuator_file(file)
        source = str(file)
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            raise ConfigError(f"vehicle body '{body}' not in the MuJoCo model", file=source)

        def site_frame(name: str, where: str):
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
            if sid < 0:
                raise ConfigError(f"site '{name}' not found in the MJCF", file=source, field=where)
            if model.site_bodyid[sid] != bid:
                raise ConfigError(f"site '{name}' is not on the vehicle body '{body}'", file=source, field=where)
            r_b = frames.vector_frd_from_flu(model.site_pos[sid])
            z_b = frames.vector_frd_from_flu(frames.rotation_from_quat(model.site_quat[sid])[:, 2])
            return r_b, z_b / np.linalg.norm(z_b)

        thrusters = []
        for i, t in enumerate(spec.thruster):
            r_b, e_b = site_frame(t.site, f"thruster[{i}].site")
            thrusters.append(Thruster(
                name=t.name or t.site, site=t.site, type=t.type, r_b=r_b, e_b=e_b,
                time_constant=t.time_constant, rate_limit=math.inf if t.rate_limit is None else t.rate_limit,
                thrust_min=t.thrust_min, thrust_max=t.thrust_max, dead_band=t.dead_band,
                rotor_constant=t.rotor_constant))
        fins = []
        x_b = np.array([1.0, 0.0, 0.0])
        for i, f in enumerate(spec.fin):
            r_b, h_b = site_frame(f.site, f"fin[{i}].site")
            if abs(h_b @ x_b) > 1e-6:
                raise ConfigError(f"hinge axis (site z axis) {np.round(h_b, 6).tolist()} must be normal to "
                                  "the body x axis (the chord at zero angle)", file=source, field=f"fin[{i}].site")
            geom_id = -1
            if f.geom is not None:
                geom_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f.geom)
                if geom_id < 0:
                    raise ConfigError(f"geom '{f.geom}' not found in the MJCF", file=source, field=f"fin[{i}].geom")
            rate = math.inf if f.rate_limit_deg_s is None else math.radians(f.rate_limit_deg_s)
            fins.append(Fin(
                name=f.name or f.site, site=f.site, r_b=r_b, hinge_b=h_b, chord_b=x_b.copy(), area=f.area,
                lift_coefficient=f.lift_coefficient, drag_coefficient=f.drag_coefficient,
                stall_angle=math.radians(f.stall_angle_deg), angle_limit=math.radians(f.angle_limit_deg),
                rate_limit=rate, time_constant=f.time_constant,
                lift_constant=0.5 * rho * f.area * f.lift_coefficient,
                drag_constant=0.5 * rho * f.area * f.drag_coefficient, geom_id=geom_id))
        return cls(tuple(thrusters), tuple(fins), spec.allocation, rho, source)

    # ------------------------------------------------------------ state
    @property
    def n(self) -> int:
        """Number of actuators (thrusters + fins)."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of an actuator in :attr:`names` (ConfigError naming the choices)."""
        try:
            return self._index[name]
        except (KeyError, TypeError):
            raise ConfigError(f"unknown actuator {name!r}; expected one of {list(self.names)}",
                              field="actuator") from None

    def reset(self) -> None:
        """All commands and states to zero (faults are kept: they are scheduled by time)."""
        for state in (self._cmd, self._x, self._delta, self._alpha, self._wrench):
            state.fill(0.0)
        self._time = 0.0

    def set_commands(self, values) -> None:
        """Set commands: an array of :attr:`n` in :attr:`names` order, or a dict by name (others kept).

        Units: N (thrust type), rad/s (rotor type), rad (fins). Values beyond an
        actuator's limits are accepted and saturated by its model.
        """
        if isinstance(values, Mapping):
            new = self._cmd.copy()
            for name, value in values.items():
                i = self.index(name)
                try:
                    v = float(value)
                except (TypeError, ValueError) as exc:
                    raise ConfigError(f"expected a number, found {value!r}", field=f"commands.{name}") from exc
                if not math.isfinite(v):
                    raise ConfigError(f"non-finite command {v!r}", field=f"commands.{name}")
                new[i] = v
        else:
            try:
                new = np.array(values, dtype=float).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"expected {self.n} numbers in the order {list(self.names)}, found {values!r}",
                                  field="commands") from exc
            if new.shape != (self.n,):
                raise ConfigError(f"expected {self.n} numbers in the order {list(self.names)}, found {new.shape[0]}",
                                  field="commands")
            if not np.all(np.isfinite(new)):
                raise ConfigError(f"non-finite command in {new.tolist()}", field="commands")
        self._cmd[:] = new

    @property
    def commands(self) -> np.ndarray:
        """The commands now held (copy), in :attr:`names` order."""
        return self._cmd.copy()

    @property
    def outputs(self) -> np.ndarray:
        """Actual actuator states in command units: thrust or rotor speed, then fin angles."""
        return np.concatenate([self._x, self._delta])

    @property
    def thrust(self) -> np.ndarray:
        """Actual thrust of each thruster (N)."""
        self._thrust_fn.evaluate()
        return self._thrust_fn.outputs[0].copy()

    @property
    def fin_angles(self) -> np.ndarray:
        """Actual angle of each fin (rad)."""
        return self._delta.copy()

    @property
    def wrench_b(self) -> np.ndarray:
        """Actuator wrench (FRD, about the origin) held over the last physics step."""
        return self._wrench.copy()

    # ------------------------------------------------------------ faults
    def set_fault(self, name: str, value: float = 0.0, time: float = 0.0) -> None:
        """From ``time`` (s) on, actuator ``name`` is stuck at ``value`` (N, rad/s or rad)."""
        i = self.index(name)
        value, time = float(value), float(time)
        if not (math.isfinite(value) and math.isfinite(time) and time >= 0):
            raise ConfigError(f"fault value and time must be finite and time >= 0, found {value!r}, {time!r}",
                              field=f"fault.{name}")
        if i < len(self.thrusters):
            lo, hi = self.thrusters[i].command_min, self.thrusters[i].command_max
        else:
            hi = self.fins[i - len(self.thrusters)].angle_limit
            lo = -hi
        if not lo <= value <= hi:
            raise ConfigError(f"a stuck value of {value!r} is outside the actuator's range [{lo:.4g}, {hi:.4g}]",
                              field=f"fault.{name}")
        self._faults[i] = Fault(value, time)
        kind, row = self._slot(i)
        self._fault_times[kind][row], self._fault_values[kind][row] = time, value

    def clear_faults(self, name: str | None = None) -> None:
        """Repair one actuator (by name) or all."""
        if name is None:
            self._faults.clear()
            for column in self._fault_times:
                column[:] = math.inf
        else:
            i = self.index(name)
            self._faults.pop(i, None)
            kind, row = self._slot(i)
            self._fault_times[kind][row] = math.inf

    def _slot(self, i: int) -> tuple[int, int]:
        """(0, thruster row) or (1, fin row) of actuator i in the packed coefficients."""
        return (0, i) if i < self.n_thrusters else (1, i - self.n_thrusters)

    @property
    def faults(self) -> dict[str, Fault]:
        """Scheduled faults by actuator name."""
        return {self.names[i]: f for i, f in self._faults.items()}

    def stuck_at(self, t: float) -> dict[int, float]:
        """Actuators failed at time t: {index: stuck value (command units)}."""
        return {i: f.value for i, f in self._faults.items() if t + FAULT_TIME_TOLERANCE >= f.time}

    def failed_names(self, t: float) -> tuple[str, ...]:
        """Names of the actuators failed at time t, in :attr:`names` order."""
        stuck = self.stuck_at(t)
        return tuple(self.names[i] for i in sorted(stuck))

    # ------------------------------------------------------------ stepping
    def prepare_step(self, dt: float) -> None:
        """Set the per-step constants for steps of dt (s), when dt changed: the lag gains
        1 - exp(-dt / tau) (the lag's zero-order-hold discretisation) and the largest changes
        rate_limit dt, of thrusters and fins."""
        if self._lag_dt == dt:
            return
        self._t_gain[:] = lag_gain(dt, self._t_tau)
        self._f_gain[:] = lag_gain(dt, self._f_tau)
        self._t_step[:] = self._t_rate * dt
        self._f_step[:] = self._f_rate * dt
        self._lag_dt = dt

    def step(self, dt: float, t: float, nu_r_b: np.ndarray) -> np.ndarray:
        """Advance the actuators over [t, t + dt] and return the wrench to hold over that step.

        The states move toward the commands (saturation and dead band, exact first-order
        lag, rate limit; failed actuators stuck); the wrench is computed from the new
        states and the body velocity relative to the water ``nu_r_b`` at t.
        """
        self.prepare_step(dt)
        fn = self._step_fn
        fn.inputs[3][0] = t
        fn.inputs[4][:] = nu_r_b
        fn.evaluate()
        self._x[:], self._delta[:], self._alpha[:], self._wrench[:] = fn.outputs
        self._time = t + dt
        return self._wrench

    def outputs_at(self, x: np.ndarray, delta: np.ndarray, nu_r_b: np.ndarray):
        """(thrust (N), angles of attack (rad), wrench (FRD, about the origin)) of the actuators at
        thruster states x (thrust or rotor speed) and fin angles delta, at relative velocity nu_r_b."""
        fn = self._output_fn
        for buffer, value in zip(fn.inputs, (x, delta, nu_r_b)):
            buffer[:] = value
        fn.evaluate()
        return tuple(o.copy() for o in fn.outputs)

    def wrench(self, nu_r_b: np.ndarray) -> np.ndarray:
        """Body wrench (FRD, about the origin) of the present states at relative velocity nu_r_b."""
        return self.outputs_at(self._x, self._delta, nu_r_b)[2]

    def record_parts(self) -> tuple:
        """The commands, actual outputs, fin angles (rad) and thrusts (N) now, in that order: a run
        record's actuator numbers (:meth:`uwsim.app.recording.RecordLayout.pack` joins them). The
        arrays are the live ones: read them before the next step."""
        self._thrust_fn.evaluate()
        return self._cmd, self._x, self._delta, self._delta, self._thrust_fn.outputs[0]

    def state(self, t: float | None = None) -> ActuatorState:
        """A snapshot of commands, actual outputs, thrusts, fin angles and the applied wrench."""
        t = self._time if t is None else t
        return ActuatorState(time=t, names=self.names, commands=self._cmd.copy(), outputs=self.outputs,
                             thrust=self.thrust, fin_angles=self._delta.copy(), fin_alpha=self._alpha.copy(),
                             wrench_b=self._wrench.copy(), failed=self.failed_names(t))


def load_actuators(vehicle_folder: Path, model: mujoco.MjModel, body: str, rho: float) -> ActuatorSet:
    """The ActuatorSet of a vehicle folder's actuators.toml, or an empty one when there is none."""
    path = Path(vehicle_folder) / "actuators.toml"
    if not path.is_file():
        return ActuatorSet((), (), AllocationSpec(), rho, source=str(path))
    return ActuatorSet.from_model(model, body, path, rho)


def actuator_set_for(vehicle: str, body: str | None = None, rho: float | None = None) -> ActuatorSet:
    """The ActuatorSet of a shipped vehicle, placed from its own ``scene.xml`` (for code that
    must not touch MuJoCo itself, e.g. a controller building its actuator model in reset).

    ``body`` and ``rho`` default to the vehicle's parameters (``uwsim.load_params``).
    """
    from ..catalog import vehicle_dir
    from .mjutil import compile_model

    folder = vehicle_dir(vehicle)
    if body is None or rho is None:
        from .vehicle_files import load_params

        params = load_params(vehicle)
        body = params.body if body is None else body
        rho = params.rho if rho is None else rho
    model = compile_model(path=str(folder / "scene.xml"))
    return load_actuators(folder, model, body, float(rho))
