"""The Simulator: one vehicle in MuJoCo with Fossen's hydrodynamics added exactly.

The Simulator owns the MjModel and MjData, checks its arguments, binds the vehicle
body, writes rigid-body overrides into the model and gives the state in Fossen's
conventions. The water is :class:`uwsim.plant.water.WaterEngine`'s (the passive callback,
compiled or Python, its Gauss-Markov hand-over and health checks); the actuators are
:class:`uwsim.plant.actuation.Actuation`'s (commands, allocation, faults). Each physics step
with actuators on first advances them over dt and holds their wrench, plus the user's
body wrench, over the step (zero-order hold); the callback sees that sum.
"""

from __future__ import annotations

import os
from numbers import Integral

import mujoco
import numpy as np

from ..dynamics import frames
from .actuation import Actuation
from .actuators import ActuatorSet, ActuatorState
from .allocation import ActuatorAllocator, AllocationResult
from ..catalog import vehicle_dir
from ..config import real_array, real_number
from ..dynamics.currents import CurrentModel, as_current
from ..errors import ConfigError
from .geoms import Geom, body_geoms, place_mocap
from .mjutil import compile_model
from ..dynamics.params import VehicleParams
from .vehicle_files import load_params
from .pointmass import is_point_mass
from .water import WaterEngine

INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}
"""MuJoCo's integrators by their MJCF names."""

_RIGID_BODY_FIELDS = ("mass", "r_g", "I_g")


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
            or a :class:`uwsim.dynamics.currents.CurrentModel`.
        seed: seed of every random process in the run (currents); same seed, same run.
        overrides: parameter changes, e.g. ``{"D_l": np.zeros((6, 6))}``; keys are
            :class:`uwsim.dynamics.params.VehicleParams` fields. Rigid-body ones (mass, r_g,
            I_g) are written into the MuJoCo model.
        max_speed: a linear (m/s) or angular (rad/s) speed above this stops the
            run with :class:`SimulationDiverged`.
        xml: optional MJCF text of a composed scene containing the vehicle body
            (default: the vehicle's ``scene.xml``).
        native: run the water callback compiled (:mod:`uwsim.plant.native`). None: when
            the current is a :class:`uwsim.dynamics.currents.ConstantCurrent` or a
            :class:`uwsim.dynamics.currents.GaussMarkovCurrent` (that class itself, not a
            subclass) and the C code builds here, else Python (``native_reason``
            says why: a :class:`uwsim.dynamics.currents.FieldCurrent` or any other model is
            arbitrary Python code of time and position); True: required,
            ConfigError with the reason otherwise; False: Python. Both paths give
            the same run to round-off, and the same current for the same seed.
        native_actuators: step the thrusters and fins in C, in the compiled loop of
            physics steps. None: whenever the water callback runs compiled; True:
            required (ConfigError otherwise); False: Python
            (:meth:`uwsim.plant.actuators.ActuatorSet.step`). Both paths
            give the same run to round-off; :attr:`compute_paths` says which ran.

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
        native_actuators: bool | None = None,
    ):
        vehicle = str(vehicle) if isinstance(vehicle, os.PathLike) else vehicle
        folder = vehicle_dir(_name(vehicle, "vehicle"))  # raises UnknownVehicleError
        dt = real_number(dt, "dt", positive=True)
        if _name(integrator, "integrator") not in INTEGRATORS:
            raise ConfigError(f"unknown integrator {integrator!r}; expected one of {list(INTEGRATORS)}",
                              field="integrator")
        seed = _count(seed, "seed")
        max_speed = real_number(max_speed, "max_speed", positive=True)
        for flag, where in ((native, "native"), (native_actuators, "native_actuators")):
            if not (flag is None or isinstance(flag, bool)):
                raise ConfigError(f"must be None, True or False, found {flag!r}", field=where)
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
                              "uwsim.plant.pointmass.PointMassSimulator (or make_plant)",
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
        self._qvel = self.data.qvel[self._dof_adr:self._dof_adr + 6]
        self._xmat = self.data.xmat[self._body_id]
        self._xpos = self.data.xpos[self._body_id]
        self.actuation = Actuation(folder, self.model, self.params.body, self.params.rho, vehicle)
        self.actuators: ActuatorSet = self.actuation.actuators
        self.water = WaterEngine(self.model, self.data, self.params, body_id=self._body_id,
                                 dof_adr=self._dof_adr, current=self.current, max_speed=self.max_speed,
                                 native=native, vehicle=vehicle)
        self.native_reason = self.water.native_reason
        self._tau_cmd_b = np.zeros(6)
        self.actuation.choose_path(native_actuators, self.native_reason, self._tau_cmd_b)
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
        self.actuation.reset()
        self.current.reset(np.random.default_rng(self.seed))
        self.water.hold_wrench(self._tau_cmd_b)
        self.water.reset()  # the current restarted: its segments are handed over anew
        self._warnings0 = self._warning_counts()
        self.forward()

    def apply_body_wrench(self, tau) -> None:
        """Hold a wrench tau = [X, Y, Z, K, M, N] (N, N m; FRD, about the body origin) until changed."""
        self._tau_cmd_b[:] = real_array(tau, (6,), "tau")
        self.water.hold_wrench(self._tau_cmd_b + self.actuation.wrench_b)

    # ------------------------------------------------------------- actuators
    def set_actuator_commands(self, values) -> None:
        """Command the actuators until changed.

        ``values``: an array in :attr:`actuators` ``.names`` order, or a dict by name (the
        others keep their commands). Units: thrust (N) for a thruster of type "thrust",
        rotor speed (rad/s) for type "rotor", angle (rad) for a fin. Commands beyond an
        actuator's limits are saturated by its model. From now on every physics step
        advances the actuators and applies their wrench.
        """
        self.actuation.set_commands(values)

    def set_desired_wrench(self, tau_b, allocator: str = "qp") -> AllocationResult:
        """Allocate a desired body wrench (FRD, about the origin) to the actuators now.

        ``allocator``: "qp" (OSQP, bounded, warm-started) or "pinv" (clipped
        pseudo-inverse). The allocation uses the present velocity through the water (fin
        authority grows with speed squared) and the faults active now; its commands are
        held until the next call (call it at each control step). Returns the allocator's
        report: achieved wrench, components not met, lost degrees of freedom.
        """
        tau = real_array(tau_b, (6,), "tau")
        self.actuation.allocator(_name(allocator, "allocator"))
        return self.actuation.set_desired_wrench(tau, self.water.relative_velocity(), self.time, allocator)

    def allocator(self, method: str = "qp") -> ActuatorAllocator:
        """The allocator :meth:`set_desired_wrench` uses for ``method`` (built once)."""
        return self.actuation.allocator(_name(method, "allocator"))

    def set_fault(self, name: str, value: float = 0.0, time: float = 0.0) -> None:
        """From ``time`` (s) on, actuator ``name`` is stuck at ``value``.

        Units as its commands: thrust (N) or rotor speed (rad/s) for thrusters, angle (rad)
        for fins; ``value=0`` is a dead actuator. The allocators see the fault from its time on.
        """
        self.actuation.set_fault(_name(name, "name"), value, time)

    def clear_faults(self, name: str | None = None) -> None:
        """Repair one actuator (by name) or all."""
        self.actuation.clear_faults(name)

    def actuator_state(self) -> ActuatorState:
        """Commands, actual outputs, thrusts (N), fin angles (rad) and the applied actuator wrench."""
        return self.actuation.state(self.time)

    def actuator_record_parts(self) -> tuple:
        """Commands, actual outputs, fin angles and thrusts (:meth:`ActuatorSet.record_parts`)."""
        return self.actuators.record_parts()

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
        return self.actuation.wrench_b

    @property
    def applied_wrench(self) -> np.ndarray:
        """Body wrench plus actuator wrench: everything commanded that acts on the vehicle now."""
        return self.water.tau_b.copy()

    # -------------------------------------------------------------- stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps of ``dt``; raises SimulationDiverged if the state runs away."""
        if type(n) is not int or n < 0:  # a plain int >= 0, the usual call, needs no conversion
            n = _count(n, "n")
        if self.actuation.on:
            self._step_with_actuators(n)
        else:
            self.water.step(n)
        self.water.check_health()

    def _step_with_actuators(self, n: int) -> None:
        """n physics steps, each: actuators over dt, their wrench held (zero-order hold), mj_step.

        Compiled (the loop in C) when :attr:`actuation` has its native step, else here in Python.
        """
        m, d, dt = self.model, self.data, self.dt
        water, actuation, user = self.water, self.actuation, self._tau_cmd_b
        if actuation.native is not None:
            self.actuators.prepare_step(dt)
            with water.installed():
                water.run_native(n, actuation.native)
            if n:
                actuation.native.finish(float(d.time))
                water.hold_wrench(user + self.actuators.wrench_b)
            actuation.show_fins()
            return
        with water.installed():
            for _ in range(n):
                tau_a = actuation.step(dt, float(d.time), water.relative_velocity())
                water.hold_wrench(user + tau_a)
                if not water.prepare(dt):
                    break
                mujoco.mj_step(m, d)
                if water.failed:
                    break
        actuation.show_fins()

    def forward(self) -> None:
        """Recompute derived quantities (positions, accelerations) for the current state."""
        if self.water.prepare(0.0):
            with self.water.installed():
                mujoco.mj_forward(self.model, self.data)
        self.water.check_health()

    @property
    def compute_paths(self) -> dict[str, str | None]:
        """Which code runs the water and the actuators: "compiled" or "python" each, and
        why Python where it is (``water_reason``, ``actuators_reason``; None when compiled)."""
        return {"water": "compiled" if self.water.native else "python", "water_reason": self.native_reason,
                "actuators": "compiled" if self.actuation.native is not None else "python",
                "actuators_reason": self.actuation.native_reason}

    @property
    def native(self) -> bool:
        """True when the water callback runs compiled, False when it runs in Python.

        Compiled: a ConstantCurrent or a GaussMarkovCurrent (when the C code builds here
        and ``native`` was not False); Python: any other current, e.g. a FieldCurrent
        (``native_reason`` says why).
        """
        return self.water.native

    # ----------------------------------------------------------------- state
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
        return self.water.current_velocity_n()

    @property
    def nu_r(self) -> np.ndarray:
        """Body velocity relative to the water (FRD)."""
        return self.water.relative_velocity()

    def flow(self) -> tuple[np.ndarray, np.ndarray]:
        """(:attr:`nu_r`, :attr:`current_velocity_n`) now, the current evaluated once for both."""
        return self.water.flow()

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
        nu_r = self.nu_r
        return 0.5 * float(nu_r @ self.params.M @ nu_r)

    def _warning_counts(self) -> np.ndarray:
        warning = self.data.warning
        return np.array([warning[i].number for i in range(mujoco.mjtWarning.mjNWARNING)])

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since the last reset, by name (empty when none)."""
        new = self._warning_counts() - self._warnings0
        return {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(new) if n > 0}

    # ---------------------------------------------------------------- scene
    def set_mocap_pose(self, body: str, p_n, psi: float = 0.0) -> None:
        """Place a kinematic (mocap) body, e.g. a ship, at NED position p_n (m) with heading psi (rad)."""
        place_mocap(self.model, self.data, _name(body, "body"), p_n, psi)

    def body_geoms(self, body: str | None = None) -> list[Geom]:
        """The visible geoms (:class:`uwsim.plant.geoms.Geom`) of a body (default: the vehicle) in its
        frame, Fossen FRD: what the recorders draw."""
        bid = self._body_id if body is None else mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        return body_geoms(self.model, bid)
