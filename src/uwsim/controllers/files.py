"""Controller settings files (``controllers/*.toml``): where they are and what they declare.

Nothing here imports a controller, so any controller module may read a settings file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..catalog import data_dir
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


def read_controller_file(name: str, *, file: str | None = None,
                         field: str = "control.controller") -> tuple[Path, ControllerFile]:
    """(path, contents) of the shipped settings file ``name``; ``file`` and ``field`` say where
    the name was given (for the error when there is no such file)."""
    path = data_dir("controllers") / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"unknown controller '{name}'; expected one of {controller_names()}",
                          file=file, field=field)
    return path, load_typed(ControllerFile, read_toml(path), file=str(path))
