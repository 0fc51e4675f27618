"""``uwsim view RUN --screenshot``: a headless Rerun viewer renders a run's recording to a PNG."""

import contextlib
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from uwsim.app.rerun_view import screenshot, vulkan_driver_present
from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario

needs_vulkan = pytest.mark.skipif(not vulkan_driver_present(), reason="no Vulkan driver (ICD) installed; a software "
                                  "one: apt-get install mesa-vulkan-drivers (.ci/run installs it where apt-get works)")
CHASE_VIEW = "chase camera (follows the vehicle)"


def _rerun_only_run(folder, name: str, duration: float):
    s = load_scenario(name).with_changes(duration=duration)
    s = s.with_outputs(mcap=False, plots=False)
    assert run_scenario(s, folder, progress=False)["status"] == "completed"
    return folder / "run.rrd"


def _pixels(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=float)


@needs_vulkan
def test_headless_screenshot_of_a_run(tmp_path):
    rrd = _rerun_only_run(tmp_path / "run", "lauv_open_loop", 1.0)
    report = screenshot(rrd, tmp_path / "shot.png", time_s=0.5)
    assert report["time_s"] == 0.5
    assert report["shots"] < 12  # the picture settled (axes fitted, follow view in place) before the cap
    pixels = _pixels(report["path"])
    assert pixels.shape[:2] == (report["height"], report["width"]) and min(pixels.shape[:2]) >= 400
    assert pixels.std() > 10.0  # drawn views, not a blank frame


@needs_vulkan
def test_chase_view_follows_the_vehicle(tmp_path):
    """Seed 003's LAUV at 1.5 m/s moves 7.5 m between 1 s and 6 s; through the chase camera its
    yellow hull (0.95, 0.75, 0.1) stays where it was in the view (centroid within 5 % of the
    view's width) and large (over 0.3 % of the view: a view fitted to the whole scene shows a speck)."""
    rrd = _rerun_only_run(tmp_path / "run", "lauv_seed003", 6.0)
    centroids = []
    for t in (1.0, 6.0):
        pixels = _pixels(screenshot(rrd, tmp_path / f"chase_{t}.png", time_s=t, view=CHASE_VIEW)["path"])
        r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
        hull = (r > 120) & (g > 0.6 * r) & (g < 0.95 * r) & (b < 0.4 * r)
        assert hull.mean() > 3e-3, f"t = {t} s: hull on {hull.mean():.2%} of the chase view"
        rows, cols = np.nonzero(hull)
        centroids.append(np.array([rows.mean(), cols.mean()]))
        width = pixels.shape[1]
    assert np.linalg.norm(centroids[1] - centroids[0]) < 0.05 * width


@needs_vulkan
def test_unknown_view_is_named(tmp_path):
    from uwsim.errors import ConfigError

    rrd = _rerun_only_run(tmp_path / "run", "lauv_open_loop", 0.5)
    with pytest.raises(ConfigError, match="no view named 'nope'.*chase camera"):
        screenshot(rrd, tmp_path / "shot.png", view="nope")


def _answers(port: int) -> bool:
    import socket

    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


@contextlib.contextmanager
def _web_viewer(rrd):
    """``uwsim view RUN --web --port P`` started, both its ports answering: yields (process, the
    printed URL, http port, grpc port); stopped at the end if still running."""
    from uwsim.app.rerun_view import free_port

    http_port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "uwsim.app.cli", "view", str(rrd.parent), "--web", "--port",
                             str(http_port)], stderr=subprocess.PIPE, text=True, env={**os.environ})
    try:
        first = proc.stderr.readline()
        found = re.search(r"serving the web viewer at (http://localhost:(\d+)/\?url=rerun%2Bhttp%3A%2F%2F"
                          r"localhost%3A(\d+)%2Fproxy)", first)
        assert found and int(found.group(2)) == http_port, first
        grpc_port = int(found.group(3))
        deadline = time.monotonic() + 60.0
        while not (_answers(http_port) and _answers(grpc_port)):
            assert proc.poll() is None and time.monotonic() < deadline, "the web viewer did not start"
            time.sleep(0.3)
        yield proc, found.group(1), http_port, grpc_port
    finally:
        if proc.poll() is None:  # SIGTERM, so that uwsim stops its viewer (SIGKILL would orphan it)
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        proc.stderr.close()


@pytest.mark.parametrize("stop, code", [("SIGINT", 0), ("SIGTERM", 143)])
def test_web_viewer_serves_the_page_and_stops_cleanly(tmp_path, stop, code):
    """``uwsim view RUN --web --port P`` serves Rerun's web viewer (its page and its wasm) and a
    gRPC port (named in the printed URL); Ctrl-C (exit 0) or SIGTERM (143) stops it, and both
    ports are free again."""
    import urllib.request

    rrd = _rerun_only_run(tmp_path / "run", "lauv_open_loop", 0.5)
    with _web_viewer(rrd) as (proc, url, http_port, grpc_port):
        page = urllib.request.urlopen(url, timeout=10).read().decode()
        assert "Rerun" in page and "re_viewer_bg.wasm" in page
        wasm = urllib.request.urlopen(f"http://localhost:{http_port}/re_viewer_bg.wasm", timeout=30).read()
        assert wasm[:4] == b"\0asm" and len(wasm) > 1_000_000
        proc.send_signal(getattr(signal, stop))
        assert proc.wait(timeout=30) == code
        deadline = time.monotonic() + 10.0
        while _answers(http_port) or _answers(grpc_port):
            assert time.monotonic() < deadline, "a port still answers after the stop"
            time.sleep(0.2)


@needs_vulkan
def test_web_viewer_serves_the_recording_with_its_blueprint(tmp_path):
    """A (headless) viewer pointed at the gRPC server of the printed URL gets the run: its
    recording, with the sim_time timeline and the blueprint's views, the chase view among them."""
    import rerun as rr

    from uwsim.app.rerun_view import _rerun_executable, free_port

    rrd = _rerun_only_run(tmp_path / "run", "lauv_open_loop", 0.5)
    with _web_viewer(rrd) as (proc, url, http_port, grpc_port):
        viewer = rr.Viewer.spawn(headless=True, port=free_port(), hide_welcome_screen=True,
                                 executable_path=_rerun_executable())
        try:
            viewer.open(f"rerun+http://localhost:{grpc_port}/proxy")
            deadline = time.monotonic() + 30.0
            while not (state := viewer.get_state()).recordings or not state.views:
                assert time.monotonic() < deadline, "no recording came from the web viewer's server"
                time.sleep(0.5)
            viewer.save_screenshot(str(tmp_path / "shot.png"))  # a paint lays the blueprint out
            state = viewer.get_state()
        finally:
            viewer.quit()
    assert "sim_time" in [t.name for t in state.recordings[0].timelines]
    assert CHASE_VIEW in [v.name for v in state.views] and len(state.views) >= 8
