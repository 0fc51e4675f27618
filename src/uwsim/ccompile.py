"""Where compiled code lives and what compiles it: shared by the plant's native callback and
the controllers' generated code (both build on first use and cache their libraries: the plant's
by a hash of its C source, the controllers' by a hash of each CasADi Function's serialization)."""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
from pathlib import Path


def cache_dir() -> Path:
    """The per-user cache of built libraries: ``$XDG_CACHE_HOME/uwsim`` (default ``~/.cache/uwsim``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "uwsim"


def library_key(parts: list[bytes], cc: str, flags) -> str:
    """A compiled library's cache key: a hash of what it is built from (``parts``: its source, or
    what stands for it), the platform and the compiler with its flags (16 hex digits)."""
    return hashlib.sha256(b"\0".join([*parts, platform.platform().encode(), platform.machine().encode(),
                                      cc.encode(), " ".join(flags).encode()])).hexdigest()[:16]


COMPILERS = ("cc", "gcc", "clang")


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else the first of COMPILERS on the PATH; None when there is none."""
    for name in (os.environ.get("CC"), *COMPILERS):
        if name and shutil.which(name):
            return name
    return None
