"""Gymnasium environments of uwsim scenarios, registered when this package is imported.

- ``uwsim/LAUV-Waypoints-v0``: the LAUV through seed 003's three waypoints at 11 m depth
  (``scenarios/lauv_seed003.toml``), propeller and four fins as actions;
- ``uwsim/ODIN-StationKeeping-v0``: ODIN holding station at 5 m in a 0.3 m/s current
  (``scenarios/odin_station_keeping.toml``), its eight thrusters as actions;
- ``uwsim/Scenario-v0``: any scenario file or shipped name, ``gymnasium.make("uwsim/Scenario-v0",
  scenario="path/to/file.toml")``; or :func:`make_env` without the registry.

Spaces, rewards and endings: :class:`uwsim.envs.vehicle_env.UnderwaterEnv`.
"""

from __future__ import annotations

import gymnasium

from .vehicle_env import RewardWeights, UnderwaterEnv

ENTRY_POINT = "uwsim.envs.vehicle_env:UnderwaterEnv"
REGISTERED = {
    "uwsim/LAUV-Waypoints-v0": {"scenario": "lauv_seed003", "task": "waypoints"},
    "uwsim/ODIN-StationKeeping-v0": {"scenario": "odin_station_keeping", "task": "station_keeping"},
    "uwsim/Scenario-v0": {},
}
"""Environment id -> its default keyword arguments."""


def make_env(scenario, **kwargs) -> UnderwaterEnv:
    """An :class:`UnderwaterEnv` of a scenario (a Scenario, a file path or a shipped name)."""
    return UnderwaterEnv(scenario, **kwargs)


def _register() -> None:
    for env_id, kwargs in REGISTERED.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=ENTRY_POINT, kwargs=kwargs)


_register()

__all__ = ["UnderwaterEnv", "RewardWeights", "make_env", "REGISTERED"]
