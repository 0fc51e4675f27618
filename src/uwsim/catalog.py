"""Find the data catalogues (models, controllers, scenarios) shipped with uwsim.

In a wheel they live in ``uwsim/data/`` (hatch force-include); in a source
checkout or editable install they are the top-level folders of the repository.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import UnknownVehicleError


def data_dir(kind: str) -> Path:
    """Folder of one catalogue: ``"models"``, ``"controllers"`` or ``"scenarios"``."""
    packaged = Path(str(resources.files("uwsim") / "data" / kind))
    if packaged.is_dir():
        return packaged
    source = Path(__file__).resolve().parents[2] / kind
    if source.is_dir():
        return source
    raise FileNotFoundError(f"uwsim data folder '{kind}' not found in {packaged} or {source}")


def vehicle_names() -> list[str]:
    """Names of the shipped vehicle models (folders of ``models/`` with a hydrodynamics file)."""
    return sorted(p.name for p in data_dir("models").iterdir() if (p / "hydrodynamics.toml").is_file())


def vehicle_dir(name: str) -> Path:
    """Model folder of a vehicle, with a clear error for unknown names."""
    names = vehicle_names()
    if name not in names:
        raise UnknownVehicleError(f"unknown vehicle '{name}'; expected one of {', '.join(names)}")
    return data_dir("models") / name
