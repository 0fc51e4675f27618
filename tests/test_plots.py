"""The plots (uwsim.app.plots): every file drawn, references and units where a reader expects them."""

import json

import numpy as np

from uwsim.app.cli import main


def test_a_ship_run_draws_every_plot_with_clearance_and_actuators(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "odin_goal_ship_traffic", "--out", str(out), "--duration", "2", "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plots"] == {"written": ["path.png", "states.png", "actuators.png", "commands.png",
                                            "errors.png"], "error": None}
    import matplotlib.image as mpimg

    for name in summary["plots"]["written"]:
        image = mpimg.imread(out / name)
        assert image.shape[0] > 300 and np.std(image[..., :3]) > 0.02  # drawn, not blank


def test_current_waypoint_and_flat_axes():
    import matplotlib

    matplotlib.use("Agg")
    from uwsim.controllers import Target
    from uwsim.app.plots import _current_targets, _pad_flat_axis

    targets = [Target(np.array([10.0, 0, 0]), 1.0), Target(np.array([10.0, 10, 0]), 1.0)]
    p = np.array([[0, 0, 0], [9.5, 0, 0], [10, 5, 0], [10, 9.5, 0]], dtype=float)
    assert _current_targets(p, targets).tolist() == [0, 1, 1, 1]
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    depth = np.full(10, 10.99)
    ax.plot(depth)
    _pad_flat_axis(ax, depth, 0.5)
    lo, hi = ax.get_ylim()
    assert hi - lo == 1.0 and ax.yaxis.get_major_formatter().get_useOffset() is False
    plt.close(fig)
