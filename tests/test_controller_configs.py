"""Shipped controller settings files load, validate and run one step; bad settings name the field."""

import numpy as np
import pytest

from uwsim import ConfigError, load_params
from uwsim.catalog import vehicle_names
from uwsim.controllers import (
    CONTROLLER_TYPES,
    ControlContext,
    controller_names,
    make_controller,
    read_controller_file,
)


def declared_vehicles(name: str) -> list[str]:
    """The vehicle a settings file declares, or every vehicle for a file that declares none."""
    return [v] if (v := read_controller_file(name)[1].vehicle) else vehicle_names()


@pytest.mark.parametrize("name, vehicle", [(n, v) for n in controller_names() for v in declared_vehicles(n)])
def test_shipped_controller_runs_one_step(name, vehicle):
    """Every controllers/*.toml builds, resets for its vehicle and returns a finite 6-vector wrench
    with status "ok"."""
    ctrl = make_controller(name)
    ctrl.reset(ControlContext(params=load_params(vehicle), dt=0.1,
                              ship_positions=lambda t: np.array([[50.0, 50.0]])))
    nu = np.array([1.5, 0, 0, 0, 0, 0]) if vehicle == "lauv" else np.zeros(6)
    cmd, info = ctrl(0.0, np.array([0.0, 0, 5, 0, 0, 0]), nu)
    if cmd.wrench_b is not None:
        assert cmd.wrench_b.shape == (6,) and np.all(np.isfinite(cmd.wrench_b))
    assert info.status == "ok"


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
