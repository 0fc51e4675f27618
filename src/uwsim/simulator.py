"""The Simulator: one vehicle in MuJoCo with Fossen's hydrodynamics added exactly.

How the water enters MuJoCo (the README's section of that name has the measurements):
inside MuJoCo's passive-force callback, where ``qvel``, ``xmat`` and the
joint-space inertia ``d.M`` are current,

1. ``T^T M_A T`` is added to the free joint's 6x6 block of ``d.M`` and the matrix
   is re-factored (``mj_factorM``), so MuJoCo's own solver integrates
   ``(M_RB + M_A) nu'`` for any symmetric M_A: exact, not lagged;
2. the velocity-dependent water forces (C_A, damping, buoyancy, current,
   Froude-Krylov) and the commanded wrench are added to ``qfrc_passive``, with
   the term ``M_A [omega x v, 0]`` that comes from writing ``M_A nu'`` in the
   free joint's coordinates (``nu = T qvel``, ``nu' = T qacc + [-omega x v, 0]``).

MuJoCo applies gravity to the rigid body; uwsim applies everything else.

The callback is global to the process, so a Simulator installs its own only
while it steps and puts back whatever was there before: several simulators,
and any other MuJoCo use, coexist in one process.

With a :class:`~uwsim.currents.ConstantCurrent` or a
:class:`~uwsim.currents.GaussMarkovCurrent` the callback runs compiled
(``uwsim.native``, the same equations in C, well under a microsecond a call
instead of tens); the Python callback below is the reference and the fallback,
and the only path for a :class:`~uwsim.currents.FieldCurrent` or any other
current model (arbitrary Python functions of time and position). For a
Gauss-Markov current the Python side keeps the random generator: before each
``mj_step`` it makes sure the C context holds the samples of every segment that
the step's stages (times t to t + dt) fall in, and the C code picks the segment
by the stage's ``d->time``.

Actuators (:mod:`uwsim.actuators`, :mod:`uwsim.allocation`): once a command, a
desired wrench or a fault has been given, each physics step first advances the
thrusters and fins over dt in Python, computes their wrench from their new states
and the vehicle's velocity through the water at the step's start (fins: lift and
drag from the flow), and holds the sum of the user's body wrench and that actuator
wrench over the step (zero-order hold); the callback, compiled or not, sees that
sum. Until then the vehicle is driven by the body wrench alone, exactly as without
actuators.
"""

from __future__ import annotations

import os
from numbers import Integral

import mujoco
import numpy as np

from . import frames, hydro
from .actuators import ActuatorSet, ActuatorState, load_actuators
from .allocation import ALLOCATORS, ActuatorAllocator, AllocationResult
from .catalog import vehicle_dir
from .currents import ConstantCurrent, CurrentModel, FieldCurrent, GaussMarkovCurrent, as_current
from .config import real_array, real_number
from .errors import ConfigError, SimulationDiverged
from .mjutil import compile_model, water_callback
from .native import NativeHydro, NativeUnavailable
from .params import VehicleParams, load_params
from .pointmass import is_point_mass

INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}
"""MuJoCo's integrators by their MJCF names."""

_RIGID_BODY_FIELDS = ("mass", "r_g", "I_g")
_BAD_STATE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                       mujoco.mjtWarning.mjWARN_BADQACC)


def _name(value, field: str) -> str:
    """A name argument (a str), or a ConfigError naming ``field``."""
    if not isinstance(value, str):
        raise ConfigError(f"expected a name (str), found {type(value).__name__} {value!r}", field=field)
    return value


def _count(value, field: str) -> int:
    """A non-negative integer argument (bool refused), or a ConfigError naming ``field``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral) or value < 0:
        raise ConfigError(f"must be a non-negative integer, found {value!r}", field=field)
    return int(value)


class Simulator:
    """One underwater vehicle in MuJoCo with exact Fossen hydrodynamics.

    Args:
        vehicle: a vehicle name (``uwsim.catalog.vehicle_names()``: the shipped ones and
            those in ``UWSIM_VEHICLE_PATH``) or the path of a vehicle folder ("./my_auv").
        dt: physics time step (s).
        integrator: MuJoCo's name: "Euler" (semi-implicit), "RK4", "implicitfast" or "implicit".
        current: None (still water), a constant NED water velocity (3-vector, m/s)
            or a :class:`uwsim.currents.CurrentModel`.
        seed: seed of every random process in the run (currents); same seed, same run.
        overrides: parameter changes, e.g. ``{"D_l": np.zeros((6, 6))}``; keys are
            :class:`uwsim.params.VehicleParams` fields. Rigid-body ones (mass, r_g,
            I_g) are written into the MuJoCo model.
        max_speed: a linear (m/s) or angular (rad/s) speed above this stops the
            run with :class:`SimulationDiverged`.
        xml: optional MJCF text of a composed scene containing the vehicle body
            (default: the vehicle's ``scene.xml``).
        native: run the water callback compiled (:mod:`uwsim.native`). None: when
            the current is a :class:`uwsim.currents.ConstantCurrent` or a
            :class:`uwsim.currents.GaussMarkovCurrent` (that class itself, not a
            subclass) and the C code builds here, else Python (``native_reason``
            says why: a :class:`uwsim.currents.FieldCurrent` or any other model is
            arbitrary Python code of time and position); True: required,
            ConfigError with the reason otherwise; False: Python. Both paths give
            the same run to round-off, and the same current for the same seed.

    Conventions (Fossen): ``eta = [x, y, z, phi, theta, psi]`` is the NED position (m)
    of the body origin and ZYX Euler angles (rad); ``nu = [u, v, w, p, q, r]`` is the
    body-frame (FRD) velocity (m/s, rad/s); wrenches are FRD [N, N m] about the origin.

    Actuators (from ``models/<vehicle>/actuators.toml``): :attr:`actuators` lists them
    (``sim.actuators.names``: thrusters, then fins, in file order). Drive them with
    :meth:`set_actuator_commands` (thrust N or rotor speed rad/s per thruster type, fin
    angle rad) or :meth:`set_desired_wrench` (through an allocator); read them back with
    :meth:`actuator_state`, :attr:`thrusts`, :attr:`fin_angles`, :attr:`actuator_wrench`;
    break them with :meth:`set_fault`. The held body wrench of :meth:`apply_body_wrench`
    adds to theirs.
    """

    def __init__(
        self,
        vehicle: str = "lauv",
        *,
        dt: float = 0.005,
        integrator: str = "RK4",
        current=None,
        seed: int = 0,
        overrides: dict | None = None,
        max_speed: float = 100.0,
        xml: str | None = None,
        native: bool | None = None,
    ):
        vehicle = str(vehicle) if isinstance(vehicle, os.PathLike) else vehicle
        folder = vehicle_dir(_name(vehicle, "vehicle"))  # raises UnknownVehicleError
        dt = real_number(dt, "dt", positive=True)
        if _name(integrator, "integrator") not in INTEGRATORS:
            raise ConfigError(f"unknown integrator {integrator!r}; expected one of {list(INTEGRATORS)}",
                              field="integrator")
        seed = _count(seed, "seed")
        max_speed = real_number(max_speed, "max_speed", positive=True)
        if not (native is None or isinstance(native, bool)):
            raise ConfigError(f"must be None, True or False, found {native!r}", field="native")
        if overrides is not None and not isinstance(overrides, dict):
            raise ConfigError(f"expected a dict of parameter changes, found {type(overrides).__name__} "
                              f"{overrides!r}", field="overrides")
        if xml is not None and not isinstance(xml, str):
            raise ConfigError(f"expected MJCF text (str), found {type(xml).__name__}", field="xml")
        if current is not None and not isinstance(current, CurrentModel):
            current = real_array(current, (3,), "current")

        params = load_params(vehicle)
        if is_point_mass(vehicle):
            raise ConfigError("this folder declares the point-mass model: build it with "
                              "uwsim.pointmass.PointMassSimulator (or make_plant)",
                              file=str(vehicle_dir(vehicle) / "hydrodynamics.toml"), field="vehicle.model")
        if overrides:
            params = params.replace(**overrides)
        self.params: VehicleParams = params
        self.vehicle = vehicle
        self.current: CurrentModel = as_current(current)
        self.seed = int(seed)
        self.max_speed = float(max_speed)

        if xml is None:
            self.model = compile_model(path=str(folder / "scene.xml"))
        else:
            self.model = compile_model(xml=xml)
        self.model.opt.timestep = float(dt)
        self.model.opt.integrator = INTEGRATORS[integrator]
        self.integrator = integrator
        self._bind_vehicle()
        self._write_rigid_body(overrides or {})
        self.data = mujoco.MjData(self.model)
        self._bind_views()
        self.actuators: ActuatorSet = load_actuators(folder, self.model, self.params.body, self.params.rho)
        self._allocators: dict[str, ActuatorAllocator] = {}
        self._actuators_on = False
        self._fin_base_quats = np.array([self.model.geom_quat[f.geom_id].copy() if f.geom_id >= 0
                                         else np.array([1.0, 0.0, 0.0, 0.0]) for f in self.actuators.fins])
        self._native, self.native_reason = self._make_native(native)
        self._tau_cmd_b = np.zeros(6)
        self._tau_total_b = np.zeros(6)  # body wrench + actuator wrench: what the callback applies
        self._v_c_mj = (frames.S3 * np.asarray(self.current.v_c_n, dtype=float)
                        if isinstance(self.current, ConstantCurrent) else None)
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _bind_vehicle(self):
        m = self.model
        self._body_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.params.body)
        if self._body_id < 0:
            raise ConfigError(f"vehicle body '{self.params.body}' not in the MuJoCo model", field="xml")
        jnt = m.body_jntadr[self._body_id]
        if m.body_jntnum[self._body_id] != 1 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError(f"body '{self.params.body}' must have exactly one free joint", field="xml")
        self._qpos_adr = int(m.jnt_qposadr[jnt])
        self._dof_adr = int(m.jnt_dofadr[jnt])
        if m.body_simple[self._body_id] != 0:
            raise ConfigError(f"body '{self.params.body}' needs simple=\"false\"", field="xml")
        if m.opt.density != 0 or m.opt.viscosity != 0:
            raise ConfigError("the scene enables MuJoCo's fluid model (option density/viscosity); "
                              "uwsim adds the water itself: set both to 0", field="xml")
        # entries of the free joint's lower-triangular 6x6 block inside the sparse d.M
        a = self._dof_adr
        flat_M, flat_K = [], []
        for i in range(6):
            start, nnz = m.M_rowadr[a + i], m.M_rownnz[a + i]
            cols = list(m.M_colind[start:start + nnz])
            for j in range(i + 1):
                flat_M.append(start + cols.index(a + j))
                flat_K.append(6 * i + j)
        self._M_index = np.array(flat_M)
        self._K_index = np.array(flat_K)
        self._M_A_flu = frames.matrix6_flu_from_frd(self.params.M_A)

    def _write_rigid_body(self, overrides: dict):
        """Put overridden rigid-body parameters into the MuJoCo model (it owns them)."""
        if not any(k in overrides for k in _RIGID_BODY_FIELDS):
            return
        p, b, m = self.params, self._body_id, self.model
        m.body_mass[b] = p.mass
        m.body_ipos[b] = frames.vector_flu_from_frd(p.r_g)
        S = np.diag(frames.S3)
        evals, evecs = np.linalg.eigh(S @ p.I_g @ S)
        if np.linalg.det(evecs) < 0:
            evecs[:, 0] *= -1
        m.body_inertia[b] = evals
        m.body_iquat[b] = frames.quat_from_rotation(evecs)

    def _bind_views(self):
        d, b, a = self.data, self._body_id, self._dof_adr
        self._qvel = d.qvel[a:a + 6]
        self._qfrc_passive = d.qfrc_passive[a:a + 6]
        self._xmat = d.xmat[b]
        self._xpos = d.xpos[b]
        self._M = d.M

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
                native = NativeHydro(
                    self.model, self.data, self.params,
                    qvel=self._qvel, xmat=self._xmat, qfrc_passive=self._qfrc_passive,
                    M_index=self._M_index, K_index=self._K_index,
                    max_speed=self.max_speed, **kind,
                )
                return native, None
            except NativeUnavailable as exc:
                reason = str(exc)
        if choice:
            raise ConfigError(f"compiled hydrodynamics unavailable: {reason}", field="native")
        return None, reason

    # ------------------------------------------------------------ public API
    def reset(self, eta=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), nu=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)) -> None:
        """Restart at time 0 with pose ``eta`` (NED, rad) and body velocity ``nu`` (FRD).

        Also clears the commanded wrench and the actuator commands and states (scheduled
        faults are kept) and restarts the current's random processes from the seed.
        """
        eta_n = real_array(eta, (6,), "eta")
        nu_b = real_array(nu, (6,), "nu")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        qpos = frames.qpos_from_eta(eta_n)
        d.qpos[self._qpos_adr:self._qpos_adr + 7] = qpos
        R_mj = frames.rotation_from_quat(qpos[3:])
        d.qvel[self._dof_adr:self._dof_adr + 6] = frames.qvel_from_nu(nu_b, R_mj)
        self._tau_cmd_b[:] = 0.0
        self._tau_total_b[:] = 0.0
        self.actuators.reset()
        self._actuators_on = bool(self.actuators.faults)
        self._show_fins()
        self.current.reset(np.random.default_rng(self.seed))
        self._failure: BaseException | None = None
        if self._native is not None:
            self._native.set_body_wrench(self._tau_total_b)
            self._native.clear_failure()
            self._native.forget_samples()  # the current restarted: hand its segments over anew
        self._warnings0 = self._warning_counts()
        self._bad_state0 = self._bad_state_warnings()
        self.forward()

    def apply_body_wrench(self, tau) -> None:
        """Hold a wrench tau = [X, Y, Z, K, M, N] (N, N m; FRD, about the body origin) until changed."""
        self._tau_cmd_b[:] = real_array(tau, (6,), "tau")
        self._hold_total_wrench()

    def _hold_total_wrench(self) -> None:
        """The callback's wrench: the body wrench plus the actuator wrench of the last step."""
        if self._actuators_on:
            np.add(self._tau_cmd_b, self.actuators.wrench_b, out=self._tau_total_b)
        else:
            self._tau_total_b[:] = self._tau_cmd_b
        if self._native is not None:
            self._native.set_body_wrench(self._tau_total_b)

    # ------------------------------------------------------------- actuators
    def set_actuator_commands(self, values) -> None:
        """Command the actuators until changed.

        ``values``: an array in :attr:`actuators` ``.names`` order, or a dict by name (the
        others keep their commands). Units: thrust (N) for a thruster of type "thrust",
        rotor speed (rad/s) for type "rotor", angle (rad) for a fin. Commands beyond an
        actuator's limits are saturated by its model. From now on every physics step
        advances the actuators and applies their wrench.
        """
        if self.actuators.n == 0:
            raise ConfigError(f"vehicle '{self.vehicle}' has no actuators ({self.actuators.source})",
                              field="commands")
        self.actuators.set_commands(values)
        self._actuators_on = True

    def set_desired_wrench(self, tau_b, allocator: str = "qp") -> AllocationResult:
        """Allocate a desired body wrench (FRD, about the origin) to the actuators now.

        ``allocator``: "qp" (OSQP, bounded, warm-started) or "pinv" (clipped
        pseudo-inverse). The allocation uses the present velocity through the water (fin
        authority grows with speed squared) and the faults active now; its commands are
        held until the next call (call it at each control step). Returns the allocator's
        report: achieved wrench, components not met, lost degrees of freedom.
        """
        tau = real_array(tau_b, (6,), "tau")
        result = self.allocator(allocator).allocate(tau, self._nu_r_now(), self.time)
        self.set_actuator_commands(result.commands)
        return result

    def allocator(self, method: str = "qp") -> ActuatorAllocator:
        """The allocator :meth:`set_desired_wrench` uses for ``method`` (built once)."""
        if _name(method, "allocator") not in ALLOCATORS:
            raise ConfigError(f"unknown allocator {method!r}; expected one of {list(ALLOCATORS)}",
                              field="allocator")
        if method not in self._allocators:
            self._allocators[method] = ActuatorAllocator(self.actuators, method)
        return self._allocators[method]

    def set_fault(self, name: str, value: float = 0.0, time: float = 0.0) -> None:
        """From ``time`` (s) on, actuator ``name`` is stuck at ``value``.

        Units as its commands: thrust (N) or rotor speed (rad/s) for thrusters, angle (rad)
        for fins; ``value=0`` is a dead actuator. The allocators see the fault from its time on.
        """
        self.actuators.set_fault(_name(name, "name"), real_number(value, "value"),
                                 real_number(time, "time", non_negative=True))
        self._actuators_on = True

    def clear_faults(self, name: str | None = None) -> None:
        """Repair one actuator (by name) or all."""
        self.actuators.clear_faults(name)

    def actuator_state(self) -> ActuatorState:
        """Commands, actual outputs, thrusts (N), fin angles (rad) and the applied actuator wrench."""
        return self.actuators.state(self.time)

    @property
    def thrusts(self) -> np.ndarray:
        """Actual thrust of each thruster (N), in thruster order."""
        return self.actuators.thrust

    @property
    def fin_angles(self) -> np.ndarray:
        """Actual angle of each fin (rad), in fin order."""
        return self.actuators.fin_angles

    @property
    def actuator_wrench(self) -> np.ndarray:
        """Actuator wrench (FRD, about the origin) applied over the last physics step."""
        return self.actuators.wrench_b if self._actuators_on else np.zeros(6)

    @property
    def applied_wrench(self) -> np.ndarray:
        """Body wrench plus actuator wrench: everything commanded that acts on the vehicle now."""
        return self._tau_total_b.copy()

    def _nu_r_now(self) -> np.ndarray:
        """nu_r (FRD) from the MuJoCo state, without the Euler-angle round trip.

        In MuJoCo's frames v_r (FLU) = R_mj^T (v_mj - S v_c_n), with the water velocity
        at the body origin now.
        """
        R_mj = self._xmat.reshape(3, 3)
        qvel = self._qvel
        if isinstance(self.current, ConstantCurrent):
            v_c_mj = self._v_c_mj
        else:
            v_c_n = self.current.velocity(self.data.time, frames.S3 * self._xpos)
            v_c_mj = frames.S3 * np.asarray(v_c_n, dtype=float)
        nu_r = np.empty(6)
        nu_r[:3] = frames.S3 * (R_mj.T @ (qvel[:3] - v_c_mj))
        nu_r[3:] = frames.S3 * qvel[3:]
        return nu_r

    def _show_fins(self) -> None:
        """Turn the fins' visual geoms to their angles (appearance only)."""
        if self.actuators.n_fins:
            self.actuators.fin_geom_quats(self.model, self._fin_base_quats)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps of ``dt``; raises SimulationDiverged if the state runs away."""
        n = _count(n, "n")
        m, d = self.model, self.data
        if self._actuators_on:
            self._step_with_actuators(n)
            self._check_health()
            return
        with self._water_installed():
            if self._native is None:
                for _ in range(n):
                    mujoco.mj_step(m, d)
                    if self._failure is not None:
                        break
            elif self._native.gauss_markov is None:
                native = self._native
                for _ in range(n):
                    mujoco.mj_step(m, d)
                    if native.failed:
                        break
            else:
                self._step_native_gauss_markov(n)
        self._check_health()

    def _step_native_gauss_markov(self, n: int) -> None:
        """n compiled steps in a Gauss-Markov current: hand segments over when a step needs them.

        A step from t calls the callback at times within [t, t + dt] (RK4: t, t + dt/2,
        t + dt/2, t + dt); the samples handed over serve t / P in [lo, hi). The same
        floating-point t / P decides here and in C, so a step is handed over whatever
        its stages need (one segment to spare at the top), straddling a sample time
        or several.
        """
        m, d, native = self.model, self.data, self._native
        h, P = self.dt, native.sample_period
        lo, hi = native.window
        for _ in range(n):
            t = d.time
            if not (lo <= t / P and (t + h) / P < hi):
                try:
                    lo, hi = native.hand_over(t, t + h)
                except Exception as exc:  # as the Python callback's: handed to _check_health
                    self._failure = exc
                    break
            mujoco.mj_step(m, d)
            if native.failed:
                break

    def _hand_over_segments(self, t_last_offset: float) -> bool:
        """Before a single compiled step or forward (Gauss-Markov current): hand segments over.

        Returns False (the failure recorded) when the current refuses.
        """
        native = self._native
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
            self._failure = exc
            return False

    def _step_with_actuators(self, n: int) -> None:
        """n physics steps, each: actuators over dt, their wrench held (zero-order hold), mj_step."""
        m, d = self.model, self.data
        dt = self.dt
        act, native = self.actuators, self._native
        total, user = self._tau_total_b, self._tau_cmd_b
        gauss_markov = native is not None and native.gauss_markov is not None
        with self._water_installed():
            for _ in range(n):
                tau_a = act.step(dt, float(d.time), self._nu_r_now())
                np.add(user, tau_a, out=total)
                if native is not None:
                    native.set_body_wrench(total)
                    if gauss_markov and not self._hand_over_segments(dt):
                        break
                mujoco.mj_step(m, d)
                if self._failure is not None or (native is not None and native.failed):
                    break
        self._show_fins()

    def forward(self) -> None:
        """Recompute derived quantities (positions, accelerations) for the current state."""
        if self._hand_over_segments(0.0):
            with self._water_installed():
                mujoco.mj_forward(self.model, self.data)
        self._check_health()

    @property
    def native(self) -> bool:
        """True when the water callback runs compiled, False when it runs in Python.

        Compiled: a ConstantCurrent or a GaussMarkovCurrent (when the C code builds here
        and ``native`` was not False); Python: any other current, e.g. a FieldCurrent
        (``native_reason`` says why).
        """
        return self._native is not None

    @property
    def dt(self) -> float:
        """Physics time step (s)."""
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        """Simulation time (s)."""
        return float(self.data.time)

    @property
    def R_nb(self) -> np.ndarray:
        """Rotation matrix from body FRD to NED."""
        return frames.R_nb_from_R_mj(self._xmat.reshape(3, 3))

    @property
    def eta(self) -> np.ndarray:
        """[x, y, z, phi, theta, psi]: NED position (m) of the body origin, ZYX Euler angles (rad)."""
        return frames.eta_from_pose(self._xpos.copy(), self._xmat.reshape(3, 3))

    @property
    def nu(self) -> np.ndarray:
        """[u, v, w, p, q, r]: body-frame (FRD) velocity (m/s, rad/s)."""
        return frames.nu_from_qvel(self._qvel, self._xmat.reshape(3, 3))

    @property
    def current_velocity_n(self) -> np.ndarray:
        """Water velocity (m/s, NED) at the body origin now."""
        return np.array(self.current.velocity(self.time, self.eta[:3]), dtype=float)

    @property
    def nu_r(self) -> np.ndarray:
        """Body velocity relative to the water (FRD)."""
        return self.nu - np.concatenate([self.R_nb.T @ self.current_velocity_n, np.zeros(3)])

    @property
    def acceleration_b(self) -> np.ndarray:
        """nu' (FRD): the body-frame rate of nu, from MuJoCo's qacc of the last forward pass."""
        a = self._dof_adr
        R_mj = self._xmat.reshape(3, 3)
        qacc, qvel = self.data.qacc[a:a + 6], self._qvel
        v_b = R_mj.T @ qvel[:3]
        nu_dot_flu = np.concatenate([R_mj.T @ qacc[:3] - frames.cross3(qvel[3:], v_b), qacc[3:]])
        return frames.S6 * nu_dot_flu

    def kinetic_energy(self) -> float:
        """0.5 nu_r^T (M_RB + M_A) nu_r (J) of the vehicle and its added fluid."""
        return hydro.kinetic_energy(self.params.M, self.nu_r)

    # ------------------------------------------------------------- internals
    def _water_installed(self):
        """A context within which MuJoCo's passive callback is this simulator's water callback."""
        if self._native is not None:
            return self._native.installed()
        return water_callback(self.data, self._passive)

    def _passive(self, m, d):
        """MuJoCo passive callback: never raises (an exception would abort MuJoCo)."""
        if d is not self.data or self._failure is not None:
            return
        try:
            self._apply_water(m, d)
        except Exception as exc:  # handed to the caller by _check_health
            self._failure = exc

    def _apply_water(self, m, d):
        qvel = self._qvel
        if not np.abs(qvel).max() < self.max_speed:  # also catches NaN
            self._failure = self._diverged(float(d.time), qvel)
            return
        p = self.params
        R_mj = self._xmat.reshape(3, 3)
        R_nb = frames.R_nb_from_R_mj(R_mj)
        t = d.time
        p_n = frames.vector_frd_from_flu(self._xpos)
        v_b = frames.S3 * (R_mj.T @ qvel[:3])
        omega_b = frames.S3 * qvel[3:]
        v_c_b = R_nb.T @ self.current.velocity(t, p_n)
        a_c_n = self.current.acceleration(t, p_n)
        v_r_b = v_b - v_c_b
        nu_r = np.concatenate([v_r_b, omega_b])
        nu_c_dot = hydro.current_rate_body(a_c_n, v_c_b, omega_b, R_nb)
        tau_b = hydro.hydrodynamic_wrench(p, nu_r, R_nb, R_nb.T @ a_c_n, nu_c_dot)
        # M_A nu' in qvel coordinates: nu' = T qacc + [-omega x v, 0] leaves
        # + M_A [omega x v, 0] on the right-hand side (M_A nu_c' is in tau_b already).
        tau_b += p.M_A[:, :3] @ frames.cross3(omega_b, v_b)
        tau_b += self._tau_total_b
        self._qfrc_passive += frames.qfrc_from_body_wrench(tau_b, R_mj)
        # (M_RB + M_A) in qvel coordinates: add T^T M_A T to the free joint's block of d.M.
        T = np.zeros((6, 6))
        T[:3, :3] = R_mj.T
        T[3, 3] = T[4, 4] = T[5, 5] = 1.0
        K = T.T @ self._M_A_flu @ T
        self._M[self._M_index] += K.ravel()[self._K_index]
        mujoco.mj_factorM(m, d)

    def _diverged(self, t: float, qvel: np.ndarray) -> SimulationDiverged:
        """The error for a qvel found at time t beyond max_speed or not finite."""
        return SimulationDiverged(
            f"vehicle '{self.vehicle}' diverged at t = {t:.4f} s: "
            f"qvel = {np.round(qvel, 3).tolist()} exceeds max_speed = {self.max_speed} or is not finite",
            time=t,
        )

    def _warning_counts(self) -> np.ndarray:
        warning = self.data.warning
        return np.array([warning[i].number for i in range(mujoco.mjtWarning.mjNWARNING)])

    def _bad_state_warnings(self) -> int:
        """MuJoCo's count of bad qpos/qvel/qacc events (each resets the state)."""
        w = self.data.warning
        return sum(w[i].number for i in _BAD_STATE_WARNINGS)

    def _check_health(self):
        if self._failure is None and self._native is not None and self._native.failed:
            if self._native.segment_missing:  # a hand-over bug, never a divergence
                t_fail = self._native.failure[0]
                self._failure = RuntimeError(
                    f"the compiled callback found no Gauss-Markov segment for t = {t_fail!r} s "
                    f"(samples handed over for t / P in {self._native.window})")
            else:
                self._failure = self._diverged(*self._native.failure)
        failure = self._failure
        if failure is not None:
            if isinstance(failure, SimulationDiverged):
                raise failure
            raise SimulationDiverged(
                f"hydrodynamics failed at t = {self.time:.4f} s: {type(failure).__name__}: {failure}",
                time=self.time,
            ) from failure
        if self._bad_state_warnings() > self._bad_state0:
            self._failure = SimulationDiverged(
                f"MuJoCo found a non-finite or huge position, velocity or acceleration near "
                f"t = {self.time:.4f} s and reset the state; the run diverged", time=self.time)
            raise self._failure

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since the last reset, by name (empty when none)."""
        new = self._warning_counts() - self._warnings0
        return {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(new) if n > 0}

    def set_mocap_pose(self, body: str, p_n, psi: float = 0.0) -> None:
        """Place a kinematic (mocap) body, e.g. a ship, at NED position p_n (m) with heading psi (rad)."""
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, _name(body, "body"))
        mocap = self.model.body_mocapid[bid] if bid >= 0 else -1
        if mocap < 0:
            raise ConfigError(f"'{body}' is not a mocap body of this scene", field="body")
        p_n, psi = real_array(p_n, (3,), "p_n"), real_number(psi, "psi")
        self.data.mocap_pos[mocap] = frames.vector_flu_from_frd(p_n)
        self.data.mocap_quat[mocap] = frames.quat_from_rotation(
            frames.R_mj_from_R_nb(frames.rotation_from_euler(0.0, 0.0, psi)))

    def body_geoms(self, body: str | None = None) -> list:
        """The visible geoms of a body (default: the vehicle) in its frame, Fossen FRD.

        Returns :class:`uwsim.recording.Geom` objects (what the recorders draw).
        """
        from .recording import Geom

        m = self.model
        bid = self._body_id if body is None else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
        kinds = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
                 int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder", int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule"}
        out = []
        for g in range(m.ngeom):
            kind = kinds.get(int(m.geom_type[g]))
            if m.geom_bodyid[g] != bid or kind is None:
                continue
            R_flu = frames.rotation_from_quat(m.geom_quat[g])
            rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
            out.append(Geom(name=m.geom(g).name or f"geom_{g}", kind=kind,
                            size=tuple(float(x) for x in m.geom_size[g][: {"box": 3, "sphere": 1}.get(kind, 2)]),
                            pos=frames.vector_frd_from_flu(m.geom_pos[g]),
                            R=frames.R_nb_from_R_mj(R_flu), rgba=tuple(float(c) for c in rgba)))
        return out
