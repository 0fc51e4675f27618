"""The MPC's safe fallback is the controller settings file its settings name, never a choice
by vehicle name; with none named, the one PID file that declares the vehicle."""

import numpy as np
import pytest

from uwsim import ConfigError, load_params
from uwsim.controllers import (ControlContext, NMPCController, NMPCSettings, OdinPidController,
                               controller_names, load_controller_config, make_controller,
                               read_controller_file)
from uwsim.controllers.mpc_common import FallbackSettings
from uwsim.controllers.pid import safe_controller_for

MPC_TYPES = ("linear_mpc", "nmpc")


def test_bluerov2_mpc_falls_back_to_bluerov2_pid():
    """bluerov2_nmpc names bluerov2_pid; after a forced failure past the shifted plan the applied
    wrench is that PID's wrench towards the MPC's reference (steady_input of the body wrench is
    the identity, clipped to the MPC's input bounds)."""
    ctrl = make_controller("bluerov2_nmpc", {"fallback": {"max_shift": 0}})
    ctrl.reset(ControlContext(params=load_params("bluerov2"), dt=0.1))
    _, pid_settings = load_controller_config("bluerov2_pid")
    assert isinstance(ctrl.fallback.safe, OdinPidController)
    assert ctrl.fallback.safe.settings == pid_settings
    x = np.array([0.5, -0.3, 5.2, 0.0, 0.0, 0.1, 0, 0, 0, 0, 0, 0])
    ctrl.fail_next = 1
    cmd, info = ctrl(0.0, x[:6], x[6:])
    assert info.status == "fallback_safe"
    pid = OdinPidController(pid_settings)
    pid.reset(ControlContext(params=load_params("bluerov2"), dt=0.1))
    expected = pid.track(x, ctrl.reference(0.0, x)).wrench_b
    np.testing.assert_allclose(cmd.wrench_b, np.clip(expected, ctrl.u_min, ctrl.u_max), rtol=1e-12, atol=1e-12)

@pytest.mark.parametrize("name", [n for n in controller_names() if read_controller_file(n)[1].type in MPC_TYPES])
def test_every_shipped_mpc_names_a_fallback_for_its_own_vehicle(name):
    _, spec = read_controller_file(name)
    fallback = spec.settings["fallback"]["controller"]
    assert read_controller_file(fallback)[1].vehicle == spec.vehicle
    assert safe_controller_for(load_params(spec.vehicle), fallback) is not None


def test_without_a_name_the_pid_file_declaring_the_vehicle_is_chosen():
    for vehicle, pid in (("odin", "odin_pid"), ("lauv", "lauv_pid"), ("bluerov2", "bluerov2_pid")):
        safe = safe_controller_for(load_params(vehicle))
        assert safe.settings == load_controller_config(pid)[1]


def test_bad_fallbacks_are_refused_with_the_reason():
    params = load_params("bluerov2")
    with pytest.raises(ConfigError, match="tuned for vehicle 'lauv', not 'bluerov2'"):
        safe_controller_for(params, "lauv_pid")
    with pytest.raises(ConfigError, match="type 'nmpc'; a fallback must be one of"):
        safe_controller_for(params, "bluerov2_nmpc")
    with pytest.raises(ConfigError, match="unknown controller 'no_such_pid'"):
        safe_controller_for(params, "no_such_pid")
    with pytest.raises(ConfigError, match="0 PID settings files declare vehicle 'my_auv'.*fallback.controller"):
        safe_controller_for(params.replace(name="my_auv"))
    ctrl = NMPCController(NMPCSettings(solver="rti", fallback=FallbackSettings(controller="odin_pid")))
    with pytest.raises(ConfigError, match="tuned for vehicle 'odin', not 'bluerov2'"):
        ctrl.reset(ControlContext(params=params, dt=0.1))
