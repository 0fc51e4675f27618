"""The true motion a run's sensors read, taken from the simulator (read only).

The specific force and angular rate come from MuJoCo's own ``accelerometer`` and ``gyro``
sensors at the vehicle's IMU site (declared in the vehicle MJCF, FLU frame), after a forward
pass at the current state (a physics step leaves its sensor values at the state it started
from). With the water's added mass inside MuJoCo's inertia (see the README), MuJoCo's
acceleration is the vehicle's full acceleration, so the accelerometer is exact.
"""

from __future__ import annotations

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


def truth_sample(sim, seabed_depth: float | None) -> TruthSample:
    """The simulator's state now as a :class:`TruthSample` (runs one forward pass)."""
    sim.forward()
    data = sim.data
    f_flu = data.sensor(ACCELEROMETER).data
    omega_flu = data.sensor(GYRO).data
    eta, nu = sim.eta, sim.nu
    return TruthSample(t=sim.time, eta_n=eta, nu_b=np.concatenate([nu[:3], frames.S3 * omega_flu]),
                       f_b=frames.S3 * f_flu, v_c_n=sim.current_velocity_n, seabed_depth=seabed_depth)
