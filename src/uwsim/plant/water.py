"""The water engine: Fossen's hydrodynamics inside MuJoCo's passive-force callback.

How the water enters MuJoCo (the README's section of that name has the measurements):
inside the passive callback, where ``qvel``, ``xmat`` and the joint-space inertia
``d.M`` are current,

1. ``T^T M_A T`` is added to the free joint's 6x6 block of ``d.M`` and the matrix is
   re-factored (``mj_factorM``), so MuJoCo's own solver integrates
   ``(M_RB + M_A) nu'`` for any symmetric M_A: exact, not lagged;
2. the velocity-dependent water forces (C_A, damping, buoyancy, current,
   Froude-Krylov) and the commanded wrench are added to ``qfrc_passive``.

Both are one CasADi Function (:mod:`uwsim.plant.water_kernel`, from the force terms of
:mod:`uwsim.dynamics.terms`), run one of two ways:

* compiled (:mod:`uwsim.plant.native`: that Function as generated C) for a
  :class:`~uwsim.dynamics.currents.ConstantCurrent` or a :class:`~uwsim.dynamics.currents.GaussMarkovCurrent`;
  for the latter the Python side keeps the random generator and, before each
  ``mj_step``, hands the C context the samples of every segment that the step's stages
  (times t to t + dt) fall in;
* in Python (the same Function evaluated in place on numpy buffers, the current
  evaluated in Python): any current, the only path for a
  :class:`~uwsim.dynamics.currents.FieldCurrent` or any other model (arbitrary Python
  functions of time and position).

The callback is global to the process, so the engine installs its own only while its
Simulator steps (:meth:`WaterEngine.installed`) and puts back whatever was there
before: several simulators, and any other MuJoCo use, coexist in one process. A
callback never raises (that would abort MuJoCo): failures are kept and raised after
the step by :meth:`WaterEngine.check_health`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..dynamics import frames, terms
from ..dynamics.currents import ConstantCurrent, CurrentModel, FieldCurrent, GaussMarkovCurrent
from ..errors import ConfigError, SimulationDiverged
from .mjutil import water_callback
from .native import NativeHydro, NativeUnavailable
from ..dynamics.numeric import BufferedFunction
from ..dynamics.params import VehicleParams
from .water_kernel import relative_velocity_function, water_function

_BAD_STATE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                       mujoco.mjtWarning.mjWARN_BADQACC)


def free_joint_inertia_index(model: mujoco.MjModel, dof_adr: int) -> np.ndarray:
    """Entries of the free joint's lower 6x6 triangle (row by row) inside the sparse ``d.M``."""
    out = []
    for i in range(6):
        start, nnz = model.M_rowadr[dof_adr + i], model.M_rownnz[dof_adr + i]
        cols = list(model.M_colind[start:start + nnz])
        out.extend(start + cols.index(dof_adr + j) for j in range(i + 1))
    return np.array(out)


class WaterEngine:
    """The water callback of one vehicle body: compiled or Python, installed while stepping.

    Args:
        model, data: the Simulator's MjModel and MjData.
        params: the vehicle's parameters.
        body_id, dof_adr: the vehicle body and its free joint's first dof.
        current: the current model.
        max_speed: a |qvel| entry at or above this (or not finite) is a divergence.
        native: None (compiled when the current allows it and the C builds), True
            (required: ConfigError otherwise) or False (Python); see ``Simulator``.
        vehicle: the vehicle's name, for messages.

    :attr:`tau_b` is the wrench (FRD, about the origin) the callback applies with the
    water: write it through :meth:`hold_wrench`.
    """

    def __init__(self, model, data, params: VehicleParams, *, body_id: int, dof_adr: int,
                 current: CurrentModel, max_speed: float, native: bool | None, vehicle: str):
        self.model, self.data, self.params = model, data, params
        self.current, self.max_speed, self.vehicle = current, float(max_speed), vehicle
        a = dof_adr
        self._qvel = data.qvel[a:a + 6]
        self._qfrc_passive = data.qfrc_passive[a:a + 6]
        self._xmat = data.xmat[body_id]
        self._xpos = data.xpos[body_id]
        self._M = data.M
        self._M_index = free_joint_inertia_index(model, a)
        self.tau_b = np.zeros(6)
        self._theta = terms.pack_parameters(params)
        still = isinstance(current, ConstantCurrent)
        self._kernel = BufferedFunction(water_function(accelerating=not still),
                                        bind={0: self._qvel, 1: self._xmat, 4: self.tau_b, 5: self._theta})
        self._v_c_in, self._a_c_in = self._kernel.inputs[2], self._kernel.inputs[3]
        self._qfrc_out, self._K_out = self._kernel.outputs
        self._nu_r_fn = BufferedFunction(relative_velocity_function(), bind={0: self._qvel, 1: self._xmat})
        self.native_hydro, self.native_reason = self._make_native(native)
        self.failure: BaseException | None = None
        self._bad_state_stats = [data.warning[i] for i in _BAD_STATE_WARNINGS]  # views into data

    def _make_native(self, choice: bool | None) -> tuple[NativeHydro | None, str | None]:
        """The compiled water callback, or None and the reason (see ``native`` in the class doc)."""
        if choice is False:
            return None, "native=False was asked for"
        current = self.current
        if isinstance(current, ConstantCurrent):
            kind = {"v_c_n": current.v_c_n}
        elif type(current) is GaussMarkovCurrent:
            kind = {"gauss_markov": current}
        else:
            kind = None
            what = ("a FieldCurrent is arbitrary Python code of time and position"
                    if isinstance(current, FieldCurrent) else
                    f"{type(current).__name__} is not one of them (a subclass may change the equations)")
            reason = (f"the compiled callback handles a ConstantCurrent or a GaussMarkovCurrent only: "
                      f"{what} ({current!r}); it runs the Python callback")
        if kind is not None:
            try:
                native = NativeHydro(self.model, self.data, self.params, qvel=self._qvel, xmat=self._xmat,
                                     qfrc_passive=self._qfrc_passive, M_index=self._M_index,
                                     max_speed=self.max_speed, **kind)
                return native, None
            except NativeUnavailable as exc:
                reason = str(exc)
        if choice:
            raise ConfigError(f"compiled hydrodynamics unavailable: {reason}", field="native")
        return None, reason

    # ---------------------------------------------------------------- state
    @property
    def native(self) -> bool:
        """True when the callback runs compiled."""
        return self.native_hydro is not None

    def reset(self) -> None:
        """Forget failures and handed-over samples (the current restarted); baseline the warnings."""
        self.failure = None
        if self.native_hydro is not None:
            self.native_hydro.set_body_wrench(self.tau_b)
            self.native_hydro.clear_failure()
            self.native_hydro.forget_samples()
        self._bad_state0 = self._bad_state_warnings()

    def hold_wrench(self, tau_b: np.ndarray) -> None:
        """Apply tau_b (FRD, about the origin) with the water from the next callback on."""
        self.tau_b[:] = tau_b
        if self.native_hydro is not None:
            self.native_hydro.set_body_wrench(self.tau_b)

    def current_velocity_n(self) -> np.ndarray:
        """The water velocity (m/s, NED) at the body origin now."""
        return np.asarray(self.current.velocity(self.data.time, frames.vector_frd_from_flu(self._xpos)),
                          dtype=float)

    def relative_velocity(self) -> np.ndarray:
        """nu_r (FRD) from the MuJoCo state now (no Euler-angle round trip)."""
        return self.flow()[0]

    def flow(self) -> tuple[np.ndarray, np.ndarray]:
        """(nu_r (FRD), the water velocity at the body origin (m/s, NED)) now, the current evaluated once."""
        v_c_n = self.current_velocity_n()
        self._nu_r_fn.inputs[2][:] = v_c_n
        self._nu_r_fn.evaluate()
        return self._nu_r_fn.outputs[0].copy(), v_c_n

    # ------------------------------------------------------------- stepping
    def installed(self):
        """A context within which MuJoCo's passive callback is this engine's."""
        if self.native_hydro is not None:
            return self.native_hydro.installed()
        return water_callback(self.data, self._passive)

    @property
    def failed(self) -> bool:
        """True once a callback failed (the steps since were without water)."""
        return self.failure is not None or (self.native_hydro is not None and self.native_hydro.failed)

    def step(self, n: int) -> None:
        """n plain ``mj_step`` with the water (stops at the first failure)."""
        if self.native_hydro is not None:
            with self.installed():
                self.run_native(n)
            return
        m, d = self.model, self.data
        with self.installed():
            for _ in range(n):
                mujoco.mj_step(m, d)
                if self.failure is not None:
                    break

    def run_native(self, n: int, actuators=None) -> None:
        """n compiled steps, the loop in C (:meth:`NativeHydro.run`; inside :meth:`installed`).

        With ``actuators`` (a :class:`uwsim.plant.native.NativeActuators`) each step first
        advances them and holds their user's body wrench plus theirs. In a Gauss-Markov current the
        C loop returns before a step whose samples are not handed over; they are handed over
        here and the loop goes on. A step from t calls the callback at times within [t, t + dt]
        (RK4: t, t + dt/2, t + dt/2, t + dt); the samples handed over serve t / P in [lo, hi).
        The same floating-point t / P decides in C and in Python, so a step is handed over
        whatever its stages need (one segment to spare at the top), straddling a sample time
        or several.
        """
        native, d = self.native_hydro, self.data
        done = native.run(n, actuators)
        while done < n and not native.failed:
            t = d.time
            try:
                native.hand_over(t, t + float(self.model.opt.timestep))
            except Exception as exc:  # as the Python callback's: raised by check_health
                self.failure = exc
                return
            done += native.run(n - done, actuators)

    def prepare(self, t_last_offset: float) -> bool:
        """Before a single compiled step (offset dt) or forward (0): hand Gauss-Markov segments over.

        Returns False (the failure kept) when the current refuses; True otherwise.
        """
        native = self.native_hydro
        if native is None or native.gauss_markov is None:
            return True
        t = float(self.data.time)
        P = native.sample_period
        lo, hi = native.window
        if lo <= t / P and (t + t_last_offset) / P < hi:
            return True
        try:
            native.hand_over(t, t + t_last_offset)
            return True
        except Exception as exc:
            self.failure = exc
            return False

    # -------------------------------------------------------- the callback
    def _passive(self, m, d):
        """MuJoCo passive callback (Python path): never raises (an exception would abort MuJoCo)."""
        if d is not self.data or self.failure is not None:
            return
        try:
            self._apply_water(m, d)
        except Exception as exc:  # raised by check_health
            self.failure = exc

    def _apply_water(self, m, d):
        qvel = self._qvel
        if not np.abs(qvel).max() < self.max_speed:  # also catches NaN
            self.failure = self._diverged(float(d.time), qvel)
            return
        t, p_n = d.time, frames.vector_frd_from_flu(self._xpos)
        self._v_c_in[:] = self.current.velocity(t, p_n)
        self._a_c_in[:] = self.current.acceleration(t, p_n)
        self._kernel.evaluate()
        self._qfrc_passive += self._qfrc_out
        self._M[self._M_index] += self._K_out
        mujoco.mj_factorM(m, d)

    # --------------------------------------------------------------- health
    def _diverged(self, t: float, qvel: np.ndarray) -> SimulationDiverged:
        """The error for a qvel found at time t beyond max_speed or not finite."""
        return SimulationDiverged(
            f"vehicle '{self.vehicle}' diverged at t = {t:.4f} s: "
            f"qvel = {np.round(qvel, 3).tolist()} exceeds max_speed = {self.max_speed} or is not finite",
            time=t,
        )

    def _bad_state_warnings(self) -> int:
        """MuJoCo's count of bad qpos/qvel/qacc events (each resets the state)."""
        return sum([w.number for w in self._bad_state_stats])

    def check_health(self) -> None:
        """Raise SimulationDiverged for a failure found in the steps so far (and keep it)."""
        native = self.native_hydro
        if self.failure is None:
            if native is not None and native.failed:
                if native.segment_missing:  # a hand-over bug, never a divergence
                    self.failure = RuntimeError(
                        f"the compiled callback found no Gauss-Markov segment for t = {native.failure[0]!r} s "
                        f"(samples handed over for t / P in {native.window})")
                else:
                    self.failure = self._diverged(*native.failure)
            elif self._bad_state_warnings() > self._bad_state0:
                time = float(self.data.time)
                self.failure = SimulationDiverged(
                    f"MuJoCo found a non-finite or huge position, velocity or acceleration near "
                    f"t = {time:.4f} s and reset the state; the run diverged", time=time)
            else:
                return  # healthy: the usual case
        failure = self.failure
        if isinstance(failure, SimulationDiverged):
            raise failure
        time = float(self.data.time)
        raise SimulationDiverged(
            f"hydrodynamics failed at t = {time:.4f} s: {type(failure).__name__}: {failure}",
            time=time,
        ) from failure
