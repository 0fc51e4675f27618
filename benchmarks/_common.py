"""Small helpers the benchmark scripts share: the machine's load average, and a snippet run in a
fresh interpreter."""

from __future__ import annotations

import os
import subprocess
import sys


def load_average(sep: str = ", ") -> str:
    """The 1, 5 and 15 min load averages, two decimals each, joined by ``sep``."""
    return sep.join(f"{v:.2f}" for v in os.getloadavg())


def fresh_python(code: str, src: str | None = None, wrapper: tuple = (), env: dict | None = None) -> str:
    """The standard output of ``code`` run by this interpreter in a new process (under the command
    ``wrapper``, e.g. valgrind's, when given; with ``env`` added to the environment), ``src`` (a
    folder holding a ``uwsim`` package) first on its PYTHONPATH when given; RuntimeError if it fails."""
    env = dict(os.environ, **(env or {}))
    if src:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [src, os.environ.get("PYTHONPATH")]))
    done = subprocess.run([*wrapper, sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"a fresh interpreter ({src or 'this tree'}) failed:\n{done.stderr}")
    return done.stdout
