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


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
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


def viewer_command(rrd: Path, web_ports: tuple[int, int] | None = None) -> list[str]:
    """The Rerun viewer binary's command that opens ``rrd``: in a window, or with ``web_ports``
    (http, grpc) served to browsers (the web viewer's page on http, the data from a gRPC server)."""
    command = [_rerun_executable(), str(rrd)]
    if web_ports is not None:
        command += ["--web-viewer", "--web-viewer-port", str(web_ports[0]), "--port", str(web_ports[1])]
    return command


def web_viewer_url(http_port: int, grpc_port: int) -> str:
    """The web viewer's page, told where its data are (``?url=`` the gRPC server's proxy)."""
    from urllib.parse import quote

    return f"http://localhost:{http_port}/?url={quote(f'rerun+http://localhost:{grpc_port}/proxy', safe='')}"


def run_viewer(command: list[str], stop_s: float = 10.0) -> int:
    """Run a viewer ``command`` to its end and return its exit code. If this process is stopped
    meanwhile (Ctrl-C; SIGTERM raised as an exception), the viewer is stopped first (SIGTERM, then
    SIGKILL after ``stop_s``) and the exception goes on."""
    import subprocess

    child = subprocess.Popen(command)
    try:
        return child.wait()
    except BaseException:
        child.terminate()
        try:
            child.wait(timeout=stop_s)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        raise


def _end_time(rrd: Path) -> float:
    """The recording's last sim time (s), from the run's summary.json next to it."""
    summary = rrd.with_name("summary.json")
    if not summary.is_file():
        raise ConfigError(f"no summary.json next to {rrd} to take the end time from: give --time", field="--time")
    return float(json.loads(summary.read_text())["metrics"]["sim_time_s"])


def screenshot(rrd: Path, out: Path, *, time_s: float | None = None, size: tuple[int, int] = (1600, 900),
               view: str | None = None) -> dict:
    """Render ``rrd`` at sim time ``time_s`` (default: its end) in a headless viewer and save ``out`` (PNG):
    the whole window, or only the view named ``view`` (a title of the blueprint's views).

    Returns ``{"path", "time_s", "width", "height", "shots"}`` (shots: paints until it settled,
    :func:`_settled_screenshot`); raises :class:`ViewerUnavailable` saying why
    when the viewer cannot start or save.
    """
    import rerun as rr

    rrd, out = Path(rrd).resolve(), Path(out).resolve()
    if out.suffix.lower() != ".png":
        raise ConfigError(f"expected a .png file, found {out.name}", field="--screenshot")
    t = _end_time(rrd) if time_s is None else float(time_s)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        viewer = rr.Viewer.spawn(headless=True, port=free_port(), hide_welcome_screen=True,
                                 executable_path=_rerun_executable(),
                                 extra_args=["--window-size", f"{size[0]}x{size[1]}"])
    except Exception as exc:
        raise ViewerUnavailable(_why(exc)) from exc
    try:
        viewer.open(str(rrd))
        viewer.set_time("sim_time", duration=t, play_state="paused")
        view_id = None
        if view is not None:
            viewer.save_screenshot(str(out))  # one paint lays out the recording's blueprint: its views' ids are final
            view_id = _view_id(viewer, view)
        shots = _settled_screenshot(viewer, out, view_id)
    except ConfigError:
        raise
    except Exception as exc:
        raise ViewerUnavailable(_why(exc)) from exc
    finally:
        viewer.quit()
    if not out.is_file():
        raise ViewerUnavailable(f"the viewer reported no error but wrote no {out}")
    from PIL import Image

    with Image.open(out) as image:
        width, height = image.size
    return {"path": out, "time_s": t, "width": width, "height": height, "shots": shots}


def _view_id(viewer, name: str):
    """The id of the view titled ``name`` in the viewer's recording (ConfigError listing the titles)."""
    views = {v.name: v.view_id for v in viewer.get_state().views}
    if name not in views:
        raise ConfigError(f"no view named {name!r}; the views: {sorted(views)}", field="--view")
    return views[name]


def _settled_screenshot(viewer, out: Path, view_id=None, *, max_shots: int = 12,
                        changed_fraction: float = 1e-3) -> int:
    """Save screenshots to ``out`` until one differs from the last in under ``changed_fraction`` of
    its pixels (at most ``max_shots``); returns how many were taken.

    The first paints have the plots' axes unfitted (the data are still being queried) and the
    follow view gliding to its camera; they settle within a few paints."""
    import numpy as np
    from PIL import Image

    last = None
    for shot in range(1, max_shots + 1):
        viewer.save_screenshot(str(out), view_id=view_id)
        with Image.open(out) as image:
            pixels = np.asarray(image.convert("RGB"), dtype=np.int16)
        if last is not None and last.shape == pixels.shape:
            if np.mean(np.abs(pixels - last).max(axis=-1) > 8) < changed_fraction:
                return shot
        last = pixels
    return max_shots


def _why(exc: Exception) -> str:
    hint = "" if vulkan_driver_present() else (
        "; no Vulkan driver is installed (Debian/Ubuntu: apt-get install mesa-vulkan-drivers for a software one)")
    return f"headless Rerun viewer failed: {type(exc).__name__}: {exc}{hint}"
