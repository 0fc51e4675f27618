"""The scenario's known current as a forecast a controller can put into its prediction model.

A :class:`FlowForecast` is the deterministic part of a scenario's ``[current]`` table written
once for numbers and for CasADi symbols (the ``lib`` argument: :mod:`numpy`/:mod:`math` style
functions ``exp``, ``cos``, ``sin`` of either), so the plant's field and the MPC's forecast are
the same formula:

* ``none`` / ``constant``: v_c = velocity;
* ``tidal``: v_c(t) = velocity + amplitude sin(2 pi t / period);
* ``jet`` (seed 001, Aguiar et al. 2018): v_c(t, y) = velocity + amplitude
  exp(-((y - center_east) / width)^2) cos(2 pi t / period), y the east coordinate;
* ``gauss_markov``: its mean, speed.mean along direction_deg.mean (the random part is not
  forecastable; the controller's estimator corrects it as a residual).

Velocities are NED (m/s); t in s; positions NED [north, east] (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the scenario's [current] table; only its fields are read
    from ..app.scenario import CurrentSpec


@dataclass(frozen=True)
class FlowForecast:
    """A current field v_c(t, p) known in advance (see the module docstring)."""

    kind: str
    base_n: tuple[float, float, float]
    amplitude_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    period_s: float = 1.0
    center_east_m: float = 0.0
    width_m: float = 1.0

    @classmethod
    def from_spec(cls, spec: CurrentSpec) -> "FlowForecast":
        """The forecast of a scenario's [current] table."""
        if spec.type == "gauss_markov":
            speed, d = spec.speed.mean, math.radians(spec.direction_deg.mean)
            return cls("constant", (speed * math.cos(d), speed * math.sin(d), 0.0))
        if spec.type in ("none", "constant"):
            base = (0.0, 0.0, 0.0) if spec.type == "none" else tuple(spec.velocity)
            return cls("constant", base)
        return cls(spec.type, tuple(spec.velocity), tuple(spec.amplitude), spec.period, spec.center_east,
                   spec.width)

    @property
    def max_speed_m_s(self) -> float:
        """A bound on the forecast's speed (m/s): |velocity| + |amplitude| (|gain| <= 1)."""
        return float(np.linalg.norm(self.base_n) + np.linalg.norm(self.amplitude_n))

    def acceleration_n(self, t: float, east: float) -> np.ndarray:
        """dv_c/dt (m/s^2, NED) at (t, east): for these fields (northward or uniform, varying in
        east only) the local derivative is the material one, since v_c . grad v_c = v_E dv/dy and
        the jet has v_E = 0 (a uniform tidal field has no gradient)."""
        w = 2.0 * math.pi / self.period_s
        if self.kind == "constant":
            rate = 0.0
        elif self.kind == "tidal":
            rate = w * math.cos(w * t)
        else:
            rate = -w * math.exp(-(((east - self.center_east_m) / self.width_m) ** 2)) * math.sin(w * t)
        return np.asarray(self.amplitude_n, float) * rate

    def model_parameters(self, t: float, p_n) -> np.ndarray:
        """The forecast as the prediction model's parameters p = [v_c_n, a_c_n, d_b = 0]
        (:func:`uwsim.dynamics.prediction.model_parameters`) at time t (s) and NED position p_n (m)."""
        east = float(p_n[1])
        return np.concatenate([self.velocity_n(t, east), self.acceleration_n(t, east), np.zeros(6)])

    def velocity_n(self, t, east):
        """NED current (3 entries; a CasADi column for symbolic arguments) at time ``t`` (s) and
        east coordinate ``east`` (m), the only position the shipped fields depend on."""
        symbolic = isinstance(t, (ca.SX, ca.MX)) or isinstance(east, (ca.SX, ca.MX))
        lib = ca if symbolic else np
        w = 2.0 * math.pi / self.period_s
        if self.kind == "constant":
            gain = 0.0
        elif self.kind == "tidal":
            gain = lib.sin(w * t)
        else:  # jet
            gain = lib.exp(-(((east - self.center_east_m) / self.width_m) ** 2)) * lib.cos(w * t)
        parts = [b + a * gain for b, a in zip(self.base_n, self.amplitude_n)]
        return ca.vertcat(*parts) if symbolic else np.array([float(p) for p in parts])


__all__ = ["FlowForecast"]
