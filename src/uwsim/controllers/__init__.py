"""Controllers and their settings files (``controllers/*.toml``).

A settings file names a controller ``type`` and its ``settings``; a scenario
picks a file by name and may override settings. Both are validated against
the type's settings dataclass.
"""

from __future__ import annotations

from ..config import load_typed
from ..errors import ConfigError
from .base import Command, ControlContext, Controller, ControllerInfo, Target
from .files import ControllerFile, controller_names, read_controller_file
from .linear_mpc import (
    LauvSeed003Controller,
    LinearMPCController,
    LinearMPCSettings,
    Seed003Settings,
)
from .nmpc import NMPCController, NMPCSettings
from .open_loop import OpenLoopController, OpenLoopSettings
from .pid import LauvPidController, LauvPidSettings, OdinPidController, OdinPidSettings

CONTROLLER_TYPES: dict[str, tuple[type, type]] = {
    "open_loop": (OpenLoopSettings, OpenLoopController),
    "lauv_pid": (LauvPidSettings, LauvPidController),
    "odin_pid": (OdinPidSettings, OdinPidController),
    "linear_mpc": (LinearMPCSettings, LinearMPCController),
    "nmpc": (NMPCSettings, NMPCController),
    "lauv_seed003": (Seed003Settings, LauvSeed003Controller),
}
"""type name -> (settings dataclass, controller class)."""


def load_controller_config(name: str, overrides: dict | None = None, *, file: str | None = None,
                           field: str = "control", vehicle: str | None = None):
    """(type name, validated settings) of a shipped controller with per-scenario overrides.

    ``vehicle``: the scenario's vehicle, checked against the file's ``vehicle`` when it names one.
    """
    path, spec = read_controller_file(name, file=file, field=f"{field}.controller")
    if spec.type not in CONTROLLER_TYPES:
        raise ConfigError(f"unknown controller type '{spec.type}'; expected one of {list(CONTROLLER_TYPES)}",
                          file=str(path), field="type")
    if vehicle is not None and spec.vehicle is not None and spec.vehicle != vehicle:
        raise ConfigError(f"controller '{name}' is tuned for vehicle '{spec.vehicle}', not '{vehicle}'",
                          file=file, field=f"{field}.controller")
    settings_cls, _ = CONTROLLER_TYPES[spec.type]
    merged = _deep_merge(spec.settings or {}, overrides or {})
    where = file or str(path)
    return spec.type, load_typed(settings_cls, merged, file=where, path=f"{field}.settings")


def make_controller(name: str, overrides: dict | None = None, *, file: str | None = None) -> Controller:
    """Build a controller from its settings file and overrides."""
    type_name, settings = load_controller_config(name, overrides, file=file)
    return CONTROLLER_TYPES[type_name][1](settings)


def _deep_merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for k, v in top.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


__all__ = [
    "CONTROLLER_TYPES",
    "Command",
    "ControlContext",
    "Controller",
    "ControllerFile",
    "ControllerInfo",
    "LauvPidController",
    "LauvSeed003Controller",
    "LinearMPCController",
    "NMPCController",
    "OdinPidController",
    "Target",
    "controller_names",
    "load_controller_config",
    "make_controller",
    "read_controller_file",
]
