"""Process-wide MuJoCo plumbing: the passive-callback slot and model compilation.

MuJoCo's callbacks are global to the process. uwsim installs its own only while
a Simulator steps, under :data:`CALLBACK_LOCK`, and compiles models with the
slot empty: with a Python callback installed, MuJoCo 4.0's compiler fails with
"engine error: Python exception raised".
"""

from __future__ import annotations

import threading
from contextlib import contextmanager

import mujoco

CALLBACK_LOCK = threading.RLock()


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
