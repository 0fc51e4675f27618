"""Pieces shared by the MPC controllers: settings blocks, references, fallback, BLAS threads.

Nothing here imports MuJoCo.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np

from .. import frames
from ..config import NonNegative, Positive, Vec
from ..errors import ConfigError
from ..prediction import STATE_NAMES, unwrap_reference
from .base import ControlContext, Target

StateName = Literal["x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]


# ------------------------------------------------------------ BLAS threads
_THREADPOOLS = None


def blas_single_thread():
    """A context in which BLAS/LAPACK run on one thread (threadpoolctl), else a no-op.

    Small dense matrices (12 x 12, 19 x 19) are 10-200x slower with a threaded
    OpenBLAS on a loaded machine (measured: expm of a 19 x 19 took 8 ms threaded,
    45 us single-threaded, on 2 busy cores). Entering the context costs ~25 us.
    """
    global _THREADPOOLS
    if _THREADPOOLS is None:
        try:
            from threadpoolctl import ThreadpoolController

            _THREADPOOLS = ThreadpoolController()
        except ImportError:  # optional dependency (pyproject group "mpc")
            _THREADPOOLS = False
    if _THREADPOOLS is False:
        return contextlib.nullcontext()
    return _THREADPOOLS.limit(limits=1, user_api="blas")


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
    "fallback_shift"), then the vehicle's PID runs (status "fallback_safe") until a
    solve succeeds again.
    """

    max_solve_time: Annotated[float, NonNegative()] = 0.0
    max_shift: int = 10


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
