"""``uwsim view RUN --screenshot``: a headless Rerun viewer renders a run's recording to a PNG."""

import dataclasses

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
    s = dataclasses.replace(s, outputs=dataclasses.replace(s.outputs, mcap=False, plots=False))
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
