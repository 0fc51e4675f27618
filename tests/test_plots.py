"""The plots (uwsim.app.plots): every file drawn, references and units where a reader expects them."""

import json

import numpy as np
import pytest

from uwsim.app.cli import main


def test_a_ship_run_draws_every_plot(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "odin_goal_ship_traffic", "--out", str(out), "--duration", "2", "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plots"] == {"written": ["path.png", "states.png", "actuators.png", "commands.png",
                                            "errors.png"], "error": None}
    import matplotlib.image as mpimg

    for name in summary["plots"]["written"]:
        image = mpimg.imread(out / name)
        assert image.shape[0] > 200 and np.std(image[..., :3]) > 0.02  # drawn, not blank (actuators.png:
        # a note, the wrench going to the body directly)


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


def _run_series(tmp_path, scenario: str, duration: str, monkeypatch=None):
    """A short run of a shipped scenario and its plots' series (and, with monkeypatch, its figures)."""
    import math

    from uwsim.app import plots
    from uwsim.app.scenario import load_scenario
    from uwsim.controllers import Target

    out = tmp_path / scenario
    assert main(["run", scenario, "--out", str(out), "--duration", duration, "--no-progress"]) == 0
    from uwsim.app.records_read import read_messages

    states, wrenches = [], []
    for topic, _, msg in read_messages(out / "run.mcap", topics=["/uwsim/state", "/uwsim/wrench"]):
        (states if topic == "/uwsim/state" else wrenches).append(msg)
    rows = [(s["t"], s["eta"], s["nu"], w["wrench"]) for s, w in zip(states, wrenches)]
    scen = load_scenario(scenario)
    targets = [Target(np.array(w.position), w.tolerance, None if w.heading_deg is None else math.radians(w.heading_deg))
               for w in scen.waypoints]
    return plots._Series(rows, targets, scen, out / "run.mcap"), rows, targets, scen, out


def test_odin_heading_error_is_against_the_waypoint_heading_not_the_bearing(tmp_path):
    from uwsim.app.plots import _euler_reference

    run, *_ = _run_series(tmp_path, "odin_horizontal_set_only", "1")
    heading_ref = _euler_reference(run)[2]  # the waypoint at (4, 3) lies at a bearing of 37 deg
    assert np.allclose(np.degrees(heading_ref), -90.0)  # its heading_deg


def test_odin_heading_reference_without_records_is_the_waypoint_heading(tmp_path):
    from uwsim.app.plots import _euler_reference, _Series
    from uwsim.app.scenario import load_scenario
    from uwsim.controllers import Target

    rows = [(0.1 * k, [0.1 * k, 0, 2, 0, 0, 0], [0.0] * 6, [0.0] * 6) for k in range(5)]
    targets = [Target(np.array([4.0, 3.0, 2.0]), 0.3, np.radians(-90.0))]
    run = _Series(rows, targets, load_scenario("odin_horizontal_set_only"), tmp_path / "no.mcap")
    assert np.allclose(np.degrees(_euler_reference(run)[2]), -90.0)
    run = _Series(rows, [Target(np.array([4.0, 3.0, 2.0]), 0.3)], None, tmp_path / "no.mcap")
    assert _euler_reference(run)[2] is None  # no heading to hold: none, not the bearing


def test_lauv_position_is_drawn_against_its_waypoint_and_heading_against_the_line_of_sight(tmp_path):
    from uwsim.app.plots import _euler_reference, _reference_position

    run, *_ = _run_series(tmp_path, "lauv_seed003", "1")
    position, label = _reference_position(run)
    assert label.startswith("current waypoint") and np.allclose(position[:, :2], [40.0, 0.0])
    assert np.allclose(position[:, 2], 11.0)  # the controller's depth reference
    assert np.allclose(_euler_reference(run)[2], 0.0, atol=0.02)  # line of sight to (40, 0) from near (0..1.5, 0)


@pytest.mark.parametrize("scenario", ["odin_goal_ship_traffic", "bluerov2_station_keeping"])
def test_every_axis_has_a_unit_and_plain_tick_labels(tmp_path, monkeypatch, scenario):
    import re

    from uwsim.app import plots

    _, rows, targets, scen, out = _run_series(tmp_path, scenario, "2")  # BlueROV2: round-off sway of 1e-17 m/s
    figures = []

    def keep(fig, path):
        figures.append((path.name, fig))
        return path

    monkeypatch.setattr(plots, "_save", keep)
    plots.write_plots(out, rows, targets, scenario=scen)
    assert [name for name, _ in figures] == ["path.png", "states.png", "actuators.png", "commands.png",
                                             "errors.png"]
    checked = 0
    for name, fig in figures:
        assert fig._suptitle is not None and fig._suptitle.get_text(), name
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        boxes = []
        for ax in fig.axes:
            if not ax.get_visible() or not ax.axison:
                continue
            assert re.search(r"\((m|m/s|deg|deg/s|N|N m|ms|rad/s)\)$", ax.get_ylabel()), (name, ax.get_ylabel())
            assert ax.yaxis.get_offset_text().get_text() == "", (name, ax.get_ylabel())
            boxes.append((ax.get_ylabel(), ax.get_tightbbox(renderer)))
            checked += 1
        # the fixed margins (plots._MARGIN_IN, no tight_layout) hold every label: each axes with its
        # tick labels and axis labels lies on the page (to a pixel) and overlaps no other axes' box
        page = fig.bbox
        for label, box in boxes:
            assert box.x0 >= page.x0 - 1 and box.x1 <= page.x1 + 1, (name, label, box, page)
            assert box.y0 >= page.y0 - 1 and box.y1 <= page.y1 + 1, (name, label, box, page)
        for i, (a, box_a) in enumerate(boxes):
            for b, box_b in boxes[i + 1:]:
                assert not box_a.overlaps(box_b), (name, a, b)
    assert checked >= 20


def test_a_ship_is_drawn_as_its_hull_with_the_bow_ahead():
    from uwsim.app.plots import ship_outline_en
    from uwsim.app.world import Ship

    ship = Ship(name="s", path_ne=np.array([[0.0, 0.0], [0.0, 10.0]]), speed=1.0, loop=False, length=12.0,
                beam=4.0, draft=3.0)
    outline = ship_outline_en(ship, np.array([5.0, 1.0, 0.0]), np.pi / 2)  # heading east
    east, north = outline[:, 0], outline[:, 1]
    assert np.isclose(east.max() - east.min(), 12.0) and np.isclose(north.max() - north.min(), 4.0)
    bow = outline[np.argmax(east)]
    assert np.allclose(bow, [1.0 + 6.0, 5.0])  # the pointed bow, on the centre line, ahead


def test_a_heading_left_free_is_said_not_drawn_as_zero_error(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uwsim.app.plots import _heading_error_panel, _Series
    from uwsim.controllers import Target

    rows = [(0.1 * k, [0.1 * k, 0, 2, 0, 0, 0.05 * k], [0.0] * 6, [0.0] * 6) for k in range(20)]
    run = _Series(rows, [Target(np.array([4.0, 3.0, 2.0]), 0.3)], None, tmp_path / "no.mcap")
    run.actuators = {"t_ctrl": list(run.t)}  # a pose controller's record: its heading reference is the heading
    run.reference_eta = run.eta.copy()
    fig, ax = plt.subplots()
    _heading_error_panel(run, ax)
    assert not ax.lines and "heading not steered" in ax.texts[0].get_text()
    run.eta[:, 5] = 0.0  # a heading held at its reference all along: a true zero error, drawn
    run.reference_eta[:, 5] = 0.0
    _heading_error_panel(run, ax)
    assert ax.lines
    plt.close(fig)


def test_long_series_are_cut_to_their_envelope_with_every_peak():
    """_envelope: at most 2 points per run of samples, each run's minimum and maximum kept (so a
    one-sample spike survives), in time order; a NaN gap stays a gap, a whole run of NaN or a
    single NaN sample inside a run; short series unchanged."""
    from uwsim.app.plots import _envelope

    rng = np.random.default_rng(0)
    t = np.arange(36001) * 0.05
    y = np.sin(t / 7) + 0.01 * rng.standard_normal(t.size)
    y[12345] = 5.0  # one-sample spike
    y[20000:20100] = np.nan  # a gap of 100 samples: at least one whole run of 31
    y[30005] = np.nan  # a gap of one sample inside a run
    te, ye = _envelope(t, y, columns=1200)
    assert len(te) <= 2 * 1200 + 5 and np.all(np.diff(te) > 0)  # + the NaN of each of 5 runs with one
    assert 5.0 in ye and np.isnan(ye[(te >= t[20000]) & (te < t[20100])]).any()
    assert np.isnan(ye[te == t[30005]]).all() and (te == t[30005]).any()
    run = -(-t.size // 1200)
    for a in range(0, t.size, run):  # each run's extremes are among the points kept
        chunk, inside = y[a:a + run], (te >= t[a]) & (te <= t[min(a + run, t.size) - 1])
        if np.isfinite(chunk).any():
            assert np.nanmax(chunk) == np.nanmax(ye[inside]) and np.nanmin(chunk) == np.nanmin(ye[inside])
    short_t, short_y = _envelope(t[:2400], y[:2400], columns=1200)
    assert np.array_equal(short_t, t[:2400]) and np.array_equal(short_y, y[:2400])
