"""A run's Rerun recording without a window: a headless Rerun viewer renders it and saves a PNG.

The viewer renders through Vulkan; with no GPU a software driver does (Mesa's lavapipe, Debian's
``mesa-vulkan-drivers``). Used by ``uwsim view RUN --screenshot OUT.png [--time T]``.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

from ..errors import ConfigError, UwsimError


class ViewerUnavailable(UwsimError):
    """The headless Rerun viewer could not start or render (no Vulkan adapter, most often)."""


def vulkan_driver_present() -> bool:
    """Whether a Vulkan driver (ICD) is installed where the Vulkan loader looks on Linux."""
    folders = [Path(p) / "vulkan" / "icd.d" for p in ("/usr/share", "/etc", "/usr/local/share")]
    return any(folder.is_dir() and any(folder.glob("*.json")) for folder in folders)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rerun_executable() -> str:
    """The Rerun viewer binary that ships in the rerun-sdk wheel (found without PATH)."""
    import rerun_cli

    binary = Path(rerun_cli.__file__).with_name("rerun")
    if not binary.is_file():
        raise ViewerUnavailable(f"no Rerun viewer binary at {binary} (reinstall rerun-sdk)")
    return str(binary)


def _end_time(rrd: Path) -> float:
    """The recording's last sim time (s), from the run's summary.json next to it."""
    summary = rrd.with_name("summary.json")
    if not summary.is_file():
        raise ConfigError(f"no summary.json next to {rrd} to take the end time from: give --time", field="--time")
    return float(json.loads(summary.read_text())["metrics"]["sim_time_s"])


def screenshot(rrd: Path, out: Path, *, time_s: float | None = None, size: tuple[int, int] = (1600, 900)) -> dict:
    """Render ``rrd`` at sim time ``time_s`` (default: its end) in a headless viewer and save ``out`` (PNG).

    Returns ``{"path", "time_s", "width", "height"}``; raises :class:`ViewerUnavailable` saying why
    when the viewer cannot start or save.
    """
    import rerun as rr

    rrd, out = Path(rrd).resolve(), Path(out).resolve()
    if out.suffix.lower() != ".png":
        raise ConfigError(f"expected a .png file, found {out.name}", field="--screenshot")
    t = _end_time(rrd) if time_s is None else float(time_s)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        viewer = rr.Viewer.spawn(headless=True, port=_free_port(), hide_welcome_screen=True,
                                 executable_path=_rerun_executable(),
                                 extra_args=["--window-size", f"{size[0]}x{size[1]}"])
    except Exception as exc:
        raise ViewerUnavailable(_why(exc)) from exc
    try:
        viewer.open(str(rrd))
        viewer.set_time("sim_time", duration=t)
        viewer.save_screenshot(str(out))  # the first paint loads the data and lays out the views;
        viewer.save_screenshot(str(out))  # the second has the plots' axes fitted to it
    except Exception as exc:
        raise ViewerUnavailable(_why(exc)) from exc
    finally:
        viewer.quit()
    if not out.is_file():
        raise ViewerUnavailable(f"the viewer reported no error but wrote no {out}")
    from PIL import Image

    with Image.open(out) as image:
        width, height = image.size
    return {"path": out, "time_s": t, "width": width, "height": height}


def _why(exc: Exception) -> str:
    hint = "" if vulkan_driver_present() else (
        "; no Vulkan driver is installed (Debian/Ubuntu: apt-get install mesa-vulkan-drivers for a software one)")
    return f"headless Rerun viewer failed: {type(exc).__name__}: {exc}{hint}"
