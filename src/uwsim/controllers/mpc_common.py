"""Pieces shared by the MPC controllers: settings blocks, references, fallback, BLAS threads,
solver output captured or not.

Nothing here imports MuJoCo.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np

from ..dynamics import frames
from ..config import NonNegative, Positive, Vec
from ..errors import ConfigError
from ..solver_output import Capture, captured
from ..dynamics.prediction import STATE_NAMES, ActuatorInput, BodyWrenchInput, unwrap_reference
from .base import Command, ControlContext, Target

StateName = Literal["x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]


# ------------------------------------------------------------ BLAS threads
_THREADPOOLS = None


class _OneBlasThread:
    """Re-entrant context: the BLAS libraries (threadpoolctl's controllers, found once) on one
    thread inside, their thread counts restored on exit of the outermost level (an inner level
    costs nothing). What ``ThreadpoolController.limit`` does, without its per-entry checks and
    library queries (measured: 4 against 11 us)."""

    def __init__(self, libraries):
        self._libraries = libraries
        self._saved = []  # the counts to restore, one list per entered level

    def __enter__(self):
        if self._saved:  # inside another level: the libraries are on one thread already
            self._saved.append(None)
            return self
        self._saved.append([lib.get_num_threads() for lib in self._libraries])
        for lib in self._libraries:
            lib.set_num_threads(1)
        return self

    def __exit__(self, *exc):
        saved = self._saved.pop()
        for lib, threads in zip(self._libraries, saved or ()):
            if threads is not None:
                lib.set_num_threads(threads)
        return False


def blas_single_thread():
    """A context in which BLAS/LAPACK run on one thread (threadpoolctl), else a no-op.

    Small dense matrices (12 x 12, 19 x 19) are 10-200x slower with a threaded
    OpenBLAS on a loaded machine (measured: expm of a 19 x 19 took 8 ms threaded,
    45 us single-threaded, on 2 busy cores). Entering the context costs ~4 us.
    """
    global _THREADPOOLS
    if _THREADPOOLS is None:
        try:
            from threadpoolctl import ThreadpoolController

            _THREADPOOLS = _OneBlasThread(ThreadpoolController().select(user_api="blas").lib_controllers)
        except ImportError:  # optional dependency (pyproject group "mpc")
            _THREADPOOLS = False
    if _THREADPOOLS is False:
        return contextlib.nullcontext()
    return _THREADPOOLS


# ------------------------------------------------------------ solver output
def captured_if(prints: bool):
    """:func:`uwsim.solver_output.captured` around a solve that may print, else a no-op giving
    an empty :class:`~uwsim.solver_output.Capture` (the descriptor swaps cost ~50 us a step)."""
    return captured() if prints else contextlib.nullcontext(Capture())


# ------------------------------------------------------------ settings
@dataclass(frozen=True)
class SoftBound:
    """A soft bound on one state (SI units; angles in degrees, ``_deg``), with slack penalised."""

    state: StateName
    min: float | None = None
    max: float | None = None

    def __post_init__(self):
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ConfigError(f"min {self.min} > max {self.max}", field=f"soft_bounds.{self.state}")

    def bounds_si(self) -> tuple[int, float, float]:
        """(state index, lower, upper) in SI units (radians for angles)."""
        i = STATE_NAMES.index(self.state)
        scale = math.pi / 180.0 if i in (3, 4, 5, 9, 10, 11) else 1.0
        lo = -math.inf if self.min is None else self.min * scale
        hi = math.inf if self.max is None else self.max * scale
        return i, lo, hi


@dataclass(frozen=True)
class Setpoint:
    """A fixed reference: pose (NED m, ZYX Euler degrees) and body velocity (FRD, m/s, deg/s)."""

    position: Annotated[tuple, Vec(3)] = (0.0, 0.0, 0.0)
    euler_deg: Annotated[tuple, Vec(3)] = (0.0, 0.0, 0.0)
    nu: Annotated[tuple, Vec(6)] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def state(self) -> np.ndarray:
        nu = np.array(self.nu, float)
        nu[3:] = np.radians(nu[3:])
        return np.concatenate([np.array(self.position, float), np.radians(self.euler_deg), nu])


@dataclass(frozen=True)
class EstimatorSettings:
    """Disturbance estimation from the measured motion (parameter EKF on the one-step prediction).

    mode: "none"; "current" estimates the water velocity v_c_n (NED, 3); "wrench"
    a constant body-wrench disturbance d_b (6).
    process_std: random-walk standard deviation per control step (m/s or N, N m).
    measurement_std: of the measured body velocity (m/s, rad/s).
    initial_std: prior standard deviation of the estimate.
    """

    mode: Literal["none", "current", "wrench"] = "none"
    process_std: Annotated[float, Positive()] = 0.01
    measurement_std: Annotated[float, Positive()] = 0.001
    initial_std: Annotated[float, Positive()] = 0.5
    max_current: Annotated[float, Positive()] = 3.0


@dataclass(frozen=True)
class FallbackSettings:
    """What happens when a solve fails or runs over ``max_solve_time`` (s, 0: no limit).

    The shifted previous plan is played for at most ``max_shift`` steps (status
    "fallback_shift"), then the safe controller runs (status "fallback_safe") until a
    solve succeeds again. ``controller`` names its settings file (a PID type, e.g.
    "odin_pid"); empty: the one shipped PID file that declares the vehicle
    (:func:`uwsim.controllers.pid.safe_controller_for`).
    """

    max_solve_time: Annotated[float, NonNegative()] = 0.0
    max_shift: Annotated[int, NonNegative()] = 10
    controller: str = ""


def check_mpc_vectors(settings) -> None:
    """The vectors of an MPC's settings that need no vehicle (ConfigError naming the field):
    12 state weights, weights >= 0, input bounds ordered where both are given, rates > 0.
    Their lengths per input are checked against the vehicle with the scenario."""
    if len(settings.q_diag) != len(STATE_NAMES):
        raise ConfigError(f"expected {len(STATE_NAMES)} state weights ({', '.join(STATE_NAMES)}), "
                          f"found {len(settings.q_diag)}", field="q_diag")
    for name in ("q_diag", "r_diag", "rd_diag"):
        values = getattr(settings, name)
        if any(w < 0 for w in values):
            raise ConfigError(f"weights must be >= 0, found {list(values)}", field=name)
    lo, hi = settings.input_min, settings.input_max
    if lo and hi:
        if len(lo) != len(hi):
            raise ConfigError(f"input_min has {len(lo)} entries and input_max {len(hi)}; expected one each "
                              f"per input", field="input_max")
        bad = [i for i, (a, b) in enumerate(zip(lo, hi)) if a > b]
        if bad:
            raise ConfigError(f"input_min[{bad[0]}] = {lo[bad[0]]} exceeds input_max[{bad[0]}] = {hi[bad[0]]}",
                              field="input_min")
    if any(not r > 0 for r in settings.input_rate_max):
        raise ConfigError(f"rate limits must be > 0 (per second), found {list(settings.input_rate_max)}",
                          field="input_rate_max")


InputKind = Literal["wrench", "actuators"]
"""What an MPC's inputs are: the body wrench (6, N and N m), or the vehicle's real actuators
(:class:`uwsim.dynamics.prediction.ActuatorInput`: thrusts in N, then fin angles in rad, in the order
of its actuators.toml), so that the MPC does the allocation itself."""

ActuatorDynamics = Literal["states", "none"]
"""How an MPC on a vehicle's actuators treats their first-order lags (servo and rotor time
constants of its actuators.toml): "states" puts each lagged actuator's output into the model
state (:class:`uwsim.dynamics.prediction.PredictionModel` ``input_lag``), the inputs being its commands;
"none" takes the inputs as applied at once."""


@dataclass(frozen=True)
class MPCSettings:
    """The settings both MPCs take (:class:`uwsim.controllers.linear_mpc.LinearMPCSettings`,
    :class:`uwsim.controllers.nmpc.NMPCSettings` add their own).

    Units: SI, angles in radians inside the weights (``q_diag`` weighs the state error
    [x, y, z, phi, theta, psi, u, v, w, p, q, r]); input vectors have one entry per input
    of the input map (6 for a body wrench [X, Y, Z, K, M, N] in N and N m).
    ``input_rate_max`` is per second (empty: none); ``rd_diag`` weighs the change of each
    input per step. ``inputs``: "wrench" (the body wrench) or "actuators" (the vehicle's
    thrusters and fins with their own bounds; ``input_min`` / ``input_max`` /
    ``input_rate_max`` may tighten them); empty bounds for wrench inputs: +-20 each.
    ``actuator_dynamics`` (actuator inputs only): "states" models the actuators'
    first-order lags as states, "none" takes the inputs as applied at once.
    ``terminal = "dare"`` takes the DARE of the linearization at the reference.
    """

    horizon: Annotated[int, Positive()] = 20
    q_diag: tuple[float, ...] = (1.0,) * 12
    r_diag: tuple[float, ...] = (1e-3,) * 6
    rd_diag: tuple[float, ...] = ()
    inputs: InputKind = "wrench"
    actuator_dynamics: ActuatorDynamics = "states"
    input_min: tuple[float, ...] = ()
    input_max: tuple[float, ...] = ()
    input_rate_max: tuple[float, ...] = ()
    soft_bounds: tuple[SoftBound, ...] = (SoftBound("theta", -60.0, 60.0),)
    slack_weight: Annotated[float, Positive()] = 1e4
    slack_weight_l1: Annotated[float, Positive()] = 1e3
    terminal: Literal["dare", "stage"] = "dare"
    setpoint: Setpoint = Setpoint()
    follow_targets: bool = False
    reference_kind: Literal["pose", "course"] = "pose"
    cruise_speed: float = 0.0
    steady_input_target: bool = True
    estimator: EstimatorSettings = EstimatorSettings()
    fallback: FallbackSettings = FallbackSettings()

    def __post_init__(self):
        check_mpc_vectors(self)


# ------------------------------------------------------------ references
class ReferenceSource:
    """The reference state: a fixed set-point, or the scenario's targets one after another.

    With targets, ``kind`` decides what is tracked: "pose" (ODIN: the target's
    position and heading, at rest) or "course" (LAUV: the line-of-sight heading to
    the target, its depth, and a cruise speed).
    """

    def __init__(self, setpoint: np.ndarray, *, follow_targets: bool, kind: str = "pose",
                 cruise_speed: float = 0.0):
        self.setpoint = np.asarray(setpoint, float)
        self.follow_targets = follow_targets
        self.kind = kind
        self.cruise_speed = cruise_speed
        self.targets: list[Target] = []
        self.index = 0

    def reset(self, context: ControlContext):
        self.targets = list(context.targets) if self.follow_targets else []
        self.index = 0

    @property
    def goal(self) -> Target | None:
        if not self.targets:
            return None
        return self.targets[min(self.index, len(self.targets) - 1)]

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """The reference state for measured state x (angles unwrapped near x's)."""
        if not self.targets:
            return unwrap_reference(self.setpoint, x)
        goal = self.goal
        d = goal.position_n - x[:3]
        if np.linalg.norm(d) <= goal.tolerance and self.index < len(self.targets) - 1:
            self.index += 1
            goal = self.goal
            d = goal.position_n - x[:3]
        ref = self.setpoint.copy()
        if self.kind == "pose":
            ref[:3] = goal.position_n
            ref[5] = goal.heading if goal.heading is not None else x[5]
            ref[6:] = 0.0
        else:  # course: line of sight in the horizontal plane, depth of the target
            ref[:2] = x[:2]
            ref[2] = goal.position_n[2]
            ref[5] = math.atan2(d[1], d[0]) if np.linalg.norm(d[:2]) > 1e-6 else x[5]
            ref[6] = self.cruise_speed
        return unwrap_reference(ref, x)


def wrap_error(e: np.ndarray) -> np.ndarray:
    """A state difference with its angles wrapped."""
    e = np.array(e, float)
    e[3:6] = frames.wrap_angle(e[3:6])
    return e


# ------------------------------------------------------------ inputs
DEFAULT_INPUT_BOUND = 20.0
"""|u| bound of each input when ``input_min`` / ``input_max`` are left empty (wrench inputs)."""


def _entries(values, n, what):
    if len(values) != n:
        raise ConfigError(f"expected {n} entries (one per input), found {len(values)}", field=what)
    return np.asarray(values, float)


def actuator_input_map(params, actuators=None):
    """The ActuatorInput of the vehicle named by ``params``: from ``actuators`` (the plant's
    ActuatorSet, whose specifications it copies, never its state), or else, with no actuators
    given (a controller used outside a run), from the vehicle's files: its actuators.toml placed
    on its scene.xml, which compiles the scene (:func:`uwsim.plant.actuators.actuator_set_for`)."""
    if actuators is not None:
        return ActuatorInput(actuators.copy_specification())
    from ..plant.actuators import actuator_set_for  # loads MuJoCo: only without the plant's actuators

    return ActuatorInput(actuator_set_for(params.folder or params.name, params.body, params.rho))


def input_setup(settings, params, input_map=None, actuators=None):
    """(input map, u_min, u_max, rate_max or None) for an MPC's settings.

    ``input_map`` given: used as it is; else ``settings.inputs`` picks the body wrench or
    the vehicle's actuators (``actuators``: the plant's ActuatorSet, see
    :func:`actuator_input_map`). For actuators the bounds are the actuators' own (thrust limits,
    fin angles within min(angle_limit, stall_angle), fin rate limits; rotors have none on
    thrust), and ``input_min`` / ``input_max`` / ``input_rate_max``, where given (one entry
    per actuator), can only tighten them. For other maps they are the bounds, one entry per
    input (empty: +-20, no rate limit).
    """
    if input_map is None:
        input_map = (actuator_input_map(params, actuators) if settings.inputs == "actuators"
                     else BodyWrenchInput())
    n = input_map.n_u
    if isinstance(input_map, ActuatorInput):
        u_min, u_max, rate = input_map.u_min.copy(), input_map.u_max.copy(), input_map.rate_max.copy()
        if len(settings.input_min):
            u_min = np.maximum(u_min, _entries(settings.input_min, n, "input_min"))
        if len(settings.input_max):
            u_max = np.minimum(u_max, _entries(settings.input_max, n, "input_max"))
        if len(settings.input_rate_max):
            rate = np.minimum(rate, _entries(settings.input_rate_max, n, "input_rate_max"))
        if not np.any(np.isfinite(rate)):
            rate = None
    else:
        u_min = (_entries(settings.input_min, n, "input_min") if len(settings.input_min)
                 else np.full(n, -DEFAULT_INPUT_BOUND))
        u_max = (_entries(settings.input_max, n, "input_max") if len(settings.input_max)
                 else np.full(n, DEFAULT_INPUT_BOUND))
        rate = None if len(settings.input_rate_max) == 0 else _entries(settings.input_rate_max, n,
                                                                       "input_rate_max")
    if np.any(u_min > u_max):
        raise ConfigError(f"input_min {u_min.tolist()} exceeds input_max {u_max.tolist()}", field="input_min")
    return input_map, u_min, u_max, rate


def check_actuator_names(input_map, context) -> None:
    """Refuse an actuator input map whose actuators are not the vehicle's (ControlContext.actuator_names)."""
    if (isinstance(input_map, ActuatorInput) and context.actuator_names
            and tuple(context.actuator_names) != input_map.names):
        raise ConfigError(f"the MPC's actuators {list(input_map.names)} are not the vehicle's "
                          f"{list(context.actuator_names)}", field="inputs")


def relative_velocity(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """nu_r (FRD) of a model state x = [eta, nu] in the current p[0:3] (m/s, NED):
    :func:`uwsim.dynamics.terms.relative_velocity` (Fossen 2011, eq. 10.5) in numpy (the same
    float64 operations, without CasADi's per-call cost of ~70 us)."""
    R = frames.rotation_from_euler(*x[3:6])
    nu_r = np.array(x[6:12], dtype=float)
    nu_r[0:3] -= R.T @ p[0:3]
    return nu_r


def admissible_input(u, u_min, u_max, u_prev, du_max):
    """u clipped into the input bounds and, when given, the per-step rate bounds du_max
    (solvers meet them only to their tolerance)."""
    u = np.clip(u, u_min, u_max)
    if du_max is not None:
        u = np.clip(u, u_prev - du_max, u_prev + du_max)
    return u


def input_command(input_map, u, tau):
    """The controller's Command for inputs u: actuator commands (their order and units, a rotor's
    speed for its thrust) for an ActuatorInput, else the body wrench tau."""
    if isinstance(input_map, ActuatorInput):
        return Command(actuators=input_map.commands(u))
    return Command(wrench_b=np.asarray(tau, float))



def actuator_lags(input_map, dynamics: str):
    """The time constants (s) of an ActuatorInput's actuators (thrusters, then fins) when
    ``dynamics`` is "states", else None (no actuator states)."""
    if dynamics != "states" or not isinstance(input_map, ActuatorInput):
        return None
    act = input_map.actuators
    return np.array([t.time_constant for t in act.thrusters] + [f.time_constant for f in act.fins], float)


class LaggedOutputs:
    """The outputs of the model's lagged inputs now (its states x[12:]).

    Measured through ``ControlContext.actuator_outputs`` when the runner gives it (so a stuck
    actuator shows), else predicted: the model's own exact lag response to the commands sent.
    """

    def __init__(self, model, dt: float, measure=None):
        self.model, self.dt, self.measure = model, float(dt), measure
        self.predicted = np.zeros(model.lagged.size)

    def now(self) -> np.ndarray:
        if self.measure is not None and self.model.lagged.size:
            return np.asarray(self.measure(), float)[self.model.lagged]
        return self.predicted.copy()

    def sent(self, a_now: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Record the commands u sent from outputs a_now; returns the mean input acting on the
        vehicle over the period (the commands, lagged entries replaced by their mean output)."""
        self.predicted = self.model.lag_step(a_now, u, self.dt)
        return self.model.mean_applied_input(a_now, u, self.dt)
