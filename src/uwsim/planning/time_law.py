"""Time parametrizations s(t) of a decoupling vector field's integral curve (seed 002, Def. 4.1).

A reparametrized integral curve gamma(s(t)) of a decoupling vector field V is a trajectory
when s(0) = s'(0) = 0, s(T) = S and s' > 0 in between (Definition 4.1). Along it the body
velocity is s'(t) V and the body acceleration s''(t) V. In the ideal fluid the thrust is
proportional to s''(t) (plus s'(t)^2 times nabla_V V), so a bang-bang s'' is a bang-bang
thrust. The profile here is bang-bang in s'' with the seed's 0.9 s linear junction between
thrust arcs (§3: "the 0.9 s linear junction inserted between thrust arcs"):

    s'' : 0 --ramp--> +a --hold t_arc--> +a --ramp--> -a --hold t_arc--> -a --ramp--> 0

each ramp lasting ``junction`` seconds, so the duration is 3 junction + 2 t_arc and the
profile is antisymmetric about its middle (it starts and ends at rest).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

JUNCTION_S = 0.9
"""Seed 002's linear junction between thrust arcs (s)."""


@dataclass(frozen=True)
class PiecewiseLinearAcceleration:
    """s''(t) linear between knots (t_k, a_k); s(0) = s'(0) = 0. Integrated in closed form."""

    knot_t: np.ndarray
    knot_a: np.ndarray

    def __post_init__(self):
        dt = np.diff(self.knot_t)
        slope = np.diff(self.knot_a) / np.where(dt > 0, dt, 1.0)
        v = [0.0]
        s = [0.0]
        for h, a0, k in zip(dt, self.knot_a[:-1], slope):
            s.append(s[-1] + v[-1] * h + a0 * h**2 / 2 + k * h**3 / 6)
            v.append(v[-1] + a0 * h + k * h**2 / 2)
        object.__setattr__(self, "_slope", slope)
        object.__setattr__(self, "_v", np.array(v))
        object.__setattr__(self, "_s", np.array(s))

    @property
    def duration(self) -> float:
        return float(self.knot_t[-1])

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, s', s'') at times ``t`` (clipped to [0, duration])."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.knot_t, t, side="right") - 1, 0, len(self._slope) - 1)
        tau = t - self.knot_t[i]
        a0, k = self.knot_a[i], self._slope[i]
        acc = a0 + k * tau
        vel = self._v[i] + a0 * tau + k * tau**2 / 2
        pos = self._s[i] + self._v[i] * tau + a0 * tau**2 / 2 + k * tau**3 / 6
        return pos, vel, acc


def bang_bang(duration: float, distance: float = 1.0, junction: float = JUNCTION_S) -> PiecewiseLinearAcceleration:
    """The bang-bang s'' profile above covering ``distance`` in ``duration`` (>= 3 junction) seconds."""
    if duration < 3 * junction - 1e-12:
        raise ValueError(f"a bang-bang profile with {junction} s junctions lasts at least {3 * junction} s, "
                         f"asked for {duration} s")
    t_arc = max(0.0, (duration - 3 * junction) / 2)
    knots = np.cumsum([0.0, junction, t_arc, junction, t_arc, junction])
    unit = PiecewiseLinearAcceleration(knots, np.array([0.0, 1.0, 1.0, -1.0, -1.0, 0.0]))
    scale = distance / unit.evaluate(unit.duration)[0]
    return PiecewiseLinearAcceleration(knots, scale * unit.knot_a)
