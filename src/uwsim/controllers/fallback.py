"""The MPCs' fallback: what runs when a solve fails or runs over time."""

from __future__ import annotations

import numpy as np

from .base import ControlContext
from .mpc_common import FallbackSettings, admissible_input
from .pid import safe_controller_for


class Fallback:
    """Failed or over-time solves: the shifted previous plan, then the safe controller
    named by the settings (``FallbackSettings.controller``).

    ``status`` is what the runner counts: "fallback_shift" or "fallback_safe".
    """

    def __init__(self, settings: FallbackSettings):
        self.settings = settings
        self.safe = None
        self.plan_u: np.ndarray | None = None
        self.shift = 0

    def reset(self, context: ControlContext):
        self.safe = safe_controller_for(context.params, self.settings.controller)
        self.safe.reset(context)
        self.plan_u, self.shift = None, 0

    def succeeded(self, plan_u: np.ndarray):
        self.plan_u, self.shift = np.array(plan_u, float), 0

    def choose(self, solved: bool, plan_u, x, x_ref, nu_r, input_map, u_min, u_max, u_prev, du_max):
        """(u, status): the plan's first input when ``solved``, else the fallback's (the shifted
        plan, or the safe controller's wrench through the input map), always admissible."""
        if solved:
            self.succeeded(plan_u)
            return admissible_input(plan_u[0], u_min, u_max, u_prev, du_max), "ok"
        kind, value, status = self.next(x, x_ref)
        if kind == "u":
            return admissible_input(value, u_min, u_max, u_prev, du_max), status
        return np.clip(input_map.steady_input(value, nu_r), u_min, u_max), status

    def next(self, x, x_ref):
        """(kind, value, status): ("u", input, "fallback_shift") or ("wrench", tau, "fallback_safe")."""
        if self.plan_u is not None and self.shift < min(self.settings.max_shift, len(self.plan_u) - 1):
            self.shift += 1
            return "u", self.plan_u[self.shift].copy(), "fallback_shift"
        return "wrench", self.safe.track(x, x_ref).wrench_b, "fallback_safe"
