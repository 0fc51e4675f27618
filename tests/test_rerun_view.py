"""``uwsim view RUN --screenshot``: a headless Rerun viewer renders a run's recording to a PNG."""

import dataclasses

import numpy as np
import pytest

from uwsim.app.rerun_view import screenshot, vulkan_driver_present
from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario


@pytest.mark.skipif(not vulkan_driver_present(), reason="no Vulkan driver (ICD) installed; a software one: "
                    "apt-get install mesa-vulkan-drivers (.ci/run installs it where apt-get works)")
def test_headless_screenshot_of_a_run(tmp_path):
    from PIL import Image

    s = load_scenario("lauv_open_loop").with_changes(duration=1.0)
    s = dataclasses.replace(s, outputs=dataclasses.replace(s.outputs, mcap=False, plots=False))
    assert run_scenario(s, tmp_path / "run", progress=False)["status"] == "completed"
    report = screenshot(tmp_path / "run" / "run.rrd", tmp_path / "shot.png", time_s=0.5)
    assert report["time_s"] == 0.5
    pixels = np.asarray(Image.open(report["path"]).convert("RGB"), dtype=float)
    assert pixels.shape[:2] == (report["height"], report["width"]) and min(pixels.shape[:2]) >= 400
    assert pixels.std() > 10.0  # drawn views, not a blank frame
