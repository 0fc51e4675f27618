"""The point-mass AUV of seed 001 as a plant: a kinematic body in MuJoCo.

Seed 001 (after Aguiar et al., IEEE/OES AUV 2018) models the AUV as a point moving with its
commanded velocity through the water plus the water's velocity:

    x' = u1 + v_c,N(t, p),   y' = u2 + v_c,E(t, p)                                  (seed 001)

x north, y east (NED, m); u = (u1, u2) in m/s. The seed's own flow is the scenario current
``type = "jet"`` (1.1 exp(-(y/0.3)^2) cos(2 pi t), northward), its tau' = 1 is the time itself.

:class:`PointMassSimulator` has the part of :class:`uwsim.Simulator`'s interface the runner
uses, so a vehicle folder whose ``hydrodynamics.toml`` says ``[vehicle] model = "point_mass"``
runs through the same scenario files, runner, recorders and controllers. It integrates the
equations with classic RK4 (``RK4_SUBSTEPS`` per physics step), then writes the position into
the body's free joint and calls ``mj_forward``: MuJoCo holds the scene (ships as mocap bodies,
static obstacles), the pose the recorders draw and the contacts (``contacts``). Depth and
attitude stay as they start.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..dynamics import frames
from .actuators import ActuatorState
from ..catalog import vehicle_dir
from ..config import real_array, real_number
from ..dynamics.currents import CurrentModel, as_current
from ..errors import ConfigError, SimulationDiverged
from .geoms import body_geoms, place_mocap
from .mjutil import compile_model
from .vehicle_files import load_params

INPUT_NAMES = ("u_north", "u_east")
"""The point mass's inputs: its velocity through the water, NED north and east (m/s)."""

RK4_SUBSTEPS = 4
"""RK4 steps per physics step: the flow's time scale (1 s in seed 001) is 100 physics steps of
0.01 s, so RK4's local error (dt^5 times the fifth derivative, ~(2 pi)^5 1.1 per s^5) is 1e-12 m."""


def is_point_mass(vehicle: str) -> bool:
    """Whether a vehicle folder declares the point-mass model (``[vehicle] model``)."""
    path = vehicle_dir(vehicle) / "hydrodynamics.toml"
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read: {exc}", file=str(path)) from exc
    model = doc.get("vehicle", {}).get("model", "fossen")
    if model not in ("fossen", "point_mass"):
        raise ConfigError(f"expected 'fossen' or 'point_mass', found {model!r}", file=str(path),
                          field="vehicle.model")
    return model == "point_mass"


def point_mass_velocity_n(u_ne: np.ndarray, v_c_n: np.ndarray) -> np.ndarray:
    """p' = u + v_c (seed 001): horizontal NED velocity over ground (m/s) of the point mass
    commanded to move at ``u_ne`` through water moving at ``v_c_n`` (vertical component held 0)."""
    return np.array([u_ne[0] + v_c_n[0], u_ne[1] + v_c_n[1], 0.0])


def rk4_step(current: CurrentModel, t: float, p_n: np.ndarray, u_ne: np.ndarray, h: float) -> np.ndarray:
    """One classic RK4 step of p' = u + v_c(t, p) with u held (zero-order hold) over [t, t + h]."""
    f = lambda tt, pp: point_mass_velocity_n(u_ne, current.velocity(tt, pp))  # noqa: E731
    k1 = f(t, p_n)
    k2 = f(t + h / 2, p_n + h / 2 * k1)
    k3 = f(t + h / 2, p_n + h / 2 * k2)
    k4 = f(t + h, p_n + h * k3)
    return p_n + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@dataclass
class PointMassInputs:
    """The point mass's 'actuators' as the runner and recorders see them: two velocity inputs."""

    names: tuple[str, ...] = INPUT_NAMES
    thrusters: tuple = ()
    fins: tuple = ()
    faults: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.names)


class PointMassSimulator:
    """Seed 001's point mass in a MuJoCo scene (see the module docstring).

    Args as :class:`uwsim.Simulator`'s (``integrator`` is not used: the kinematics are RK4).
    """

    def __init__(self, vehicle: str, dt: float = 0.01, integrator: str = "RK4", current=None, seed: int = 0,
                 xml: str | None = None):
        self.params = load_params(vehicle)
        folder = vehicle_dir(vehicle)
        self.model = compile_model(xml=xml) if xml is not None else compile_model(path=str(folder / "scene.xml"))
        self.model.opt.timestep = real_number(dt, "dt")
        self.data = mujoco.MjData(self.model)
        self._body_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, self.params.body)
        joint = self.model.body_jntadr[self._body_id]
        self._qpos_adr = int(self.model.jnt_qposadr[joint])
        self._dof_adr = int(self.model.jnt_dofadr[joint])
        self.current = as_current(current)
        self.seed = int(seed)
        self.actuators = PointMassInputs()
        self.reset()

    # ------------------------------------------------------------ public API
    def reset(self, eta=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), nu=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)) -> None:
        """Restart at time 0 at the position of ``eta`` (NED; its attitude is kept fixed); ``nu``
        is ignored: the point mass has no inertia, its velocity is u + v_c."""
        eta_n = real_array(eta, (6,), "eta")
        real_array(nu, (6,), "nu")
        mujoco.mj_resetData(self.model, self.data)
        self._eta = eta_n.copy()
        self._u = np.zeros(2)
        self.current.reset(np.random.default_rng(self.seed))
        self._v_n = point_mass_velocity_n(self._u, self.current.velocity(0.0, self._eta[:3]))
        self.forward()

    def set_actuator_commands(self, values) -> None:
        """The velocity through the water (m/s, NED north and east), held until changed."""
        self._u = real_array(values, (2,), "actuators").copy()

    def apply_body_wrench(self, tau) -> None:
        """The point mass takes no forces: only a zero (or absent) wrench is accepted."""
        if tau is not None and np.any(np.asarray(tau, float) != 0.0):
            raise ConfigError("the point-mass model takes velocity commands (Command.actuators = [u_north, "
                              "u_east]), not a body wrench", field="wrench_b")

    def set_desired_wrench(self, tau_b, allocator: str = "qp"):
        raise ConfigError("the point-mass model has no thrusters to allocate a wrench to; use a controller "
                          "that returns actuator commands [u_north, u_east]", field="control.allocator")

    def set_fault(self, name: str, value: float = 0.0, time: float = 0.0) -> None:
        raise ConfigError("the point-mass model has no actuators that can fail", field="faults")

    def step(self, n: int = 1) -> None:
        """``n`` physics steps: RK4 (``RK4_SUBSTEPS`` each) of the kinematics, then the pose to MuJoCo."""
        h = self.model.opt.timestep / RK4_SUBSTEPS
        p = self._eta[:3].copy()
        t = self.data.time
        for _ in range(int(n) * RK4_SUBSTEPS):
            p = rk4_step(self.current, t, p, self._u, h)
            t += h
        if not np.all(np.isfinite(p)):
            raise SimulationDiverged(f"point mass position non-finite at t = {t:.3f} s")
        self._eta[:3] = p
        self.data.time = t
        self._v_n = point_mass_velocity_n(self._u, self.current.velocity(t, p))
        self.forward()

    def forward(self) -> None:
        """The pose and velocity into the free joint, then MuJoCo's kinematics and contacts."""
        d = self.data
        d.qpos[self._qpos_adr:self._qpos_adr + 7] = frames.qpos_from_eta(self._eta)
        d.qvel[self._dof_adr:self._dof_adr + 6] = frames.qvel_from_nu(self.nu, frames.R_mj_from_R_nb(self.R_nb))
        mujoco.mj_forward(self.model, d)

    # ------------------------------------------------------------ state
    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def compute_paths(self) -> dict[str, str | None]:
        """As :attr:`uwsim.Simulator.compute_paths`: the kinematics and the flow run in Python
        (RK4 of x' = u + v_c here), with the reason."""
        reason = "the point-mass kinematics are integrated in Python (no water callback, no actuators)"
        return {"water": "python", "water_reason": reason, "actuators": "python", "actuators_reason": reason}

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def eta(self) -> np.ndarray:
        return self._eta.copy()

    @property
    def R_nb(self) -> np.ndarray:
        return frames.rotation_from_euler(*self._eta[3:])

    @property
    def nu(self) -> np.ndarray:
        """Body velocity over ground [v_b, 0]: R_nb^T (u + v_c) (FRD, m/s)."""
        return np.concatenate([self.R_nb.T @ self._v_n, np.zeros(3)])

    @property
    def nu_r(self) -> np.ndarray:
        """Body velocity through the water: R_nb^T [u, 0] (FRD, m/s)."""
        return np.concatenate([self.R_nb.T @ np.array([self._u[0], self._u[1], 0.0]), np.zeros(3)])

    @property
    def current_velocity_n(self) -> np.ndarray:
        return np.asarray(self.current.velocity(self.time, self._eta[:3]), float)

    def flow(self) -> tuple[np.ndarray, np.ndarray]:
        """(:attr:`nu_r`, :attr:`current_velocity_n`) now, as :meth:`uwsim.Simulator.flow`."""
        return self.nu_r, self.current_velocity_n

    @property
    def applied_wrench(self) -> np.ndarray:
        return np.zeros(6)

    @property
    def thrusts(self) -> np.ndarray:
        return np.zeros(0)

    @property
    def fin_angles(self) -> np.ndarray:
        return np.zeros(0)

    @property
    def contacts(self) -> int:
        """Contacts of the vehicle's geoms with anything (an obstacle touched) now."""
        d, m = self.data, self.model
        return sum(1 for i in range(d.ncon)
                   if self._body_id in (m.geom_bodyid[d.contact[i].geom1], m.geom_bodyid[d.contact[i].geom2]))

    def actuator_record_parts(self) -> tuple:
        """Commands and actual outputs (the velocity inputs, m/s, both), as
        :meth:`uwsim.Simulator.actuator_record_parts`."""
        return self._u, self._u

    def actuator_state(self) -> ActuatorState:
        u = self._u.copy()
        return ActuatorState(time=self.time, names=INPUT_NAMES, commands=u, outputs=u.copy(), thrust=np.zeros(0),
                             fin_angles=np.zeros(0), fin_alpha=np.zeros(0), wrench_b=np.zeros(6), failed=())

    # ------------------------------------------------------------ scene
    def set_mocap_pose(self, body: str, p_n, psi: float = 0.0) -> None:
        """Place a mocap body (a ship) at NED p_n (m), heading psi (rad); as :meth:`uwsim.Simulator.set_mocap_pose`."""
        place_mocap(self.model, self.data, body, p_n, psi)

    def body_geoms(self, body: str | None = None) -> list:
        """The body's visible geoms (FRD), as :meth:`uwsim.Simulator.body_geoms`."""
        bid = self._body_id if body is None else mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        return body_geoms(self.model, bid)


def make_plant(vehicle: str, **kwargs):
    """The plant a vehicle folder declares: :class:`PointMassSimulator` for ``model = "point_mass"``,
    else :class:`uwsim.Simulator`."""
    if is_point_mass(vehicle):
        if kwargs.pop("overrides", None):
            raise ConfigError("the point-mass model has no vehicle parameters to override", field="vehicle_overrides")
        return PointMassSimulator(vehicle, **kwargs)
    from .simulator import Simulator

    return Simulator(vehicle, **kwargs)


__all__ = ["INPUT_NAMES", "PointMassInputs", "PointMassSimulator", "is_point_mass", "make_plant",
           "point_mass_velocity_n", "rk4_step"]
