"""Exceptions raised by uwsim. Each message names what was wrong and where."""

from __future__ import annotations


class UwsimError(Exception):
    """Base class of every error uwsim raises on purpose."""


class ConfigError(UwsimError, ValueError):
    """A parameter, model or scenario file (or an argument) is invalid.

    ``file`` and ``field`` locate the problem; the message says what was found
    and what was expected.
    """

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = field
        self.message = message
        where = ": ".join(str(x) for x in (file, field) if x)
        super().__init__(f"{where}: {message}" if where else message)


class UnknownVehicleError(ConfigError):
    """A vehicle name that uwsim does not ship."""


class SimulationDiverged(UwsimError, RuntimeError):
    """The simulated state became non-finite or ran away; the run was stopped."""

    def __init__(self, message: str, *, time: float):
        self.time = time
        super().__init__(message)
