"""uwsim: underwater vehicles in MuJoCo with exact Fossen hydrodynamics and MPC.

The names below are the public API. ``Simulator`` and ``load_params`` load MuJoCo, so they
are imported on first use: importing a controller or the dynamics alone does not load it.
"""

import importlib

from .catalog import vehicle_names
from .dynamics.currents import ConstantCurrent, FieldCurrent, GaussMarkovChannel, GaussMarkovCurrent
from .errors import ConfigError, SimulationDiverged, UnknownVehicleError, UwsimError
from .dynamics.params import VehicleParams

__version__ = "0.1.0"

_ON_FIRST_USE = {"Simulator": ".plant.simulator", "load_params": ".plant.vehicle_files"}


def __getattr__(name: str):
    if name in _ON_FIRST_USE:
        value = getattr(importlib.import_module(_ON_FIRST_USE[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "Simulator",
    "VehicleParams",
    "load_params",
    "vehicle_names",
    "ConstantCurrent",
    "FieldCurrent",
    "GaussMarkovChannel",
    "GaussMarkovCurrent",
    "ConfigError",
    "SimulationDiverged",
    "UnknownVehicleError",
    "UwsimError",
]
