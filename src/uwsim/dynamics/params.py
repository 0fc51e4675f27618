"""Vehicle parameters: the numbers of one vehicle in Fossen's body frame FRD.

One source of truth per number: mass, inertia and CG are read from the compiled
MJCF; density, volume, CB, added mass and damping from ``hydrodynamics.toml``
(:mod:`uwsim.plant.vehicle_files` reads a vehicle folder into :class:`VehicleParams`).
Nothing here touches MuJoCo.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from . import frames
from ..config import real_array, real_number
from ..errors import ConfigError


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
