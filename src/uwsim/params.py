"""Vehicle parameters: rigid body from the MJCF, water forces from the parameter file.

One source of truth per number: mass, inertia and CG are read from the compiled
MJCF; density, volume, CB, added mass and damping from ``hydrodynamics.toml``.
Both are expressed here in Fossen's body frame FRD about the body origin.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from . import frames
from .catalog import vehicle_dir
from .config import real_array, real_number
from .errors import ConfigError
from .mjutil import compile_model


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of one vehicle, FRD body frame about the body origin, SI units.

    Attributes (arrays are numpy, read-only by convention):
        name: vehicle name; body: MJCF body the water acts on; folder: the vehicle
            folder the parameters were read from ("" when built by hand).
        g: gravity (m/s^2); rho: water density (kg/m^3); volume: displaced volume (m^3).
        mass: rigid-body mass (kg); r_g, r_b: CG and CB (m, FRD).
        I_g: 3x3 inertia about the CG (kg m^2, FRD).
        M_A: 6x6 added mass; D_l, D_q: 6x6 linear / quadratic damping (positive convention).
        W = mass g, B = rho volume g (N); M_RB: 6x6 rigid-body inertia about the origin
        (Fossen 2011, eq. 3.44); I_o: 3x3 inertia about the origin.
    """

    name: str
    body: str
    g: float
    rho: float
    volume: float
    mass: float
    r_g: np.ndarray
    r_b: np.ndarray
    I_g: np.ndarray
    M_A: np.ndarray
    D_l: np.ndarray
    D_q: np.ndarray
    folder: str = ""
    W: float = field(init=False)
    B: float = field(init=False)
    I_o: np.ndarray = field(init=False)
    M_RB: np.ndarray = field(init=False)

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "W", self.mass * self.g)
        set_(self, "B", self.rho * self.volume * self.g)
        S_g = frames.skew(self.r_g)
        I_o = self.I_g - self.mass * S_g @ S_g  # parallel axes, Fossen 2011 eq. 3.35
        set_(self, "I_o", I_o)
        set_(self, "M_RB", np.block([[self.mass * np.eye(3), -self.mass * S_g], [self.mass * S_g, I_o]]))

    @property
    def M(self) -> np.ndarray:
        """System inertia M_RB + M_A (6x6)."""
        return self.M_RB + self.M_A

    def replace(self, **changes) -> "VehicleParams":
        """A copy with some primary fields changed (derived ones are recomputed)."""
        allowed = {f.name for f in dataclasses.fields(self) if f.init} - {"folder"}
        unknown = set(changes) - allowed
        if unknown:
            raise ConfigError(
                f"unknown parameter(s) {sorted(unknown)}; expected some of {sorted(allowed)}",
                field="overrides",
            )
        converted = {k: _as_param(k, v, getattr(self, k)) for k, v in changes.items()}
        new = dataclasses.replace(self, **converted)
        validate(new, source="overrides")
        return new


def _as_param(name, value, like):
    """An override of parameter ``name`` in the kind of its present value ``like``."""
    if isinstance(like, np.ndarray):
        return real_array(value, like.shape, name)
    if isinstance(like, str):
        if not isinstance(value, str):
            raise ConfigError(f"expected a str, found {type(value).__name__} {value!r}", field=name)
        return value
    return real_number(value, name)


def validate(p: VehicleParams, source: str) -> None:
    """Physical sanity checks; raises ConfigError naming the field."""
    for name in ("r_g", "r_b", "I_g", "M_A", "D_l", "D_q"):
        if not np.all(np.isfinite(getattr(p, name))):
            raise ConfigError("contains non-finite values", file=source, field=name)
    for name in ("g", "rho", "volume", "mass"):
        if not (np.isfinite(getattr(p, name)) and getattr(p, name) > 0):
            raise ConfigError(f"must be a positive number, found {getattr(p, name)}", file=source, field=name)
    if not np.allclose(p.M_A, p.M_A.T, atol=1e-12, rtol=0):
        raise ConfigError("added-mass matrix must be symmetric", file=source, field="added_mass")
    if np.linalg.eigvalsh(p.M_RB + p.M_A).min() <= 0:
        raise ConfigError("M_RB + M_A must be positive definite", file=source, field="added_mass")
    for name, label in (("D_l", "linear_damping"), ("D_q", "quadratic_damping")):
        D = getattr(p, name)
        if np.linalg.eigvalsh(0.5 * (D + D.T)).min() < -1e-12:
            raise ConfigError(
                "symmetric part must be positive semi-definite (damping may not add energy)",
                file=source,
                field=label,
            )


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
