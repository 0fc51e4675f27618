"""The true motion a run's sensors read, taken from the simulator (read only).

The specific force and angular rate come from MuJoCo's own ``accelerometer`` and ``gyro``
sensors at the vehicle's IMU site (declared in the vehicle MJCF, FLU frame), after a forward
pass at the current state (a physics step leaves its sensor values at the state it started
from). With the water's added mass inside MuJoCo's inertia (see the README), MuJoCo's
acceleration is the vehicle's full acceleration, so the accelerometer is exact.

Sensing leaves the run bit-identical: the forward pass runs on the simulator's MjData (where its
water callback acts) between a copy of that MjData into a scratch one and the copy back
(``mujoco.mj_copyData``), so the next step starts from exactly the state the last one left.
"""

from __future__ import annotations

from contextlib import contextmanager

import mujoco
import numpy as np

from ..dynamics import frames
from ..errors import ConfigError
from .sensors import TruthSample

ACCELEROMETER = "imu_accelerometer"
GYRO = "imu_gyro"
SEABED = "seabed"


def seabed_depth_n(model: mujoco.MjModel) -> float | None:
    """NED depth (m) of the scene's horizontal ``seabed`` plane, or None when there is none."""
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, SEABED)
    if gid < 0 or model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_PLANE:
        return None
    return -float(model.geom_pos[gid][2])  # NWU z up -> NED depth


def check_imu_sensors(model: mujoco.MjModel, file: str) -> None:
    """ConfigError naming the vehicle MJCF unless it declares the IMU's MuJoCo sensors."""
    for name in (ACCELEROMETER, GYRO):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name) < 0:
            raise ConfigError(f"no MuJoCo sensor '{name}' (an accelerometer and a gyro at the imu site are needed "
                              f"for the IMU)", file=file, field="sensor")


def imu_position_b(model: mujoco.MjModel, site: str, file: str) -> np.ndarray:
    """Position (m, body FRD) of the IMU's MJCF site in its body; ConfigError naming the MJCF when
    the site is missing or rotated (the readings are taken in the body's axes)."""
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if sid < 0:
        raise ConfigError(f"no site '{site}' for the IMU", file=file, field="site")
    if not np.allclose(model.site_quat[sid], [1.0, 0.0, 0.0, 0.0], atol=1e-12):
        raise ConfigError(f"site '{site}' is rotated by quat {model.site_quat[sid].tolist()}, expected the "
                          f"body's axes (quat 1 0 0 0)", file=file, field="site")
    return frames.vector_frd_from_flu(model.site_pos[sid])


@contextmanager
def forwarded(sim, scratch: mujoco.MjData):
    """A context in which ``sim.data`` holds a forward pass at the current state (positions,
    accelerations and sensors of this state, not of the last step's start); on leaving it the
    MjData is restored bit for bit from ``scratch`` (module doc)."""
    model, data = sim.model, sim.data
    mujoco.mj_copyData(scratch, model, data)
    try:
        sim.forward()
        yield
    finally:
        mujoco.mj_copyData(data, model, scratch)


def truth_sample(sim, seabed_depth: float | None, scratch: mujoco.MjData | None = None) -> TruthSample:
    """The simulator's state now as a :class:`TruthSample`, ``sim.data`` left as it was.
    ``scratch``: an MjData of ``sim.model`` to save the state into (a new one when None)."""
    with forwarded(sim, scratch if scratch is not None else mujoco.MjData(sim.model)):
        f_flu = sim.data.sensor(ACCELEROMETER).data.copy()
        omega_flu = sim.data.sensor(GYRO).data.copy()
        eta, nu, v_c_n, t = sim.eta, sim.nu, sim.current_velocity_n, sim.time
    return TruthSample(t=t, eta_n=eta, nu_b=np.concatenate([nu[:3], frames.vector_frd_from_flu(omega_flu)]),
                       f_b=frames.vector_frd_from_flu(f_flu), v_c_n=v_c_n, seabed_depth=seabed_depth)
