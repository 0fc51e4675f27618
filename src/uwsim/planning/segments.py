"""Motions as concatenations of decoupling-vector-field segments, timed under the thrusters' limits.

A segment is the integral curve of a left-invariant vector field V (a body twist, FRD) from
a pose g0 = (R0, p0) at rest, s in [0, 1], reparametrized in time by a bang-bang s''(t)
with the seed's 0.9 s junctions (:mod:`uwsim.planning.time_law`). On SE(3) the integral
curve is the exponential g(s) = g0 exp(s V^) (seed 002 eqs. 1-2 with constant body
velocity V): R(s) = R0 exp(s Omega^), p(s) = p0 + R0 Jl(s Omega) s nu, Jl the left Jacobian
of SO(3). The body velocity is s'(t) V and the acceleration s''(t) V (Definition 4.1).

Each segment gets the shortest duration for which the inputs it needs (the inverse dynamics
of :mod:`uwsim.planning.dynamics`, allocated to the available thrusters) stay within the
thrust limits, with the commands that cancel the thrusters' first-order lag
(c = T + time_constant T') inside the limits too, within the rate limit, and with nothing
left in components no input acts on (beyond a parasitic tilt the righting moment takes,
when asked for). A segment that no duration makes feasible is refused with
:class:`PlanInfeasible`, naming the segment and by how much it falls short.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..dynamics.frames import euler_from_rotation, skew
from ..dynamics.params import VehicleParams
from .dynamics import WRENCH_NAMES, Actuation, allocate, largest_multiple, required_wrench
from .time_law import JUNCTION_S, PiecewiseLinearAcceleration, bang_bang


class PlanInfeasible(ConfigError):
    """No timing of a planned segment fits the vehicle's inputs; the message says which and by how much.

    A bad scenario (its [control.settings] ask for a motion the vehicle cannot make): the runner plans
    before the run starts, so ``uwsim run`` exits 2 with this one-line message."""

    def __init__(self, message: str, *, segment: str | None = None):
        self.segment = segment
        super().__init__(message, field="control.settings")


def so3_exp(omega: np.ndarray) -> np.ndarray:
    """exp(omega^) by Rodrigues' formula."""
    angle = float(np.linalg.norm(omega))
    K = skew(omega)
    if angle < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(angle) / angle * K + (1 - math.cos(angle)) / angle**2 * K @ K


def so3_left_jacobian(omega: np.ndarray) -> np.ndarray:
    """Jl(omega) = sum_k (omega^)^k / (k + 1)!: p(1) = Jl(Omega) nu for the twist (nu, Omega)."""
    angle = float(np.linalg.norm(omega))
    K = skew(omega)
    if angle < 1e-8:
        return np.eye(3) + K / 2
    return (np.eye(3) + (1 - math.cos(angle)) / angle**2 * K
            + (angle - math.sin(angle)) / angle**3 * K @ K)


@dataclass(frozen=True)
class Segment:
    """One decoupling-vector-field motion: ``twist_b`` (nu, Omega) covered over s in [0, 1] from
    (R0_nb, p0_n) at rest, timed by ``profile`` (s(t), t from 0 to its duration)."""

    name: str
    kind: str  # "pure", "axial", "coordinate"
    twist_b: np.ndarray
    R0_nb: np.ndarray
    p0_n: np.ndarray
    profile: PiecewiseLinearAcceleration

    @property
    def duration(self) -> float:
        return self.profile.duration

    def pose_at_s(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """(R_nb, p_n) at parameter s of the integral curve."""
        nu, om = self.twist_b[:3], self.twist_b[3:]
        return self.R0_nb @ so3_exp(s * om), self.p0_n + self.R0_nb @ so3_left_jacobian(s * om) @ (s * nu)

    def end_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.pose_at_s(1.0)

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(R_nb, p_n, nu_b, nu_dot_b) at time t from the segment's start."""
        s, sd, sdd = self.profile.evaluate(t)
        R, p = self.pose_at_s(float(s))
        return R, p, float(sd) * self.twist_b, float(sdd) * self.twist_b

    def retimed(self, duration: float) -> "Segment":
        return Segment(self.name, self.kind, self.twist_b, self.R0_nb, self.p0_n, bang_bang(duration))


@dataclass(frozen=True)
class Limits:
    """What a timing must respect beyond the thrust limits. residual_tolerance: largest wrench
    (N, N m) allowed in a component no input acts on; max_parasitic_tilt_deg: with a
    righting moment, an unactuated roll/pitch moment is accepted when the quasi-static tilt it
    causes, asin(|moment| / (z_GB W)), stays below this (0: not accepted)."""

    residual_tolerance: float = 0.5
    max_parasitic_tilt_deg: float = 0.0
    samples: int = 121
    longest_s: float = 600.0


@dataclass(frozen=True)
class InputProfile:
    """Inputs along a segment on a time grid: thrust (n_all) and buoyancy force, their rates,
    the lag-cancelling commands and the unactuated residual wrench."""

    t: np.ndarray
    inputs: np.ndarray  # (n, k) available inputs, in actuation.input_names() order
    rates: np.ndarray
    commands: np.ndarray
    residual: np.ndarray  # (n, 6)
    required: np.ndarray  # (n, 6)


def input_profile(seg: Segment, p: VehicleParams, act: Actuation, samples: int) -> InputProfile:
    """The inputs a segment needs (least-norm allocation) on ``samples`` times over its duration."""
    t = np.linspace(0.0, seg.duration, samples)
    req, inputs, resid = [], [], []
    for tk in t:
        R, _, nu, nu_dot = seg.state(tk)
        tau = required_wrench(p, R, nu, nu_dot)
        u, r = allocate(act.input_columns(R, p.r_b), tau)
        req.append(tau)
        inputs.append(u)
        resid.append(r)
    inputs = np.array(inputs)
    rates = np.gradient(inputs, t, axis=0)
    lag = np.append(act.time_constant[act.available], 0.0)[: inputs.shape[1]]
    return InputProfile(t, inputs, rates, inputs + lag * rates, np.array(resid), np.array(req))


def violations(seg: Segment, prof: InputProfile, p: VehicleParams, act: Actuation, lim: Limits) -> list[str]:
    """What this timing breaks, worst first (empty: feasible)."""
    found = []
    names = act.input_names()
    lo, hi = act.lower(), act.upper()
    over = np.maximum(prof.commands - hi, lo - prof.commands)
    k, j = np.unravel_index(int(np.argmax(over)), over.shape)
    if over[k, j] > 1e-9:
        tau = prof.required[k]
        share = largest_multiple(act.input_columns(seg.state(prof.t[k])[0], p.r_b), lo, hi, tau)
        rows = act.actuated_rows()
        need = ", ".join(f"{WRENCH_NAMES[r]} = {tau[r]:.1f}" for r in rows)
        short = (1 - share) * tau
        worst = rows[int(np.argmax(np.abs(short[rows])))]
        found.append((float(over[k, j]),
                      f"at t = {prof.t[k]:.2f} s of {seg.duration:.2f} s it needs ({need}) N, N m; "
                      f"{names[j]} would be commanded {prof.commands[k, j]:.1f} N against its limits "
                      f"[{lo[j]:.0f}, {hi[j]:.0f}] N (over by {over[k, j]:.1f} N); the available inputs "
                      f"({', '.join(names)}) give at most {100 * min(share, 1):.0f} % of that wrench "
                      f"(short by {abs(short[worst]):.1f} {'N' if worst < 3 else 'N m'} in {WRENCH_NAMES[worst]})"))
    rate_lim = np.append(act.rate_limit[act.available], np.inf)[: prof.rates.shape[1]]
    rate_over = np.abs(prof.rates) - rate_lim
    if rate_over.max() > 1e-9:
        k, j = np.unravel_index(int(np.argmax(rate_over)), rate_over.shape)
        found.append((float(rate_over[k, j]), f"{names[j]} would change at {abs(prof.rates[k, j]):.0f} N/s, "
                                              f"over its rate limit {rate_lim[j]:.0f} N/s"))
    righting = (p.r_g[2] - p.r_b[2]) * p.W
    for comp in sorted(set(range(6)) - set(act.actuated_rows())):
        r = np.abs(prof.residual[:, comp])
        k = int(np.argmax(r))
        if comp in (3, 4) and righting > 0 and lim.max_parasitic_tilt_deg > 0:
            tilt = math.degrees(math.asin(min(1.0, r[k] / righting)))
            if tilt > lim.max_parasitic_tilt_deg:
                found.append((tilt - lim.max_parasitic_tilt_deg,
                              f"its unactuated {WRENCH_NAMES[comp]} moment of {r[k]:.2f} N m would tilt the vehicle "
                              f"by about {tilt:.1f} deg against the righting moment (allowed "
                              f"{lim.max_parasitic_tilt_deg:.1f} deg)"))
        elif r[k] > lim.residual_tolerance:
            found.append((r[k] - lim.residual_tolerance,
                          f"it needs {WRENCH_NAMES[comp]} = {prof.residual[k, comp]:.2f} "
                          f"{'N' if comp < 3 else 'N m'} at t = {prof.t[k]:.2f} s, a component no available input "
                          f"acts on (tolerance {lim.residual_tolerance} {'N' if comp < 3 else 'N m'})"))
    return [msg for _, msg in sorted(found, key=lambda x: -x[0])]


def time_segment(seg: Segment, p: VehicleParams, act: Actuation, lim: Limits, index: int) -> Segment:
    """The segment with the shortest bang-bang duration (to 0.1 %) that breaks no limit."""
    def bad(duration):
        s = seg.retimed(duration)
        return violations(s, input_profile(s, p, act, lim.samples), p, act, lim)

    shortest = 3 * JUNCTION_S
    if not bad(shortest):
        return seg.retimed(shortest)
    lo, hi = shortest, 2 * shortest
    while bad(hi):
        lo, hi = hi, 2 * hi
        if hi > lim.longest_s:
            why = bad(lim.longest_s)
            raise PlanInfeasible(f"segment {index + 1} '{seg.name}' is infeasible at any duration up to "
                                 f"{lim.longest_s:.0f} s: " + "; ".join(why), segment=seg.name)
    while hi - lo > 1e-3 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if bad(mid) else (lo, mid)
    return seg.retimed(hi)


@dataclass
class DecouplingPlan:
    """Timed segments one after the other, each from rest to rest (seed 002 §4.2)."""

    segments: list[Segment]
    params: VehicleParams
    actuation: Actuation
    starts: list[float] = field(default_factory=list)

    def __post_init__(self):
        self.starts = list(np.cumsum([0.0] + [s.duration for s in self.segments])[:-1])

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments))

    def segment_table(self) -> list[dict]:
        return [{"name": s.name, "kind": s.kind, "start_s": t0, "duration_s": s.duration,
                 "twist_b": s.twist_b.tolist()} for s, t0 in zip(self.segments, self.starts)]

    def _locate(self, t: float) -> tuple[Segment, float]:
        i = int(np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.segments) - 1))
        return self.segments[i], min(max(t - self.starts[i], 0.0), self.segments[i].duration)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(eta_n, nu_b) the plan prescribes at time t (the final pose at rest after the end)."""
        seg, tl = self._locate(t)
        R, p, nu, _ = seg.state(tl)
        return np.concatenate([p, euler_from_rotation(R)]), nu

    def inputs(self, t: float) -> np.ndarray:
        """Available inputs (thrusts N, then buoyancy N) the plan prescribes at time t."""
        seg, tl = self._locate(t)
        R, _, nu, nu_dot = seg.state(tl)
        u, _ = allocate(self.actuation.input_columns(R, self.params.r_b),
                        required_wrench(self.params, R, nu, nu_dot))
        return u

    def input_rates(self, t: float, dt: float = 1e-5) -> np.ndarray:
        seg, tl = self._locate(t)
        a, b = max(tl - dt, 0.0), min(tl + dt, seg.duration)
        return (self._inputs_in(seg, b) - self._inputs_in(seg, a)) / max(b - a, 1e-12)

    def _inputs_in(self, seg: Segment, tl: float) -> np.ndarray:
        R, _, nu, nu_dot = seg.state(tl)
        return allocate(self.actuation.input_columns(R, self.params.r_b),
                        required_wrench(self.params, R, nu, nu_dot))[0]


def plan_segments(specs: list[tuple[str, str, np.ndarray]], eta0_n: np.ndarray, p: VehicleParams,
                  act: Actuation, lim: Limits = Limits()) -> DecouplingPlan:
    """Chain (name, kind, twist_b) specs from eta0 at rest, each timed as fast as the inputs allow."""
    from ..dynamics.frames import rotation_from_euler

    R, pos = rotation_from_euler(*eta0_n[3:]), np.asarray(eta0_n[:3], float)
    timed = []
    for i, (name, kind, twist) in enumerate(specs):
        seg = Segment(name, kind, np.asarray(twist, float), R, pos, bang_bang(3 * JUNCTION_S))
        seg = time_segment(seg, p, act, lim, i)
        timed.append(seg)
        R, pos = seg.end_pose()
    return DecouplingPlan(timed, p, act)
