"""The run folder: claimed by one run at a time, and its JSON written whole or not at all.

A run claims its folder by creating ``.uwsim.lock`` in it with ``O_CREAT | O_EXCL``
(atomic on a local file system): of two runs started at the same moment into the same
folder exactly one gets it, the other gets a :class:`~uwsim.errors.ConfigError`. The lock
holds the owner's process id and host, and goes when the run ends; one left behind is the
mark of a run that was killed (``uwsim repair`` gets its records back and removes it).
"""

from __future__ import annotations

import json
import os
import socket
import tempfile
from pathlib import Path

from ..errors import ConfigError

LOCK_NAME = ".uwsim.lock"
RECORD_NAMES = ("run.mcap", "run.rrd", "summary.json", "states.png", "commands.png", "errors.png")
"""The files a run writes (``--overwrite`` replaces these and nothing else)."""


class FolderTaken(ConfigError):
    """The run folder is another run's (running or killed), or holds files already."""


class RunFolder:
    """A claimed run folder; :meth:`release` (or leaving the ``with`` block) gives it up."""

    def __init__(self, path: Path, created: bool):
        self.path = path
        self._created = created
        self._held = True

    def __enter__(self) -> "RunFolder":
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def release(self) -> None:
        """Remove the lock, and the folder too if this claim created it and nothing was written."""
        if not self._held:
            return
        self._held = False
        (self.path / LOCK_NAME).unlink(missing_ok=True)
        if self._created and not any(self.path.iterdir()):
            self.path.rmdir()


def claim_run_folder(path: Path, *, overwrite: bool = True, field: str = "out_dir") -> RunFolder:
    """Create (if needed) and lock ``path`` for one run.

    ``overwrite=False`` refuses a folder that already holds anything; ``overwrite=True``
    removes the records of an earlier run (:data:`RECORD_NAMES`) and keeps any other file.
    Raises ConfigError naming ``field`` when the folder is another run's, holds a killed
    run, is not empty (without ``overwrite``), or cannot be written.
    """
    path = Path(path)
    created = _make_folder(path, field)
    try:
        fd = os.open(path / LOCK_NAME, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        raise FolderTaken(_owner_message(path), field=field) from None
    except OSError as exc:
        raise ConfigError(f"cannot write the run folder {path}: {exc.strerror}", field=field) from None
    with os.fdopen(fd, "w") as f:
        json.dump({"pid": os.getpid(), "host": socket.gethostname()}, f)
    folder = RunFolder(path, created)
    try:
        _clear(path, overwrite, field)
    except BaseException:
        folder.release()
        raise
    return folder


def _make_folder(path: Path, field: str) -> bool:
    """Create ``path`` (and its parents); True when this call created it."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{path} exists and is not a folder", field=field)
    try:
        path.mkdir(parents=True)
        return True
    except FileExistsError:
        if not path.is_dir():
            raise ConfigError(f"{path} exists and is not a folder", field=field) from None
        return False
    except OSError as exc:
        raise ConfigError(f"cannot create the run folder {path}: {exc.strerror}", field=field) from None


def _clear(path: Path, overwrite: bool, field: str) -> None:
    others = [p for p in path.iterdir() if p.name != LOCK_NAME]
    if others and not overwrite:
        raise FolderTaken(f"run folder already exists and is not empty: {path} (use --overwrite or another "
                          f"{field})", field=field)
    if overwrite:
        for name in RECORD_NAMES:
            (path / name).unlink(missing_ok=True)


def lock_owner(path: Path) -> dict | None:
    """The lock's ``{"pid", "host", "alive"}``, or None when the folder is not locked.

    ``alive`` is True or False for a process on this host, None when it cannot be told
    (another host, or a lock still being written).
    """
    try:
        text = (Path(path) / LOCK_NAME).read_text()
    except FileNotFoundError:
        return None
    try:
        owner = json.loads(text)
        pid, host = int(owner["pid"]), str(owner["host"])
    except (ValueError, KeyError, TypeError):
        return {"pid": None, "host": None, "alive": None}
    return {"pid": pid, "host": host, "alive": _alive(pid) if host == socket.gethostname() else None}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _owner_message(path: Path) -> str:
    owner = lock_owner(path) or {"pid": None, "host": None, "alive": None}
    if owner["alive"] is False:
        return (f"run folder {path} holds a run that was killed (pid {owner['pid']}); `uwsim repair {path}` "
                f"recovers its records, or use another --out")
    who = f" (pid {owner['pid']} on {owner['host']})" if owner["pid"] is not None else ""
    return f"run folder {path} is in use by another uwsim run{who}; use another --out"


def write_json_atomic(path: Path, obj, **dump_kwargs) -> None:
    """Write ``obj`` as JSON to ``path`` atomically (:func:`write_text_atomic`)."""
    write_text_atomic(path, json.dumps(obj, **dump_kwargs))


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename: a
    reader (or a kill at any moment) sees the old file or the new one, never a part."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # as an ordinary file, not mkstemp's owner-only mode
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
