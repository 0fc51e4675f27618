"""Shipped controller settings files load, validate and run one step; bad settings name the field."""

import numpy as np
import pytest

from uwsim import ConfigError, load_params
from uwsim.catalog import vehicle_names
from uwsim.plant.pointmass import make_plant
from uwsim.controllers import (
    CONTROLLER_TYPES,
    ControlContext,
    controller_names,
    make_controller,
    read_controller_file,
)


def controller_vehicles() -> list[tuple[str, str]]:
    """(controller, vehicle) for every shipped settings file: the vehicle its ``vehicle`` field
    names, or every vehicle when it names none (it is meant for any)."""
    cases = []
    for name in controller_names():
        vehicle = read_controller_file(name)[1].vehicle
        cases += [(name, v) for v in ([vehicle] if vehicle else vehicle_names())]
    return cases


def command_bounds(actuators) -> tuple[np.ndarray, np.ndarray]:
    """The actuator command ranges of actuators.toml, in ActuatorSet.names order: thrusters'
    [command_min, command_max] (N, or rad/s for rotors), fins' +-angle_limit (rad)."""
    lo = [t.command_min for t in actuators.thrusters] + [-f.angle_limit for f in actuators.fins]
    hi = [t.command_max for t in actuators.thrusters] + [f.angle_limit for f in actuators.fins]
    if not lo:  # the point mass: velocity inputs, bounded by its controller alone
        return np.full(actuators.n, -np.inf), np.full(actuators.n, np.inf)
    return np.array(lo), np.array(hi)


@pytest.mark.parametrize("name, vehicle", controller_vehicles())
def test_shipped_controller_runs_one_step(name, vehicle):
    """Every controllers/*.toml builds, resets on its vehicle and returns status "ok" and a
    command: a finite body wrench (6), or actuator commands, one per actuator and each finite
    and within its range from the vehicle's actuators.toml (1e-9: round-off of a clipped value)."""
    sim = make_plant(vehicle)
    ctrl = make_controller(name)
    ctrl.reset(ControlContext(params=sim.params, dt=0.1, actuator_names=sim.actuators.names,
                              actuators=sim.actuators, ship_positions=lambda t: np.array([[50.0, 50.0]]),
                              initial_eta=np.array([0.0, 0, 5, 0, 0, 0])))
    nu = np.array([1.5, 0, 0, 0, 0, 0]) if vehicle == "lauv" else np.zeros(6)
    cmd, info = ctrl(0.0, np.array([0.0, 0, 5, 0, 0, 0]), nu)
    assert info.status == "ok"
    assert cmd.wrench_b is not None or cmd.actuators is not None
    if cmd.wrench_b is not None:
        assert cmd.wrench_b.shape == (6,) and np.all(np.isfinite(cmd.wrench_b))
    if cmd.actuators is not None:
        lo, hi = command_bounds(sim.actuators)
        u = np.asarray(cmd.actuators, float)
        assert u.shape == (len(sim.actuators.names),) and np.all(np.isfinite(u))
        assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)


def test_registry_covers_the_controllers():
    for key in ("lauv_pid", "odin_pid", "linear_mpc", "nmpc", "lauv_seed003"):
        assert key in CONTROLLER_TYPES


@pytest.mark.parametrize("name, overrides, field", [
    ("odin_linear_mpc", {"horizon": "20"}, "horizon"),
    ("odin_linear_mpc", {"soft_bounds": [{"state": "pitch", "min": -10.0}]}, "soft_bounds[0].state"),
    ("odin_nmpc", {"solver": "snopt"}, "solver"),
    ("lauv_pid", {"heading_gains": {"kp": -1.0}}, "heading_gains.kp"),
])
def test_bad_settings_name_the_field(name, overrides, field):
    with pytest.raises(ConfigError) as exc:
        make_controller(name, overrides)
    assert field in str(exc.value)


def test_input_vector_length_is_checked_at_reset():
    """A weight vector of the wrong length is refused when the input count is known (reset)."""
    ctrl = make_controller("odin_linear_mpc", {"r_diag": [1e-3] * 5})
    with pytest.raises(ConfigError) as exc:
        ctrl.reset(ControlContext(params=load_params("odin"), dt=0.1))
    assert "r_diag" in str(exc.value)
