"""uwsim: underwater vehicles in MuJoCo with exact Fossen hydrodynamics and MPC."""

from .catalog import vehicle_names
from .currents import ConstantCurrent, FieldCurrent, GaussMarkovChannel, GaussMarkovCurrent
from .errors import ConfigError, SimulationDiverged, UnknownVehicleError, UwsimError
from .params import VehicleParams, load_params
from .simulator import Simulator

__version__ = "0.1.0"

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
