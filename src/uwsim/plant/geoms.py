"""Geometric primitives for drawing: what the plant describes and the recorders draw, and the
placing of the scene's kinematic (mocap) bodies, which every plant shares.

Neither the plant nor the recorders own this: the Simulator reads its model's geoms
into :class:`Geom` (:func:`body_geoms`), the application adds obstacles, ships and
waypoints, and the recorders draw them.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..config import real_array, real_number
from ..dynamics import frames
from ..errors import ConfigError


@dataclass(frozen=True)
class Geom:
    """A primitive in its parent's frame (FRD for the vehicle, NED for the world).

    kind: "box" (size = half extents), "sphere" ([radius]), "cylinder" and
    "capsule" ([radius, half length] along the local z axis).
    """

    name: str
    kind: str
    size: tuple
    pos: np.ndarray
    R: np.ndarray
    rgba: tuple = (0.8, 0.8, 0.8, 1.0)


_SIZE_ENTRIES = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2}


def body_geoms(model, body_id: int) -> list[Geom]:
    """The box, sphere, cylinder and capsule geoms of a MuJoCo body, in its frame, Fossen FRD."""
    import mujoco  # the caller has a model: mujoco is loaded already

    kinds = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
             int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder", int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule"}
    out = []
    for g in range(model.ngeom):
        kind = kinds.get(int(model.geom_type[g]))
        if model.geom_bodyid[g] != body_id or kind is None:
            continue
        R_flu = frames.rotation_from_quat(model.geom_quat[g])
        rgba = model.mat_rgba[model.geom_matid[g]] if model.geom_matid[g] >= 0 else model.geom_rgba[g]
        out.append(Geom(name=model.geom(g).name or f"geom_{g}", kind=kind,
                        size=tuple(float(x) for x in model.geom_size[g][:_SIZE_ENTRIES[kind]]),
                        pos=frames.vector_frd_from_flu(model.geom_pos[g]),
                        R=frames.R_nb_from_R_mj(R_flu), rgba=tuple(float(c) for c in rgba)))
    return out


def place_mocap(model: mujoco.MjModel, data: mujoco.MjData, body: str, p_n, psi: float = 0.0) -> None:
    """Put the mocap body ``body`` (e.g. a ship) at NED position p_n (m) with heading psi (rad)."""
    p_n, psi = real_array(p_n, (3,), "p_n"), real_number(psi, "psi")
    put_mocap(data, mocap_index(model, body), p_n, psi)


def mocap_index(model: mujoco.MjModel, body: str) -> int:
    """The index into ``mocap_pos`` and ``mocap_quat`` of the mocap body ``body``, or ConfigError."""
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    mocap = int(model.body_mocapid[bid]) if bid >= 0 else -1
    if mocap < 0:
        raise ConfigError(f"'{body}' is not a mocap body of this scene", field="body")
    return mocap


def put_mocap(data: mujoco.MjData, mocap: int, p_n, psi: float) -> None:
    """Write mocap body ``mocap``'s pose: NED position p_n (m), heading psi (rad), unchecked (the
    caller's numbers are finite: :func:`place_mocap` checks them)."""
    data.mocap_pos[mocap] = frames.vector_flu_from_frd(p_n)
    data.mocap_quat[mocap] = frames.quat_mj_from_heading(psi)
