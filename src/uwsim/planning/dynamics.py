"""What a planned motion asks of the vehicle: inverse dynamics and thrust allocation.

Along a planned motion (eta, nu, nu') the body wrench the inputs must supply is Fossen's
equation of motion (Fossen 2011, eq. 10.2; seed 002 eqs. 23-25 in the body frame), solved
for tau with no current:

    tau = (M_RB + M_A) nu' + C_RB(nu) nu + C_A(nu) nu + D(nu) nu + g(eta).

With the ideal-fluid assumptions of seed 002 eq. 28 (no drag, CG = CB, neutral buoyancy)
the last two terms vanish and tau = G nu' + C(nu) nu is the covariant acceleration of
eq. 18 written as a wrench.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import terms
from ..dynamics.params import VehicleParams

WRENCH_NAMES = ("X", "Y", "Z", "K", "M", "N")


def required_wrench(p: VehicleParams, R_nb: np.ndarray, nu_b: np.ndarray, nu_dot_b: np.ndarray) -> np.ndarray:
    """The body wrench (FRD, N and N m about the origin) that produces nu' at (R_nb, nu) in still water
    (the force terms of :mod:`uwsim.dynamics.terms`, evaluated)."""
    down_b = np.asarray(R_nb)[2]
    tau = (p.M @ nu_dot_b + terms.coriolis_force(p.M_RB, nu_b) + terms.coriolis_force(p.M_A, nu_b)
           - terms.damping_force(p.D_l, p.D_q, nu_b) - terms.restoring_wrench(p.W, p.B, p.r_g, p.r_b, down_b))
    return np.asarray(tau, dtype=float).ravel()


@dataclass(frozen=True)
class Actuation:
    """The inputs a plan may use.

    names, B (6 x n wrench columns of the vehicle's thrusters, FRD about the origin),
    thrust_min / thrust_max (N), time_constant (s), rate_limit (N/s): every thruster of the
    vehicle, in its actuator order; available: which of them the plan may use (the others
    are held at 0 N). buoyancy_max: magnitude (N) of a separate buoyancy control (seed 002
    §4.2, second example), a vertical force at the CB; 0: none.
    """

    names: tuple[str, ...]
    B: np.ndarray
    thrust_min: np.ndarray
    thrust_max: np.ndarray
    time_constant: np.ndarray
    rate_limit: np.ndarray
    available: np.ndarray
    dead_band: np.ndarray
    buoyancy_max: float = 0.0

    @classmethod
    def from_actuators(cls, actuators, use: tuple[str, ...] | None = None, buoyancy_max: float = 0.0):
        """From a :class:`uwsim.plant.actuators.ActuatorSet`; ``use``: names (or name prefixes) to use, None: all."""
        th = actuators.thrusters
        names = tuple(t.name for t in th)
        if use is None:
            available = np.ones(len(th), bool)
        else:
            available = np.array([any(n == u or n.startswith(u) for u in use) for n in names])
            unknown = [u for u in use if not any(n == u or n.startswith(u) for n in names)]
            if unknown:
                raise ValueError(f"no thruster named like {unknown}; the vehicle has {list(names)}")
        return cls(names, np.array(actuators.B_thrusters[:, :len(th)], float),
                   np.array([t.thrust_min for t in th]), np.array([t.thrust_max for t in th]),
                   np.array([t.time_constant for t in th]), np.array([t.rate_limit for t in th]),
                   available, np.array([t.dead_band for t in th]), float(buoyancy_max))

    @property
    def B_available(self) -> np.ndarray:
        return self.B[:, self.available]

    def input_columns(self, R_nb: np.ndarray, r_b: np.ndarray) -> np.ndarray:
        """Wrench columns of the available inputs at attitude R_nb: thrusters, then the buoyancy
        control (1 N down in NED at the CB) when there is one."""
        if self.buoyancy_max <= 0:
            return self.B_available
        f_b = R_nb[2, :]  # R_nb^T [0, 0, 1]
        return np.column_stack([self.B_available, np.concatenate([f_b, np.cross(r_b, f_b)])])

    def lower(self) -> np.ndarray:
        lo = self.thrust_min[self.available]
        return np.append(lo, -self.buoyancy_max) if self.buoyancy_max > 0 else lo

    def upper(self) -> np.ndarray:
        hi = self.thrust_max[self.available]
        return np.append(hi, self.buoyancy_max) if self.buoyancy_max > 0 else hi

    def input_names(self) -> list[str]:
        names = [n for n, a in zip(self.names, self.available) if a]
        return names + ["buoyancy"] if self.buoyancy_max > 0 else names

    def actuated_rows(self) -> np.ndarray:
        """Wrench components (0..5) some available input acts on (at level attitude)."""
        cols = self.input_columns(np.eye(3), np.zeros(3))
        return np.flatnonzero(np.abs(cols).max(axis=1) > 1e-9)


def allocate(columns: np.ndarray, tau_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(least-norm inputs u with columns u ~ tau_b, residual tau_b - columns u) (seed 002 §3's TCMs inverted)."""
    u = np.linalg.pinv(columns) @ tau_b
    return u, tau_b - columns @ u


def largest_multiple(columns: np.ndarray, lower: np.ndarray, upper: np.ndarray, tau_b: np.ndarray) -> float:
    """The largest k such that k tau_b is made exactly within the input bounds (a linear program):
    how much of the wanted wrench the inputs can give at most (k < 1: short by (1 - k) tau_b)."""
    from scipy.optimize import linprog

    rows = np.flatnonzero(np.abs(columns).max(axis=1) > 1e-9)
    A = columns[rows]
    n = A.shape[1]
    A_eq = np.column_stack([A, -tau_b[rows]])
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=A_eq, b_eq=np.zeros(len(rows)),
                  bounds=[*zip(lower, upper), (0, None)], method="highs")
    return float(res.x[-1]) if res.status == 0 else 0.0
