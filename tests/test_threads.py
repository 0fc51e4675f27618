"""MuJoCo's passive callback is process-global: a Simulator stepping in one thread must
not take it from a user's own model stepping in another (issue 9, section 4).

Every comparison here is between the same computation done twice (alone, then with
the other thread running), so it is exact: the bound is 0, not a tolerance.
"""

import threading

import mujoco
import numpy as np
import pytest

from uwsim import Simulator
from uwsim.dynamics.currents import ConstantCurrent, FieldCurrent
from uwsim.plant.mjutil import CallbackReplaced

USER_XML = """
<mujoco><option timestep="0.001"/>
  <worldbody><body><freejoint/><geom type="sphere" size="0.1" mass="1"/></body></worldbody>
</mujoco>"""
USER_STEPS = 20_000


def user_run(model, data, calls):
    """The user's own model: a linear damper in their passive callback, stepped USER_STEPS times."""
    mujoco.mj_resetData(model, data)
    data.qvel[:] = [1.0, 0.5, 0.0, 0.0, 0.0, 2.0]
    for _ in range(USER_STEPS):
        mujoco.mj_step(model, data)
    return data.qpos.copy(), calls[0]


def make_user():
    model = mujoco.MjModel.from_xml_string(USER_XML)
    data = mujoco.MjData(model)
    calls = [0]

    def damper(m, d):
        if d is data:
            calls[0] += 1
            d.qfrc_passive[:] -= 0.5 * d.qvel

    return model, data, calls, damper


def make_simulator(current, actuators=False):
    """Built before the other thread steps: MuJoCo's compiler cannot run with a Python callback
    in the slot, so a Simulator empties it while it compiles its model (uwsim.plant.mjutil).
    ``actuators``: driven through its propeller and fins too (the compiled loop steps them)."""
    sim = Simulator("lauv", dt=0.005, current=current)
    sim.reset(eta=[0, 0, 5, 0, 0, 0], nu=[1.0, 0, 0, 0, 0, 0.1])
    sim.apply_body_wrench([8.0, 0, 0, 0, 0, 0.5])
    if actuators:
        sim.set_actuator_commands([150.0, 0.05, -0.05, 0.02, 0.0])
    return sim


def simulator_run(sim):
    sim.step(2000)
    return sim.eta.copy()


@pytest.mark.parametrize("actuators", [False, True], ids=["wrench", "actuators"])
@pytest.mark.parametrize("current", [ConstantCurrent([0.2, 0.0, 0.0]),  # compiled callback
                                     FieldCurrent(lambda t, p: np.array([0.2, 0.1 * np.sin(t), 0.0]))],
                         ids=["compiled", "python"])
def test_user_callback_in_another_thread_keeps_working(current, actuators):
    model, data, calls, damper = make_user()
    mujoco.set_mjcb_passive(damper)
    try:
        alone_qpos, alone_calls = user_run(model, data, calls)
        assert alone_calls == USER_STEPS  # Euler: one passive call per step
        sim_alone = simulator_run(make_simulator(current, actuators))

        calls[0] = 0
        result = {}
        sim = make_simulator(current, actuators)
        worker = threading.Thread(target=lambda: result.update(user=user_run(model, data, calls)))
        worker.start()
        sim_eta = simulator_run(sim)
        worker.join()
    finally:
        mujoco.set_mjcb_passive(None)
    qpos, n_calls = result["user"]
    assert n_calls == USER_STEPS
    np.testing.assert_array_equal(qpos, alone_qpos)
    np.testing.assert_array_equal(sim_eta, sim_alone)


def test_callback_replaced_while_stepping_is_an_error():
    """A callback set while the Simulator steps (here from inside its own current field,
    which runs within the step) takes the water away: that is raised, not ignored, and the
    replacement is left in place."""
    def intruder(m, d):
        pass

    def field(t, p):
        if t > 0.05 and mujoco.get_mjcb_passive() is not intruder:
            mujoco.set_mjcb_passive(intruder)
        return np.zeros(3)

    sim = Simulator("lauv", dt=0.005, current=FieldCurrent(field))
    sim.reset(eta=[0, 0, 5, 0, 0, 0])
    try:
        with pytest.raises(CallbackReplaced, match="replaced"):
            sim.step(40)
        assert mujoco.get_mjcb_passive() is intruder
    finally:
        mujoco.set_mjcb_passive(None)
