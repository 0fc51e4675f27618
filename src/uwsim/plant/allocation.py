"""Control allocation: share a desired body wrench among a vehicle's actuators.

The allocation matrix B (6 x n) is computed from the actuator sites in the
compiled model (:mod:`uwsim.plant.actuators`), never typed in: column j is the body
wrench [e_j; r_j x e_j] (FRD, about the origin) of 1 N from actuator j, so that
tau = B u (Fossen 2011, Ch. 12, control allocation: tau = T u). The variables u
are forces in newtons:

* a thruster's thrust, along its site's z axis; bounds [thrust_min, thrust_max];
* a fin's lift for flow along the body x axis at the surge speed U through the
  water, along hinge x chord at the fin's centre. The linear fin model gives
  lift = lift_constant U^2 delta (:func:`uwsim.dynamics.actuator_models.fin_plane_forces` for small
  angles), so the fin's bounds are +-lift_constant U^2 min(angle limit, stall
  angle): the matrix stays constant and only the bounds depend on speed. Below
  ``min_fin_speed`` (and going backward) a fin gets no share.

Two allocators solve the same problem, minimise the weighted wrench error

    J(u) = (tau - B u)^T W (tau - B u)  (+ effort |u|^2 for the QP),

* :class:`PseudoInverseAllocator`: u = (W^1/2 B)^+ W^1/2 tau, then each actuator
  clipped to its bounds (what UUV Simulator does); exact when nothing saturates;
* :class:`QPAllocator`: the bounded least-squares problem solved by OSQP, set up
  once and updated in place (``update(q=..., l=..., u=...)``) and warm-started from
  the previous call, then polished to the exact optimum on the active set OSQP
  found; it respects every bound and, when something saturates, redistributes the
  demand among the others.

A failed actuator is stuck: its bounds collapse to the stuck value (lower == upper),
the allocators work with the rest, and report the **lost degrees of freedom**:
controlled wrench components that the working actuators cannot produce at all
(not in the range of their columns). Both return an :class:`AllocationResult` with
the wrench actually achieved (B u) and the components that could not be met.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .actuators import COMPONENTS, ActuatorSet
from ..errors import ConfigError
from ..solver_output import captured


@dataclass(frozen=True)
class AllocationResult:
    """What an allocator did.

    u: allocated actuator forces (N): thrusts, fin lifts (in the allocator's column order).
    tau_desired, tau_achieved: the wrench asked for and B u (FRD, about the origin).
    weighted_error: (tau - B u)^T W (tau - B u).
    unmet: controlled components (names X..N) whose error exceeds the tolerance.
    lost_dofs: controlled components the working actuators cannot produce at all.
    saturated: working actuators at a bound. fixed: actuators held at one value (lower ==
    upper: stuck by a fault, or fins without flow). failed: actuators stuck by a fault
    (known at vehicle level, :class:`ActuatorAllocator`; empty from the plain solvers).
    status: "solved" (or OSQP's status); iterations: solver iterations (0 for pinv).
    messages: what the solver printed (captured, :mod:`uwsim.solver_output`; "" for pinv).
    solve_time_s: wall time of the call. commands: actuator commands (ActuatorSet order,
    command units) when allocated for a vehicle, else None.
    """

    method: str
    u: np.ndarray
    tau_desired: np.ndarray
    tau_achieved: np.ndarray
    weighted_error: float
    unmet: tuple[str, ...]
    lost_dofs: tuple[str, ...]
    saturated: tuple[str, ...]
    fixed: tuple[str, ...]
    status: str
    iterations: int
    solve_time_s: float
    commands: np.ndarray | None = None
    failed: tuple[str, ...] = ()
    messages: str = ""

    @property
    def met(self) -> bool:
        """True when every controlled component of the wrench was met."""
        return not self.unmet


def allocation_matrix(actuators: ActuatorSet) -> np.ndarray:
    """6 x n_thrusters: the wrench of 1 N of each thruster (FRD, about the origin), from the sites."""
    return actuators.B_thrusters.copy()


def _as_weights(weights, what="weights") -> np.ndarray:
    w = np.array(weights, dtype=float).reshape(-1)
    if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        raise ConfigError(f"expected 6 weights >= 0 (X, Y, Z, K, M, N), not all 0, found {weights!r}", field=what)
    return w


class _Bounds:
    """Per-variable bounds and what follows from them (computed once per set of bounds)."""

    __slots__ = ("key", "lo", "hi", "free", "all_free", "stuck", "lost", "fixed_names",
                 "at_lo", "at_hi", "near_lo", "near_hi", "out_lo", "out_hi")

    def __init__(self, key: bytes, lo: np.ndarray, hi: np.ndarray, allocator: "_Allocator"):
        self.key, self.lo, self.hi = key, lo, hi
        self.free = hi > lo
        self.all_free = bool(self.free.all())
        self.stuck = ~self.free
        span = np.maximum(1.0, hi - lo)
        self.at_lo, self.at_hi = lo + 1e-9 * span, hi - 1e-9 * span      # "at a bound" (report)
        self.near_lo, self.near_hi = lo + 1e-3 * span, hi - 1e-3 * span  # active-set guess (polish)
        self.out_lo, self.out_hi = lo - 1e-9 * span, hi + 1e-9 * span    # "outside" (polish)
        self.lost = allocator.lost_dofs(self.free)
        self.fixed_names = tuple(n for n, f in zip(allocator.names, self.free) if not f)


class _Allocator:
    """Common part: the matrix, weights, bound handling and the report."""

    method = ""

    def __init__(self, B, weights=None, names=None, tolerance: float = 1e-4):
        B = np.array(B, dtype=float)
        if B.ndim != 2 or B.shape[0] != 6 or B.shape[1] < 1 or not np.all(np.isfinite(B)):
            raise ConfigError(f"expected a finite 6 x n allocation matrix, found shape {B.shape}", field="B")
        self.B = B
        self.n = B.shape[1]
        self.weights = _as_weights(np.ones(6) if weights is None else weights)
        self.names = tuple(names) if names is not None else tuple(f"u{j}" for j in range(self.n))
        if len(self.names) != self.n:
            raise ConfigError(f"expected {self.n} names, found {len(self.names)}", field="names")
        self.tolerance = float(tolerance)
        self._controlled = self.weights > 0
        self._controlled_list = self._controlled.tolist()
        self._lost_cache: dict[bytes, tuple[str, ...]] = {}
        self._bounds: _Bounds | None = None

    def _check(self, tau, lower, upper) -> tuple[np.ndarray, _Bounds]:
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (6,):
            tau = tau.reshape(-1)
        if tau.shape != (6,) or not np.isfinite(tau).all():
            raise ConfigError(f"expected 6 finite numbers [X, Y, Z, K, M, N], found {tau!r}", field="tau")
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        if lo.shape != (self.n,):
            lo = np.broadcast_to(lo, (self.n,)).copy()
        if hi.shape != (self.n,):
            hi = np.broadcast_to(hi, (self.n,)).copy()
        key = lo.tobytes() + hi.tobytes()
        b = self._bounds
        if b is None or b.key != key:
            if not (lo <= hi).all():
                raise ConfigError(f"lower bounds must not exceed upper bounds (nor be NaN), found {lo.tolist()} "
                                  f"and {hi.tolist()}", field="bounds")
            b = self._bounds = _Bounds(key, lo.copy(), hi.copy(), self)
        return tau, b

    def lost_dofs(self, free: np.ndarray) -> tuple[str, ...]:
        """Controlled components not in the range of the free (movable) columns."""
        key = np.asarray(free, dtype=bool).tobytes()
        lost = self._lost_cache.get(key)
        if lost is None:
            rows = np.flatnonzero(self._controlled)
            Bc = self.B[np.ix_(rows, np.flatnonzero(free))]
            if Bc.shape[1] == 0:
                lost = tuple(COMPONENTS[i] for i in rows)
            else:
                U, s, _ = np.linalg.svd(Bc, full_matrices=False)
                Ur = U[:, s > 1e-9 * max(1.0, s.max(initial=0.0))]
                residual = np.eye(len(rows)) - Ur @ Ur.T  # columns: e_i minus its projection
                lost = tuple(COMPONENTS[i] for k, i in enumerate(rows) if np.linalg.norm(residual[:, k]) > 1e-6)
            self._lost_cache[key] = lost
        return lost

    def _report(self, u, tau, b: _Bounds, status, iterations, t0, finish, at_bound=None) -> AllocationResult:
        # (small arrays: Python lists are faster than numpy reductions here)
        achieved = self.B @ u
        err = tau - achieved
        J = float(err @ (self.weights * err))
        limit = self.tolerance * max(1.0, max(map(abs, tau.tolist())))
        unmet = tuple(c for c, e, k in zip(COMPONENTS, err.tolist(), self._controlled_list) if k and abs(e) > limit)
        if at_bound is None:
            at_bound = b.free & ((u <= b.at_lo) | (u >= b.at_hi))
        saturated = tuple(n for n, a in zip(self.names, at_bound.tolist()) if a)
        commands, failed = finish(u) if finish is not None else (None, ())
        return AllocationResult(
            method=self.method, u=u, tau_desired=tau, tau_achieved=achieved, weighted_error=J,
            unmet=unmet, lost_dofs=b.lost, saturated=saturated, fixed=b.fixed_names, status=status,
            iterations=iterations, solve_time_s=time.perf_counter() - t0, commands=commands, failed=failed)


class PseudoInverseAllocator(_Allocator):
    """u = (W^1/2 B_free)^+ W^1/2 (tau - B_fixed u_fixed), then clipped per actuator.

    Columns whose bounds coincide (failed, stuck actuators) are held at that value;
    the pseudo-inverse of the rest is computed once per set of fixed columns and cached.

    Args: B (6 x n), weights (6, >= 0; 0 = not controlled), names (n), tolerance
    (relative, for the "unmet" report: |error| > tolerance max(1, max |tau|)).
    """

    method = "pinv"

    def __init__(self, B, weights=None, names=None, tolerance: float = 1e-4):
        super().__init__(B, weights, names, tolerance)
        self._sqrt_w = np.sqrt(self.weights)
        self._pinv_cache: dict[bytes, np.ndarray] = {}

    def _pinv(self, free: np.ndarray) -> np.ndarray:
        key = free.tobytes()
        G = self._pinv_cache.get(key)
        if G is None:
            Bw = self._sqrt_w[:, None] * self.B[:, free]
            G = np.linalg.pinv(Bw, rcond=1e-10) * self._sqrt_w[None, :]
            self._pinv_cache[key] = G
        return G

    def solve(self, tau, lower, upper, finish=None) -> AllocationResult:
        """Allocate tau (6) within per-actuator bounds (n each; lower == upper: stuck).

        ``finish``: optional u -> (commands, failed) filled into the result (used by
        :class:`ActuatorAllocator`).
        """
        t0 = time.perf_counter()
        tau, b = self._check(tau, lower, upper)
        if b.all_free:
            u = self._pinv(b.free) @ tau
        else:
            u = b.lo.copy()
            u[b.free] = self._pinv(b.free) @ (tau - self.B[:, b.stuck] @ b.lo[b.stuck])
        u = np.minimum(np.maximum(u, b.lo), b.hi)
        return self._report(u, tau, b, "solved", 0, t0, finish)


class QPAllocator(_Allocator):
    """min (tau - B u)^T W (tau - B u) + effort |u|^2  s.t. lower <= u <= upper, by OSQP.

    The problem is set up once (P = B^T W B + effort I, constraint matrix I); each call
    updates q = -B^T W tau (and the bounds, when they changed) in place and OSQP
    warm-starts from the last solution. OSQP's answer (an ADMM iterate, accurate to its
    tolerance ``eps``) is then polished: holding the bounds it found active, the free
    variables are solved for exactly (a small linear system, cached per active set),
    and the Karush-Kuhn-Tucker conditions are checked (free variables within bounds,
    multipliers of the held ones of the right sign); a violation moves that variable
    into or out of the active set and the solve is repeated (a primal active-set
    method started from OSQP's guess, usually done in one pass). If that does not
    settle within n + 1 passes, OSQP's point projected onto the bounds is used. Either
    way every bound holds exactly. Stuck actuators: lower == upper.

    Args: B, weights, names, tolerance as :class:`PseudoInverseAllocator`; effort
    (weight of |u|^2 against W, N^-2); eps: OSQP's absolute and relative tolerance;
    max_iter: OSQP's iteration limit; check_termination: OSQP checks its tolerances
    every so many iterations.
    """

    method = "qp"

    def __init__(self, B, weights=None, names=None, tolerance: float = 1e-4, *, effort: float = 1e-8,
                 eps: float = 1e-4, max_iter: int = 4000, check_termination: int = 5):
        import osqp  # here, not at the top: a run without the QP allocator never loads OSQP and SciPy
        import scipy.sparse as sp

        super().__init__(B, weights, names, tolerance)
        if not (np.isfinite(effort) and effort >= 0):
            raise ConfigError(f"must be a number >= 0, found {effort!r}", field="effort")
        self.effort = float(effort)
        self._BtW = self.B.T * self.weights[None, :]
        self._P = self._BtW @ self.B + self.effort * np.eye(self.n)
        self._prob = osqp.OSQP()
        self._prob.setup(sp.triu(sp.csc_matrix(self._P), format="csc"), np.zeros(self.n),
                         sp.identity(self.n, format="csc"), -np.ones(self.n), np.ones(self.n),
                         verbose=False, eps_abs=eps, eps_rel=eps, max_iter=max_iter,
                         polishing=False, warm_starting=True, check_termination=check_termination)
        self._osqp_bounds_key: bytes | None = None
        # OSQP's own solve() wraps each result in Python objects (tens of microseconds);
        # call the extension's solver directly when this osqp version has it.
        solver = getattr(self._prob, "_solver", None)
        self._raw = solver if all(hasattr(solver, a) for a in ("solve", "info", "solution")) else None
        self._fallback = PseudoInverseAllocator(self.B, self.weights, self.names, tolerance)
        self._kkt_cache: dict[bytes, tuple] = {}
        self._G_all = self._free_solution(np.zeros(self.n))[2]
        self._none_held = np.zeros(self.n)

    def _osqp(self):
        """(x, status, iterations) of one OSQP solve."""
        if self._raw is not None:
            self._raw.solve()
            info = self._raw.info
            return self._raw.solution.x, info.status, info.iter
        res = self._prob.solve(raise_error=False)
        return res.x, str(res.info.status), int(res.info.iter)

    def _free_solution(self, side: np.ndarray):
        """For a set of held variables (side -1: at lower, +1: at upper, 0: free), the
        matrices giving the free variables' optimum (cached per set).

        u_f = argmin |W^1/2 (B_f u_f - r)|^2 + effort |u_f|^2 with r = tau - B_h u_h, by the
        SVD of W^1/2 B_f = U S V^T: u_f = V S (S^2 + effort)^-1 U^T W^1/2 r (stable for a
        tiny effort, where inverting P_ff would lose digits).
        """
        key = side.tobytes()
        entry = self._kkt_cache.get(key)
        if entry is None:
            free = side == 0
            fixed = ~free
            G_tau = G_fix = None
            if free.any():
                sw = np.sqrt(self.weights)
                U, S, Vt = np.linalg.svd(sw[:, None] * self.B[:, free], full_matrices=False)
                G_tau = (Vt.T * (S / (S * S + self.effort))) @ (U.T * sw[None, :])
                if fixed.any():
                    G_fix = G_tau @ self.B[:, fixed]
            entry = (free, fixed, G_tau, G_fix)
            self._kkt_cache[key] = entry
        return entry

    def _polish(self, x, tau, q, b: _Bounds):
        """(u, side) at the exact optimum by an active-set method started from OSQP's x, or None.

        side: -1 where u is held at its lower bound, +1 at its upper bound, 0 free.
        """
        lo_hit, hi_hit = x <= b.near_lo, x >= b.near_hi
        if b.all_free and not (lo_hit.any() or hi_hit.any()):
            u = self._G_all @ tau  # nothing held: the unconstrained optimum, if inside the box
            if (u >= b.out_lo).all() and (u <= b.out_hi).all():
                return u, self._none_held
        side = hi_hit.astype(float)
        side[lo_hit | b.stuck] = -1.0
        gtol = 1e-9 * max(1.0, float(np.abs(q).max()))
        for _ in range(self.n + 1):
            free, fixed, G_tau, G_fix = self._free_solution(side)
            if G_fix is None and G_tau is not None:  # nothing held
                u = G_tau @ tau
            else:
                u = np.where(side < 0, b.lo, b.hi)
                if G_tau is not None:
                    u[free] = G_tau @ tau - G_fix @ u[fixed]
            below, above = u < b.out_lo, u > b.out_hi
            if below.any() or above.any():  # a free variable crossed a bound: hold it there
                side[free & below] = -1.0
                side[free & above] = 1.0
                continue
            if G_fix is None and G_tau is not None:
                return u, side
            # multipliers: the cost gradient must point out of the box at held variables
            wrong = ((side * (self._P @ u + q)) > gtol) & b.free
            if not wrong.any():
                return u, side
            side[int(np.argmax(wrong * np.abs(self._P @ u + q)))] = 0.0
        return None

    def solve(self, tau, lower, upper, finish=None) -> AllocationResult:
        """Allocate tau (6) within per-actuator bounds (n each; lower == upper: stuck).

        ``finish``: optional u -> (commands, failed) filled into the result (used by
        :class:`ActuatorAllocator`).
        """
        t0 = time.perf_counter()
        tau, b = self._check(tau, lower, upper)
        q = -(self._BtW @ tau)
        with captured() as printed:
            if self._osqp_bounds_key == b.key:
                self._prob.update(q=q)
            else:
                self._prob.update(q=q, l=b.lo, u=b.hi)
                self._osqp_bounds_key = b.key
            x, status, iterations = self._osqp()
        at_bound = None
        if x is None or not np.isfinite(x).all():
            u = self._fallback.solve(tau, b.lo, b.hi).u
            status = f"{status} (pseudo-inverse used)"
        else:
            polished = self._polish(x, tau, q, b)
            if polished is None:
                u = np.minimum(np.maximum(x, b.lo), b.hi)
                status = f"{status} (not polished)"
            else:
                u, side = polished
                at_bound = (side != 0) & b.free
        result = self._report(u, tau, b, status, iterations, t0, finish, at_bound)
        return dataclasses.replace(result, messages=printed.text) if printed.text else result


ALLOCATORS = {"qp": QPAllocator, "pinv": PseudoInverseAllocator}
"""The allocators by name."""


class ActuatorAllocator:
    """Shares a desired body wrench among the actuators of an :class:`ActuatorSet`.

    The variables are the actuators' forces (module docstring): thrusts and, for fins,
    lift at the present surge speed through the water. Faults active at the given time
    hold their actuator at its stuck value. The result's ``commands`` are ready for
    :meth:`ActuatorSet.set_commands`: thrust (N) or rotor speed (rad/s) per thruster
    type, fin angle (rad) = lift / (lift_constant U^2).

    Args:
        actuators: the vehicle's ActuatorSet.
        method: "qp" (OSQP) or "pinv" (clipped pseudo-inverse).
        weights: per component X..N (default: actuators.toml [allocation].weights).
        effort: QP effort weight (default: [allocation].effort).
        min_fin_speed: m/s (default: [allocation].min_fin_speed).
    """

    def __init__(self, actuators: ActuatorSet, method: str = "qp", *, weights=None, effort=None,
                 min_fin_speed=None, **solver_options):
        if method not in ALLOCATORS:
            raise ConfigError(f"unknown allocator {method!r}; expected one of {list(ALLOCATORS)}", field="allocator")
        if actuators.n == 0:
            raise ConfigError(f"the vehicle has no actuators ({actuators.source} missing or empty)",
                              field="allocator")
        spec = actuators.allocation
        self.actuators = actuators
        self.method = method
        self.min_fin_speed = float(spec.min_fin_speed if min_fin_speed is None else min_fin_speed)
        fins = actuators.fins
        lift_cols = (np.vstack([np.array([f.lift_direction_b for f in fins]).T,
                                np.array([np.cross(f.r_b, f.lift_direction_b) for f in fins]).T])
                     if fins else np.zeros((6, 0)))
        self.B = np.hstack([actuators.B_thrusters, lift_cols])
        """6 x n: thrust columns, then fin-lift columns (1 N each)."""
        kwargs = dict(weights=spec.weights if weights is None else weights, names=actuators.names)
        if method == "qp":
            kwargs["effort"] = spec.effort if effort is None else effort
        self.solver = ALLOCATORS[method](self.B, **kwargs, **solver_options)
        self._t_lo = np.array([t.thrust_min for t in actuators.thrusters])
        self._t_hi = np.array([t.thrust_max for t in actuators.thrusters])
        self._f_kl = np.array([f.lift_constant for f in fins])
        self._f_max = np.array([min(f.angle_limit, f.stall_angle) for f in fins])
        self._f_lim = np.array([f.angle_limit for f in fins])
        self._n_fins = len(fins)
        self._no_gain = np.zeros(len(fins))
        self._rotor = np.array([t.type == "rotor" for t in actuators.thrusters], dtype=bool)
        self._k = np.array([t.rotor_constant or 1.0 for t in actuators.thrusters])

    def fin_gain(self, nu_r_b) -> np.ndarray:
        """Lift per radian of each fin (N/rad) at the surge speed through the water of nu_r_b."""
        U = float(nu_r_b[0])
        if U < self.min_fin_speed:
            return self._no_gain
        return self._f_kl * (U * U)

    def bounds(self, nu_r_b, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Per-variable bounds (N) at relative velocity nu_r_b and time t (faults applied)."""
        lo, hi = self._bounds(self.fin_gain(nu_r_b), self.actuators.stuck_at(t))
        return lo.copy(), hi.copy()

    def _bounds(self, gain, stuck) -> tuple[np.ndarray, np.ndarray]:
        if self._n_fins == 0 and not stuck:
            return self._t_lo, self._t_hi
        lo = np.concatenate([self._t_lo, -gain * self._f_max])
        hi = np.concatenate([self._t_hi, gain * self._f_max])
        nt = self.actuators.n_thrusters
        for i, value in stuck.items():
            if i < nt:
                lo[i] = hi[i] = self.actuators.thrusters[i].thrust_of(value)
            else:
                lo[i] = hi[i] = gain[i - nt] * value
        return lo, hi

    def commands_for(self, u, gain, stuck) -> np.ndarray:
        """Actuator commands (ActuatorSet order, command units) realising forces u."""
        nt = self.actuators.n_thrusters
        commands = np.empty(self.actuators.n)
        thrust = u[:nt]
        if self._rotor.any():
            commands[:nt] = np.where(self._rotor, np.sign(thrust) * np.sqrt(np.abs(thrust) / self._k), thrust)
        else:
            commands[:nt] = thrust
        if self._n_fins:
            positive = gain > 0
            angles = np.where(positive, u[nt:] / np.where(positive, gain, 1.0), 0.0)
            commands[nt:] = np.minimum(np.maximum(angles, -self._f_lim), self._f_lim)
        for i, value in stuck.items():
            commands[i] = value
        return commands

    def allocate(self, tau_b, nu_r_b=np.zeros(6), t: float = 0.0) -> AllocationResult:
        """Allocate tau_b (FRD, about the origin) at relative velocity nu_r_b and time t.

        The result's ``commands`` are ready for :meth:`ActuatorSet.set_commands`
        (failed actuators: their stuck value); ``failed`` names the failed ones.
        """
        gain = self.fin_gain(nu_r_b) if self._n_fins else self._no_gain
        act = self.actuators
        stuck = act.stuck_at(t) if act.faults else {}
        lo, hi = self._bounds(gain, stuck)
        failed = tuple(act.names[i] for i in sorted(stuck))

        def finish(u):
            return self.commands_for(u, gain, stuck), failed

        return self.solver.solve(tau_b, lo, hi, finish)
