"""What solver libraries print, captured instead of reaching the terminal.

OSQP reports some errors with ``c_eprint`` whatever its ``verbose`` setting (for example
"ERROR in osqp_update_data_mat: new KKT matrix is not quasidefinite", once per refused update:
tens of thousands of lines over a run of the LAUV minimum-time NMPC), and CasADi, IPOPT and
FATROP write from C and C++ too (CasADi's Python bindings through ``sys.stdout`` and
``sys.stderr``). :func:`captured` points file descriptors 1 and 2 at a temporary file, and
``sys.stdout`` / ``sys.stderr`` at a buffer, around a solve and hands back what was written,
for the controller's info.

The descriptors are per process: output of other threads during a solve lands in the capture,
and captures in two threads take turns (a lock).
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import tempfile
import threading

_LOCK = threading.Lock()
_FILE = None
_LIBC = ctypes.CDLL(None) if os.name == "posix" else None


def _flush() -> None:
    """Python's and C stdio's buffers out to the descriptor they belong to now (fflush(NULL))."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    if _LIBC is not None:
        _LIBC.fflush(None)


class Capture:
    """The text written to stdout and stderr during a :func:`captured` block (``text``)."""

    text: str = ""


@contextlib.contextmanager
def captured():
    """Within the block, file descriptors 1 and 2 go to a temporary file; the yielded
    :class:`Capture` holds what was written once the block ends."""
    global _FILE
    capture = Capture()
    with _LOCK:
        if _FILE is None:
            _FILE = tempfile.TemporaryFile()
        _flush()
        try:
            saved = os.dup(1), os.dup(2)
        except OSError:  # no descriptors 1 and 2 (a daemon): nothing can reach a terminal
            yield capture
            return
        _FILE.seek(0)
        _FILE.truncate()
        os.dup2(_FILE.fileno(), 1)
        os.dup2(_FILE.fileno(), 2)
        python_side = io.StringIO()  # CasADi's bindings write to sys.stdout / sys.stderr
        try:
            with contextlib.redirect_stdout(python_side), contextlib.redirect_stderr(python_side):
                yield capture
        finally:
            _flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            _FILE.seek(0)
            capture.text = _FILE.read().decode(errors="replace") + python_side.getvalue()


__all__ = ["Capture", "captured"]
