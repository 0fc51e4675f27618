"""Where compiled code lives and what compiles it: shared by the plant's native callback and
the controllers' generated code (both build on first use and cache their libraries: the plant's
by a hash of its C source, the controllers' by a hash of each CasADi Function's serialization)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path


def cache_dir() -> Path:
    """The per-user cache of built libraries: ``$XDG_CACHE_HOME/uwsim`` (default ``~/.cache/uwsim``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "uwsim"


COMPILERS = ("cc", "gcc", "clang")


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else the first of COMPILERS on the PATH; None when there is none."""
    for name in (os.environ.get("CC"), *COMPILERS):
        if name and shutil.which(name):
            return name
    return None
