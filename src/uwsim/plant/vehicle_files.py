"""A vehicle folder read into :class:`uwsim.dynamics.params.VehicleParams`.

The rigid body (mass, CG, inertia) comes from the compiled MJCF (``scene.xml``), the
water (density, volume, CB, added mass, damping) from ``hydrodynamics.toml``; the two
are cross-checked, and every error names the file and the field.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import mujoco
import numpy as np

from ..dynamics import frames
from ..catalog import vehicle_dir
from ..errors import ConfigError
from .mjutil import compile_model
from ..dynamics.params import VehicleParams, validate


def _matrix6(table: dict, section: str, file: str) -> np.ndarray:
    """A 6x6 matrix from a TOML section with either ``diagonal`` (6) or ``matrix`` (6x6)."""
    keys = set(table) & {"diagonal", "matrix"}
    if len(keys) != 1:
        raise ConfigError("give exactly one of 'diagonal' (6 numbers) or 'matrix' (6x6)", file=file, field=section)
    key = keys.pop()
    try:
        arr = np.array(table[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"expected numbers, found {table[key]!r}", file=file, field=f"{section}.{key}") from exc
    expected = (6,) if key == "diagonal" else (6, 6)
    if arr.shape != expected:
        raise ConfigError(f"expected shape {expected}, found {arr.shape}", file=file, field=f"{section}.{key}")
    return np.diag(arr) if key == "diagonal" else arr


def _get(doc: dict, dotted: str, file: str):
    node = doc
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise ConfigError("missing", file=file, field=dotted)
        node = node[part]
    return node


def rigid_body_from_model(model: mujoco.MjModel, body: str, file: str):
    """(mass, r_g FRD, I_g FRD) of an MJCF body compiled into ``model``."""
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 0:
        raise ConfigError(f"body '{body}' not found in the MJCF", file=file, field="vehicle.body")
    R_i = frames.rotation_from_quat(model.body_iquat[bid])  # principal axes in FLU
    I_flu = R_i @ np.diag(model.body_inertia[bid]) @ R_i.T
    S = np.diag(frames.S3)
    return float(model.body_mass[bid]), frames.vector_frd_from_flu(model.body_ipos[bid]), S @ I_flu @ S


def load_params(vehicle: str) -> VehicleParams:
    """Load a vehicle's parameters (by name or folder, ``uwsim.catalog.vehicle_dir``) from its
    ``scene.xml`` (the rigid body) and ``hydrodynamics.toml`` (the water)."""
    folder = vehicle_dir(vehicle)
    xml_file = folder / "scene.xml"
    model = compile_model(path=str(xml_file))
    return dataclasses.replace(params_from_files(folder / "hydrodynamics.toml", model, xml_file),
                               folder=str(folder))


def params_from_files(hydro_file: Path, model: mujoco.MjModel, xml_file: Path) -> VehicleParams:
    """Combine a parameter file with the rigid body of a compiled model; cross-check them."""
    file = str(hydro_file)
    try:
        doc = tomllib.loads(Path(hydro_file).read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", file=file) from exc
    body = str(_get(doc, "vehicle.body", file))
    mass, r_g, I_g = rigid_body_from_model(model, body, str(xml_file))
    center = np.array(_get(doc, "buoyancy.center", file), dtype=float)
    if center.shape != (3,):
        raise ConfigError(f"expected 3 numbers, found {center.shape}", file=file, field="buoyancy.center")
    p = VehicleParams(
        name=str(_get(doc, "vehicle.name", file)),
        body=body,
        g=float(-model.opt.gravity[2]),
        rho=float(_get(doc, "water.density", file)),
        volume=float(_get(doc, "buoyancy.volume", file)),
        mass=mass,
        r_g=r_g,
        r_b=center,
        I_g=I_g,
        M_A=_matrix6(_get(doc, "added_mass", file), "added_mass", file),
        D_l=_matrix6(_get(doc, "linear_damping", file), "linear_damping", file),
        D_q=_matrix6(_get(doc, "quadratic_damping", file), "quadratic_damping", file),
    )
    validate(p, file)
    _cross_check(p, model, file)
    return p


def _cross_check(p: VehicleParams, model: mujoco.MjModel, file: str) -> None:
    """The parameter file and the MJCF must describe the same vehicle."""
    if abs(p.B - p.W) > 0.1 * p.W:
        raise ConfigError(
            f"buoyancy {p.B:.1f} N and weight {p.W:.1f} N differ by more than 10 %: "
            "check buoyancy.volume against the MJCF mass",
            file=file,
            field="buoyancy.volume",
        )
    if model.opt.density != 0 or model.opt.viscosity != 0:
        raise ConfigError(
            "the MJCF enables MuJoCo's fluid model (option density/viscosity); uwsim adds the water itself",
            file=file,
        )
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, p.body)
    if model.body_simple[bid] != 0:
        raise ConfigError(
            f"body '{p.body}' must have simple=\"false\" so MuJoCo keeps its full 6x6 inertia block",
            file=file,
            field="vehicle.body",
        )
