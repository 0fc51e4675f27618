"""Every solver in uwsim.controllers and uwsim.plant.allocation is silent by default (issue 9, section 4).

OSQP, IPOPT, CasADi's sqpmethod and its QP solvers, FATROP and CasADi's own evaluation warnings
print from C and C++, so the check is at file-descriptor level (pytest's capfd): nothing may reach
stdout or stderr. What a solver has to say goes to the controller's info (``status``,
``extra["solver_status"]``). The LAUV minimum-time NMPC is the case that printed (CasADi's "NaN
detected" evaluation warnings from sqpmethod, once per failed evaluation: 36 lines in 100 steps).
"""

import ctypes
import os

import numpy as np
import pytest

from uwsim import Simulator
from uwsim.plant.allocation import ActuatorAllocator
from uwsim.controllers import make_controller
from uwsim.controllers.base import ControlContext
from uwsim.solver_output import captured

STEPS = 10
NMPC_CASES = {  # controller, overrides: each NMPC solver, minimum time where it can
    "ipopt": ("lauv_nmpc", {"solver": "ipopt", "mode": "min_time"}),
    "sqp_osqp": ("lauv_nmpc", {"solver": "sqp", "qpsol": "osqp", "mode": "min_time"}),
    "rti": ("lauv_nmpc", {"solver": "rti", "mode": "min_time"}),
    "rti_compiled": ("lauv_nmpc", {"solver": "rti_compiled"}),  # runs uncaptured on generated C
    "fatrop": ("lauv_nmpc_fatrop", {}),
    "linear_condensed": ("lauv_linear_mpc", {"formulation": "condensed"}),
    "linear_sparse": ("lauv_linear_mpc", {"formulation": "sparse"}),
    "seed003": ("lauv_seed003", {}),
}


def run_steps(controller, overrides, steps=STEPS):
    """Infos of ``steps`` closed-loop steps of a LAUV controller at 1.5 m/s, the goal 30 m ahead and
    5 m to starboard."""
    sim = Simulator("lauv", dt=0.01, integrator="RK4")
    sim.reset([0, 0, 5, 0, 0, 0], [1.5, 0, 0, 0, 0, 0])
    settings = overrides | ({"min_time": {"goal": [30.0, 5.0]}, "follow_targets": False}
                            if overrides.get("mode") == "min_time" else {})
    ctrl = make_controller(controller, settings)
    ctrl.reset(ControlContext(params=sim.params, dt=0.1, actuator_names=sim.actuators.names, actuators=sim.actuators))
    infos = []
    for _ in range(steps):
        cmd, info = ctrl(sim.time, sim.eta, sim.nu)
        infos.append(info)
        if cmd.wrench_b is not None:
            sim.apply_body_wrench(cmd.wrench_b)
        if cmd.actuators is not None:
            sim.set_actuator_commands(cmd.actuators)
        sim.step(10)
    return infos


@pytest.mark.parametrize("case", list(NMPC_CASES))
def test_controller_solvers_print_nothing(case, capfd):
    """Ten steps of each MPC solver with default settings: nothing on stdout or stderr, a status
    in every step's info."""
    infos = run_steps(*NMPC_CASES[case])
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert all(isinstance(info.status, str) and info.status for info in infos)


def test_qp_allocator_prints_nothing(capfd):
    """The LAUV's QP allocator (OSQP) over wrenches it can and cannot meet: silent."""
    sim = Simulator("lauv")
    allocator = ActuatorAllocator(sim.actuators, "qp")
    rng = np.random.default_rng(0)
    for tau in rng.uniform(-200.0, 200.0, (20, 6)):
        allocator.allocate(tau, sim.nu)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_captured_output_goes_to_the_capture(capfd):
    """uwsim.solver_output.captured takes C stdio (printf), raw writes to fd 2 and Python-level
    writes alike, hands them back, and lets nothing through (POSIX: printf from libc)."""
    with captured() as printed:
        ctypes.CDLL(None).printf(b"from C\n")
        os.write(2, b"to fd 2\n")
        print("from Python")
    assert capfd.readouterr() == ("", "")
    assert printed.text.splitlines() == ["from C", "to fd 2", "from Python"]
