"""Current / disturbance estimation from the measured motion, for offset-free MPC.

A parameter extended Kalman filter on the prediction model's one-step RK4
prediction. Between two control steps the plant held the body wrench tau_k, so

    nu_{k+1} = F_nu(x_k, tau_k, p) + noise,

and with the parameters p (the water velocity v_c_n, or a body-wrench
disturbance d_b) modelled as a random walk, each step is a linear(ised)
Kalman update with H = dF_nu/dp (CasADi's Jacobian of the RK4 step):

    P <- P + Q;  K = P H^T (H P H^T + R)^-1;  p <- p + K (nu_meas - F_nu);  P <- (I - K H) P.

With the true current and no other model error the innovation vanishes at
the true value, which is what makes the MPCs fed with this estimate
offset-free in a constant current (the integrating-disturbance argument of
Pannocchia and Rawlings, 2003). The current is observable through damping
(a drifting vehicle feels D(nu - nu_c)).
"""

from __future__ import annotations

import numpy as np

from ..dynamics.prediction import NP, P_CURRENT, P_WRENCH, BodyWrenchInput, PredictionModel
from .mpc_common import EstimatorSettings


class DisturbanceEstimator:
    """Estimates the model parameters p = [v_c_n, a_c_n, d_b] the MPCs take (see module doc)."""

    def __init__(self, params, dt: float, settings: EstimatorSettings, substeps: int | None = None):
        self.settings = settings
        self.dt = float(dt)
        self.model = PredictionModel(params, BodyWrenchInput())
        self.index = {"none": np.arange(0), "current": np.arange(P_CURRENT.start, P_CURRENT.stop),
                      "wrench": np.arange(P_WRENCH.start, P_WRENCH.stop)}[settings.mode]
        # one RK4 step per 0.1 s: its error (~1e-6 m/s over a step) is far below measurement_std
        steps = substeps or max(1, int(np.ceil(self.dt / 0.1 - 1e-9)))
        self._G = self.model.parameter_jacobian_rk4(self.dt, steps, self.index) if self.active else None
        self.reset()

    @property
    def active(self) -> bool:
        return self.index.size > 0

    def reset(self):
        n = self.index.size
        self.p = np.zeros(NP)
        self.P = np.eye(n) * self.settings.initial_std ** 2
        self._prev = None

    def update(self, x_meas: np.ndarray, tau_applied: np.ndarray | None = None,
               known: np.ndarray | None = None) -> np.ndarray:
        """Take the new measurement x_k (and the wrench that will be held until the next
        call); returns the parameter estimate for the prediction from x_k. ``known``: parameters
        known at x_k (a current forecast, NP entries), added to the estimate in the prediction,
        so that what is estimated is the residual the forecast leaves."""
        x_meas = np.asarray(x_meas, float)
        if self.active and self._prev is not None:
            x_prev, tau_prev, known_prev = self._prev
            xn, H = (v.full() for v in self._G(x_prev, tau_prev, self.p + known_prev))
            xn = xn.ravel()
            y = x_meas[6:12] - xn[6:12]
            s = self.settings
            P = self.P + np.eye(self.index.size) * s.process_std ** 2
            S = H @ P @ H.T + np.eye(6) * s.measurement_std ** 2
            K = np.linalg.solve(S, H @ P).T
            self.p[self.index] += K @ y
            self.P = (np.eye(self.index.size) - K @ H) @ P
            if self.settings.mode == "current":
                speed = np.linalg.norm(self.p[P_CURRENT])
                if speed > s.max_current:
                    self.p[P_CURRENT] *= s.max_current / speed
        self._pending = x_meas
        self._pending_known = np.zeros(NP) if known is None else np.asarray(known, float).copy()
        if tau_applied is not None:
            self.applied(tau_applied)
        return self.p.copy()

    def applied(self, tau_b: np.ndarray):
        """Tell the estimator the wrench actually held from the last measurement on."""
        self._prev = (self._pending, np.asarray(tau_b, float).copy(), self._pending_known)
