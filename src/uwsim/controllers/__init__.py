"""Controllers and their settings files (``controllers/*.toml``, or the user's own).

A settings file names a controller ``type`` and its ``settings``; a scenario
picks a file by shipped name or by path (relative to the scenario file) and may
override settings. ``type`` is a shipped type (:data:`CONTROLLER_TYPES`), an
import path ``"package.module:Class"`` (a ``module.py`` next to the settings
file is found first), or the name of an entry point in the group
``uwsim.controllers``. A user's class takes its settings as a dataclass named
by its ``Settings`` attribute (validated like the shipped ones) or, without one,
as a plain dict. The protocol it follows is :class:`Controller`.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import sys
from collections.abc import Mapping
from dataclasses import is_dataclass
from pathlib import Path

from ..config import load_typed
from ..errors import ConfigError
from .base import Command, ControlContext, Controller, ControllerInfo, Target
from .files import ControllerFile, controller_file, controller_names, read_controller_file

_SHIPPED = {  # type name -> (module, settings class, controller class); a module is imported when used
    "open_loop": ("open_loop", "OpenLoopSettings", "OpenLoopController"),
    "lauv_pid": ("pid", "LauvPidSettings", "LauvPidController"),
    "odin_pid": ("pid", "OdinPidSettings", "OdinPidController"),
    "linear_mpc": ("linear_mpc", "LinearMPCSettings", "LinearMPCController"),
    "nmpc": ("nmpc", "NMPCSettings", "NMPCController"),
    "lauv_seed003": ("linear_mpc", "Seed003Settings", "LauvSeed003Controller"),
    "plan": ("plan_playback", "PlanSettings", "PlanController"),
    "pointmass_mpc": ("pointmass_mpc", "PointMassMPCSettings", "PointMassMPC"),
}
_ON_FIRST_USE = {cls: module for module, *classes in _SHIPPED.values() for cls in classes}


def __getattr__(name: str):
    """The shipped controller and settings classes, their module imported on first use (a run
    loads only its own controller's solvers: CasADi, OSQP, DAQP ...)."""
    if name in _ON_FIRST_USE:
        value = getattr(importlib.import_module(f".{_ON_FIRST_USE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _ShippedTypes(Mapping):
    """type name -> (settings dataclass, controller class), each module imported when looked up."""

    def __getitem__(self, type_name: str) -> tuple[type, type]:
        module, settings_cls, controller_cls = _SHIPPED[type_name]
        return __getattr__(settings_cls), __getattr__(controller_cls)

    def __iter__(self):
        return iter(_SHIPPED)

    def __len__(self) -> int:
        return len(_SHIPPED)


CONTROLLER_TYPES: Mapping[str, tuple[type, type]] = _ShippedTypes()
"""type name -> (settings dataclass, controller class)."""


def shipped_type_of(settings) -> str | None:
    """The shipped type whose settings class ``settings`` is an instance of, or None (a user's),
    importing no controller module (one whose settings exist is loaded already)."""
    for type_name, (module, settings_cls, _) in _SHIPPED.items():
        loaded = sys.modules.get(f"{__name__}.{module}")
        if loaded is not None and isinstance(settings, getattr(loaded, settings_cls)):
            return type_name
    return None


ENTRY_POINT_GROUP = "uwsim.controllers"


def controller_type(type_name: str, *, file: str) -> tuple[type | None, type]:
    """(settings dataclass or None, controller class) of a shipped type, an import path or an entry point."""
    if type_name in CONTROLLER_TYPES:
        return CONTROLLER_TYPES[type_name]
    if ":" in type_name:
        cls = _import_class(type_name, Path(file).parent, file=file)
    else:
        points = {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
        if type_name not in points:
            raise ConfigError(f"unknown controller type '{type_name}'; expected one of {list(CONTROLLER_TYPES)}, "
                              f"an import path 'package.module:Class' or an entry point of group "
                              f"'{ENTRY_POINT_GROUP}' (installed: {sorted(points)})", file=file, field="type")
        try:
            cls = points[type_name].load()
        except Exception as exc:
            raise ConfigError(f"entry point '{type_name}' failed to load: {type(exc).__name__}: {exc}",
                              file=file, field="type") from exc
    missing = [m for m in ("reset", "__call__") if not callable(getattr(cls, m, None))]
    if not isinstance(cls, type) or missing:
        raise ConfigError(f"'{type_name}' is not a controller class (needs reset(context) and "
                          f"__call__(t, eta, nu); missing {missing or 'a class'})", file=file, field="type")
    settings_cls = getattr(cls, "Settings", None)
    if settings_cls is not None and not is_dataclass(settings_cls):
        raise ConfigError(f"{cls.__name__}.Settings must be a dataclass", file=file, field="type")
    return settings_cls, cls


def _import_class(path: str, folder: Path, *, file: str) -> type:
    """The class of ``"module:Class"``; ``module.py`` in ``folder`` (the settings file's) comes first."""
    module_name, _, attr = path.partition(":")
    local = folder / (module_name.replace(".", "/") + ".py")
    try:
        if local.is_file():
            key = f"uwsim_user_controller_{abs(hash(str(local.resolve())))}"
            module = sys.modules.get(key)
            if module is None:
                spec = importlib.util.spec_from_file_location(key, local)
                module = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(module)
                sys.modules[key] = module
        else:
            module = importlib.import_module(module_name)
    except Exception as exc:
        raise ConfigError(f"cannot import '{module_name}' (looked for {local} and on sys.path): "
                          f"{type(exc).__name__}: {exc}", file=file, field="type") from exc
    if not hasattr(module, attr):
        raise ConfigError(f"module '{module_name}' has no '{attr}'", file=file, field="type")
    return getattr(module, attr)


def load_controller_config(name: str, overrides: dict | None = None, *, file: str | None = None,
                           field: str = "control", vehicle: str | None = None):
    """(controller class, validated settings) of a controller file with per-scenario overrides.

    ``vehicle``: the name the scenario's vehicle declares (its ``hydrodynamics.toml``), checked
    against the file's ``vehicle`` when it names one.
    """
    path, spec = read_controller_file(name, file=file, field=f"{field}.controller")
    settings_cls, cls = controller_type(spec.type, file=str(path))
    if vehicle is not None and spec.vehicle is not None and spec.vehicle != vehicle:
        raise ConfigError(f"controller '{name}' is tuned for vehicle '{spec.vehicle}', not '{vehicle}'",
                          file=file, field=f"{field}.controller")
    merged = _deep_merge(spec.settings or {}, overrides or {})
    if settings_cls is None:
        return cls, merged
    return cls, load_typed(settings_cls, merged, file=file or str(path), path=f"{field}.settings")


def make_controller(name: str, overrides: dict | None = None, *, file: str | None = None) -> Controller:
    """Build a controller from its settings file and overrides."""
    cls, settings = load_controller_config(name, overrides, file=file)
    return cls(settings)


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
    "NMPCSettings",
    "LinearMPCSettings",
    "OdinPidController",
    "OpenLoopSettings",
    "Target",
    "controller_file",
    "controller_names",
    "controller_type",
    "load_controller_config",
    "make_controller",
    "shipped_type_of",
]
