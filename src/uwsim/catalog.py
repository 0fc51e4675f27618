"""Find vehicles, controllers and scenarios: the shipped catalogues and the user's own.

Shipped data live in ``uwsim/data/`` in a wheel (hatch force-include) and in the
top-level folders of a source checkout. A vehicle is a folder holding
``hydrodynamics.toml`` and ``scene.xml`` (plus the vehicle MJCF that scene
includes, ``actuators.toml`` and a README); it can be

* a shipped vehicle, by name (``"lauv"``);
* a folder of the user's own, by path (``"./my_auv"``, ``"/data/vehicles/my_auv"``);
* a folder in a user catalogue: the folders listed in the environment variable
  ``UWSIM_VEHICLE_PATH`` (separated like ``PATH``), searched before the shipped
  catalogue, so a user's vehicle of the same name comes first.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from .errors import UnknownVehicleError

VEHICLE_PATH_ENV = "UWSIM_VEHICLE_PATH"
VEHICLE_FILES = ("hydrodynamics.toml", "scene.xml")
"""The files that make a folder a vehicle."""


def data_dir(kind: str) -> Path:
    """Folder of one shipped catalogue: ``"models"``, ``"controllers"`` or ``"scenarios"``."""
    packaged = Path(str(resources.files("uwsim") / "data" / kind))
    if packaged.is_dir():
        return packaged
    source = Path(__file__).resolve().parents[2] / kind
    if source.is_dir():
        return source
    raise FileNotFoundError(f"uwsim data folder '{kind}' not found in {packaged} or {source}")


def vehicle_catalogues() -> list[Path]:
    """The folders searched for vehicles by name: ``UWSIM_VEHICLE_PATH`` first, then the shipped one."""
    user = [Path(p).expanduser() for p in os.environ.get(VEHICLE_PATH_ENV, "").split(os.pathsep) if p]
    return [*user, data_dir("models")]


def is_vehicle_folder(path: Path) -> bool:
    return path.is_dir() and all((path / f).is_file() for f in VEHICLE_FILES)


def vehicle_folders() -> dict[str, Path]:
    """Every vehicle found by name, ``{name: folder}``, the first catalogue winning a name."""
    found: dict[str, Path] = {}
    for catalogue in vehicle_catalogues():
        if catalogue.is_dir():
            for p in sorted(catalogue.iterdir()):
                if p.name not in found and is_vehicle_folder(p):
                    found[p.name] = p
    return found


def vehicle_names() -> list[str]:
    """Names of the vehicles found by name (shipped and in ``UWSIM_VEHICLE_PATH``)."""
    return sorted(vehicle_folders())


def is_path_like(vehicle: str) -> bool:
    """A vehicle given as a folder path rather than a catalogue name."""
    return "/" in vehicle or os.sep in vehicle or vehicle.startswith((".", "~"))


def vehicle_dir(vehicle: str | os.PathLike, *, relative_to: Path | None = None) -> Path:
    """The folder of a vehicle given by name or path, with a clear error naming what is missing.

    ``relative_to``: the folder a relative path is taken from (a scenario file's folder);
    the working directory when None.
    """
    if isinstance(vehicle, os.PathLike) or is_path_like(str(vehicle)):
        folder = Path(vehicle).expanduser()
        if not folder.is_absolute() and relative_to is not None:
            folder = Path(relative_to) / folder
        return check_vehicle_folder(folder)
    if not isinstance(vehicle, str):
        raise UnknownVehicleError(f"a vehicle is a name or a folder path, found {vehicle!r}")
    folders = vehicle_folders()
    if vehicle not in folders:
        raise UnknownVehicleError(f"unknown vehicle '{vehicle}'; expected one of {', '.join(sorted(folders))}, "
                                  f"or a folder path such as './{vehicle}'")
    return folders[vehicle]


def check_vehicle_folder(folder: Path) -> Path:
    """``folder`` resolved, if it holds a vehicle; else UnknownVehicleError saying what it lacks."""
    if not folder.is_dir():
        raise UnknownVehicleError(f"vehicle folder not found: {folder.absolute()}")
    missing = [f for f in VEHICLE_FILES if not (folder / f).is_file()]
    if missing:
        raise UnknownVehicleError(f"{folder.absolute()} is not a vehicle folder: it has no "
                                  f"{' and no '.join(missing)}")
    return folder.resolve()


def declared_vehicle_name(vehicle: str) -> str:
    """The name a vehicle's ``hydrodynamics.toml`` declares (``[vehicle] name``): what a
    controller file's ``vehicle`` is checked against, so a copied folder keeps its tuning."""
    import tomllib

    from .errors import ConfigError

    path = vehicle_dir(vehicle) / "hydrodynamics.toml"
    try:
        name = tomllib.loads(path.read_text()).get("vehicle", {}).get("name")
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read: {exc}", file=str(path)) from exc
    if not isinstance(name, str):
        raise ConfigError(f"expected a string, found {name!r}", file=str(path), field="vehicle.name")
    return name
