"""Ocean current models: water velocity and acceleration in NED at (t, position).

Every model answers two questions for the hydrodynamics callback:

* ``velocity(t, p_n)``: water velocity v_c (m/s, NED) at time t (s) and NED position p_n (m);
* ``acceleration(t, p_n)``: the water's material acceleration Dv_c/Dt (m/s^2, NED),
  which drives the Froude-Krylov and added-mass force of an accelerating
  current (seed 000, eqs. 5-7).

Models that hold random state take a ``numpy.random.Generator`` in ``reset``;
the Simulator passes one derived from its seed, so a seed fixes the run.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

from ..config import real_array
from ..errors import ConfigError
from .numeric import BufferedFunction

_ZERO3 = np.zeros(3)


class CurrentModel:
    """Base class: a current that may depend on time and position."""

    def reset(self, rng: np.random.Generator) -> None:
        """Restart the model (random models draw their path from ``rng``)."""

    def velocity(self, t: float, p_n: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def acceleration(self, t: float, p_n: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class ConstantCurrent(CurrentModel):
    """A uniform, steady current v_c_n (m/s, NED)."""

    def __init__(self, v_c_n=(0.0, 0.0, 0.0)):
        self.v_c_n = real_array(v_c_n, (3,), "current")

    def velocity(self, t, p_n):
        return self.v_c_n

    def acceleration(self, t, p_n):
        return _ZERO3

    def __repr__(self):
        return f"ConstantCurrent({self.v_c_n.tolist()})"


class FieldCurrent(CurrentModel):
    """A current given as a function ``velocity_fn(t, p_n) -> v_c_n`` varying in space and time.

    ``acceleration_fn(t, p_n)`` may give the material acceleration analytically;
    otherwise it is Dv/Dt = dv/dt + (grad v) v by central differences with
    steps ``h_t`` (s) and ``h_x`` (m), whose truncation error is O(h^2).
    """

    def __init__(
        self,
        velocity_fn: Callable[[float, np.ndarray], np.ndarray],
        acceleration_fn: Callable[[float, np.ndarray], np.ndarray] | None = None,
        h_t: float = 1e-4,
        h_x: float = 1e-3,
    ):
        if not callable(velocity_fn):
            raise ConfigError("velocity_fn must be callable as f(t, p_n)", field="current")
        self.velocity_fn = velocity_fn
        self.acceleration_fn = acceleration_fn
        self.h_t, self.h_x = h_t, h_x

    def velocity(self, t, p_n):
        return np.asarray(self.velocity_fn(t, p_n), dtype=float)

    def acceleration(self, t, p_n):
        if self.acceleration_fn is not None:
            return np.asarray(self.acceleration_fn(t, p_n), dtype=float)
        f, ht, hx = self.velocity_fn, self.h_t, self.h_x
        v = np.asarray(f(t, p_n), dtype=float)
        dv_dt = (np.asarray(f(t + ht, p_n)) - np.asarray(f(t - ht, p_n))) / (2 * ht)
        grad = np.empty((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = hx
            grad[:, j] = (np.asarray(f(t, p_n + e)) - np.asarray(f(t, p_n - e))) / (2 * hx)
        return dv_dt + grad @ v


@dataclass(frozen=True)
class GaussMarkovChannel:
    """One bounded first-order Gauss-Markov process x' = -(x - mean)/tau + w.

    ``sigma`` is the stationary standard deviation; ``lo`` and ``hi`` bound x.
    """

    mean: float
    sigma: float
    tau: float
    lo: float = -math.inf
    hi: float = math.inf

    def __post_init__(self):
        if not (self.tau > 0 and self.sigma >= 0 and self.lo <= self.mean <= self.hi):
            raise ConfigError(
                f"need tau > 0, sigma >= 0 and lo <= mean <= hi, found {self}", field="current"
            )

    def step(self, x: float, h: float, xi: float) -> float:
        """Exact discretization over h seconds (Ornstein-Uhlenbeck), then clipped to [lo, hi].

        x_{k+1} = mean + e^{-h/tau} (x_k - mean) + sigma sqrt(1 - e^{-2h/tau}) xi,  xi ~ N(0, 1):
        the variance of x stays sigma^2 whatever h is.
        """
        a = math.exp(-h / self.tau)
        x_next = self.mean + a * (x - self.mean) + self.sigma * math.sqrt(1.0 - a * a) * xi
        return min(max(x_next, self.lo), self.hi)


class GaussMarkovCurrent(CurrentModel):
    """Uniform current whose speed and direction follow first-order Gauss-Markov processes.

    v_c_n = V [cos(alpha) cos(beta), cos(alpha) sin(beta), sin(alpha)] with speed V
    (m/s), horizontal direction beta (rad from north, towards east) and vertical
    angle alpha (rad, positive down); cf. Fossen 2011, section 8.3. The three
    processes are sampled every ``sample_period`` seconds with the exact
    discretization and joined linearly, so the current is continuous, its
    acceleration is the bounded slope of each segment, and the statistics do
    not depend on the physics time step.
    """

    def __init__(self, speed: GaussMarkovChannel, direction: GaussMarkovChannel,
                 vertical: GaussMarkovChannel | None = None, sample_period: float = 1.0):
        if speed.lo < 0:
            raise ConfigError("speed bounds must be >= 0", field="current.speed")
        if not sample_period > 0:
            raise ConfigError(f"sample_period must be > 0, found {sample_period}", field="current")
        self.channels = (speed, direction, vertical or GaussMarkovChannel(0.0, 0.0, 1.0))
        self.sample_period = float(sample_period)
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._k = 0
        self._ahead = deque()  # x_{k+2}, x_{k+3}, ... drawn ahead of time by samples()
        self._x0 = np.array([c.mean for c in self.channels])
        self._x1 = self._advance(self._x0)
        self._last = (math.nan, -1, 0.0)  # (t, k, s) of the last lookup

    def _advance(self, x):
        xi = self._rng.standard_normal(3)
        return np.array([c.step(x[i], self.sample_period, xi[i]) for i, c in enumerate(self.channels)])

    def _next_sample(self):
        """x_{k+2}: the one drawn ahead by samples() if there is one, else a fresh draw."""
        return self._ahead.popleft() if self._ahead else self._advance(self._x1)

    def _move_to(self, k: int, t: float) -> None:
        if k < self._k:
            raise ConfigError(
                f"Gauss-Markov current queried at t = {t} s before its present segment; reset it first",
                field="current",
            )
        while self._k < k:
            self._x0, self._x1 = self._x1, self._next_sample()
            self._k += 1

    def _segment(self, t: float):
        """s at time t, the present segment moved to t's; looked up once per time (velocity and
        acceleration ask at the same t) while the segment stays."""
        t_last, k_last, s = self._last
        if t == t_last and k_last == self._k:
            return s
        k, s = segment_of(t, self.sample_period)
        self._move_to(k, t)
        self._last = (t, k, s)
        return s

    def samples(self, k_first: int, k_last: int) -> np.ndarray:
        """The samples x_k = [V, beta, alpha] at t_k = k sample_period, k_first <= k <= k_last.

        Rows in order, shape (k_last - k_first + 1, 3); needs k_last > k_first. The
        present segment moves to k_first, as a query at a time in that segment would
        (earlier ones are gone: ConfigError); samples beyond k_first + 1 are drawn
        ahead from the same generator in the same order and kept for later queries,
        so the path is the one the queries alone would give. Segment k joins x_k
        and x_{k+1} linearly (:meth:`channel_values`). The compiled callback of
        :class:`uwsim.Simulator` takes its segments from here.
        """
        k_first, k_last = int(k_first), int(k_last)
        if k_last <= k_first:
            raise ConfigError(f"need k_last > k_first, found {k_first}, {k_last}", field="current")
        self._move_to(k_first, k_first * self.sample_period)
        ahead = self._ahead
        while len(ahead) < k_last - k_first - 1:
            ahead.append(self._advance(ahead[-1] if ahead else self._x1))
        out = np.empty((k_last - k_first + 1, 3))
        out[0], out[1] = self._x0, self._x1
        for i in range(2, len(out)):
            out[i] = ahead[i - 2]
        return out

    def channel_values(self, t: float) -> np.ndarray:
        """[speed, direction, vertical angle] at time t (linear between samples)."""
        s = self._segment(t)
        return (1.0 - s) * self._x0 + s * self._x1

    def _flow(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(v_c_n, a_c_n) at time t, from :func:`gauss_markov_function`."""
        s = self._segment(t)
        return self._evaluate(self._x0, self._x1, s, self.sample_period)

    def velocity(self, t, p_n):
        return self._flow(t)[0]

    def acceleration(self, t, p_n):
        return self._flow(t)[1]

    @functools.cached_property
    def _evaluate(self) -> BufferedFunction:
        return BufferedFunction(gauss_markov_function())


@functools.cache
def gauss_markov_function() -> ca.Function:
    """(x0, x1, s, P) -> (v_c_n, a_c_n): the Gauss-Markov current within one segment.

    The channels x = [V, beta, alpha] are joined linearly between the samples x0 and
    x1, x = (1 - s) x0 + s x1 at s = (t - t_k) / P, and the current is
    v_c_n = V [cos(alpha) cos(beta), cos(alpha) sin(beta), sin(alpha)] (Fossen 2011,
    section 8.3); its acceleration a_c_n = dv_c_n/dt = (dv_c_n/ds) / P (uniform in space,
    so the material derivative is the time derivative). Both the Python path (through
    :class:`uwsim.dynamics.numeric.BufferedFunction`) and the compiled callback (generated C)
    evaluate this one Function.
    """
    x0, x1, s, P = ca.SX.sym("x0", 3), ca.SX.sym("x1", 3), ca.SX.sym("s"), ca.SX.sym("P")
    V, beta, alpha = ca.vertsplit((1.0 - s) * x0 + s * x1)
    v_c_n = V * ca.vertcat(ca.cos(alpha) * ca.cos(beta), ca.cos(alpha) * ca.sin(beta), ca.sin(alpha))
    a_c_n = ca.jacobian(v_c_n, s) / P
    return ca.Function("uwsim_gauss_markov", [x0, x1, s, P], [v_c_n, a_c_n],
                       ["x0", "x1", "s", "P"], ["v_c_n", "a_c_n"])


@functools.cache
def gauss_markov_segment_function() -> ca.Function:
    """(t, P) -> (k, s): the segment of time t, k = floor(t / P), joining the samples at k P and
    (k + 1) P, and the position in it s = (t - k P) / P in [0, 1). The one segment lookup: the
    Python current (:func:`segment_of`) and the compiled callback (generated C) evaluate it."""
    t, P = ca.SX.sym("t"), ca.SX.sym("P")
    k = ca.floor(t / P)
    return ca.Function("uwsim_gauss_markov_segment", [t, P], [k, (t - k * P) / P], ["t", "P"], ["k", "s"])


@functools.cache
def _segment_buffers() -> BufferedFunction:
    return BufferedFunction(gauss_markov_segment_function())


def segment_of(t: float, sample_period: float) -> tuple[int, float]:
    """(k, s) of :func:`gauss_markov_segment_function` at time t (s) for samples every sample_period (s)."""
    fn = _segment_buffers()
    fn.inputs[0][0], fn.inputs[1][0] = t, sample_period
    fn.evaluate()
    return int(fn.outputs[0][0]), float(fn.outputs[1][0])


def as_current(current) -> CurrentModel:
    """A CurrentModel from None, a 3-vector (constant NED velocity) or a model."""
    if current is None:
        return ConstantCurrent()
    if isinstance(current, CurrentModel):
        return current
    return ConstantCurrent(current)
