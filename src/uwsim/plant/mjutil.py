"""Process-wide MuJoCo plumbing: the passive-callback slot and model compilation.

MuJoCo's callbacks are global to the process. uwsim installs its own only while
a Simulator steps, under :data:`CALLBACK_LOCK`, and compiles models with the
slot empty: with a Python callback installed, MuJoCo 4.0's compiler fails with
"engine error: Python exception raised".

Other MuJoCo users in the same process (another thread stepping its own model
with its own passive callback) keep working: while a Simulator steps,
:func:`water_callback` forwards every call for another MjData to the callback
that was in the slot before. A callback *installed* by another thread while a
Simulator steps would silently take the water away from it; that is detected
when the block ends and raised as :class:`CallbackReplaced`. Compiling a model
(building a Simulator) still empties the slot for the compile: MuJoCo's compiler
fails with any Python callback installed, so build Simulators before another
thread starts stepping with a Python callback of its own.
"""

from __future__ import annotations

import ctypes
import threading
from contextlib import contextmanager

import mujoco

from ..errors import UwsimError

CALLBACK_LOCK = threading.RLock()


class CallbackReplaced(UwsimError, RuntimeError):
    """Another thread set MuJoCo's passive callback while a Simulator was stepping."""


def _call(callback, m, d) -> None:
    """Call a passive callback as MuJoCo would: a ctypes function gets the raw pointers."""
    if isinstance(callback, ctypes._CFuncPtr):
        callback(m._address, d._address)
    else:
        callback(m, d)


def _dispatcher(owner_data, callback, previous):
    """One passive callback serving ``owner_data`` with ``callback`` and everyone else with ``previous``."""
    def dispatch(m, d):
        _call(callback if d is owner_data else previous, m, d)

    return dispatch


@contextmanager
def water_callback(owner_data, callback):
    """Within the block, ``callback`` serves ``owner_data``'s passive forces.

    With the slot empty the callback is installed as it is (a ctypes function is
    then called by MuJoCo directly, at no Python cost). With another callback in
    the slot (a user's own, perhaps stepping in another thread), a Python
    dispatcher goes in instead and forwards every other MjData to it. Raises
    :class:`CallbackReplaced` if the slot was changed during the block (the
    steps then went without uwsim's water); the other callback is left in place.
    """
    with CALLBACK_LOCK:
        previous = mujoco.get_mjcb_passive()
        installed = callback if previous is None else _dispatcher(owner_data, callback, previous)
        mujoco.set_mjcb_passive(installed)
        try:
            yield
        finally:
            now = mujoco.get_mjcb_passive()
            if now is installed:
                mujoco.set_mjcb_passive(previous)
        if now is not installed:
            raise CallbackReplaced(
                "MuJoCo's passive callback was replaced (by another thread?) while a uwsim Simulator "
                "was stepping, so those steps had no hydrodynamics; install your own callback before "
                "the Simulator steps, or step in the same thread")


@contextmanager
def passive_callback(callback):
    """Install ``callback`` in MuJoCo's passive slot for the block, then restore the previous one."""
    with CALLBACK_LOCK:
        previous = mujoco.get_mjcb_passive()
        mujoco.set_mjcb_passive(callback)
        try:
            yield
        finally:
            mujoco.set_mjcb_passive(previous)


def compile_model(*, path: str | None = None, xml: str | None = None) -> mujoco.MjModel:
    """Compile an MJCF file or string with no passive callback installed."""
    with passive_callback(None):
        if path is not None:
            return mujoco.MjModel.from_xml_path(path)
        return mujoco.MjModel.from_xml_string(xml)
