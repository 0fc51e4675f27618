"""Controller settings files (``controllers/*.toml`` or the user's own): where they are and
what they declare.

Nothing here imports a controller, so any controller module may read a settings file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..catalog import data_dir, is_path_like
from ..config import load_typed, read_toml
from ..errors import ConfigError


@dataclass(frozen=True)
class ControllerFile:
    name: str
    type: str
    description: str = ""
    vehicle: str | None = None  # the vehicle these settings are tuned for (None: any)
    settings: dict | None = None


def controller_names() -> list[str]:
    """Names of the shipped controller settings files."""
    return sorted(p.stem for p in data_dir("controllers").glob("*.toml"))


def controller_file(name: str, *, file: str | None = None, field: str = "control.controller") -> Path:
    """The settings file of a controller given by shipped name or by path (a ``.toml``, or a
    name with a folder in it); ``file`` and ``field`` say where the name was given."""
    if name.endswith(".toml") or is_path_like(name):
        path = Path(name).expanduser()
        if not path.is_file():
            raise ConfigError(f"controller file not found: {path.absolute()}", file=file, field=field)
        return path
    path = data_dir("controllers") / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"unknown controller '{name}'; expected one of {controller_names()} "
                          f"or the path of a controller file", file=file, field=field)
    return path


def read_controller_file(name: str, *, file: str | None = None,
                         field: str = "control.controller") -> tuple[Path, ControllerFile]:
    """(path, contents) of a controller settings file given by shipped name or path
    (:func:`controller_file`)."""
    path = controller_file(name, file=file, field=field)
    return path, load_typed(ControllerFile, read_toml(path), file=str(path))
