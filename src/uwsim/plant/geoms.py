"""Geometric primitives for drawing: what the plant describes and the recorders draw.

Neither the plant nor the recorders own this: the Simulator reads its model's geoms
into :class:`Geom` (:func:`body_geoms`), the application adds obstacles, ships and
waypoints, and the recorders draw them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import frames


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
