"""run.mp4: rendered headless from a run's records, decoded back by ffmpeg (imageio-ffmpeg)."""

import json
import math

import numpy as np
import pytest

from uwsim.app.cli import main
from uwsim.app.render import RenderUnavailable, open_gl_context


def _gl_available() -> str | None:
    try:
        open_gl_context(16, 16).free()
    except RenderUnavailable as exc:
        return str(exc)
    return None


@pytest.fixture(scope="module")
def lauv_run(tmp_path_factory):
    reason = _gl_available()
    if reason:
        pytest.skip(f"no headless OpenGL here: {reason}")
    out = tmp_path_factory.mktemp("video") / "run"
    code = main(["run", "lauv_seed003", "--out", str(out), "--duration", "3", "--no-progress", "--video",
                 "--resolution", "160x120", "--fps", "4", "--camera", "chase"])
    assert code == 0
    return out


def _decode(path):
    import imageio_ffmpeg

    frames = imageio_ffmpeg.read_frames(str(path))
    meta = next(frames)
    w, h = meta["size"]
    return meta, [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in frames]


def test_run_video_decodes_with_its_length_size_and_moving_frames(lauv_run):
    meta, frames = _decode(lauv_run / "run.mp4")
    assert meta["size"] == (160, 120) and meta["fps"] == 4
    assert len(frames) == 13  # t = 0, 0.25, ..., 3 s
    changes = [np.abs(a.astype(int) - b).mean() for a, b in zip(frames[:-1], frames[1:])]
    assert min(changes) > 0.05  # the clock label and the trail change every frame
    assert np.abs(frames[0].astype(int) - frames[-1]).mean() > 1.0


def test_render_subcommand_both_cameras(lauv_run, tmp_path):
    out = tmp_path / "both.mp4"
    assert main(["render", str(lauv_run), "--output", str(out), "--resolution", "192x72", "--fps", "2",
                 "--speed", "3", "--no-progress"]) == 0
    meta, frames = _decode(out)
    assert meta["size"] == (192, 72) and len(frames) == 3  # 0, 1.5, 3 s of sim at 3x
    left, right = frames[0][:, :96], frames[0][:, 96:]
    assert np.abs(left.astype(int) - right).mean() > 5  # chase and overview differ


@pytest.mark.parametrize("args, field", [(["--resolution", "161x120"], "--resolution"),
                                         (["--resolution", "big"], "--resolution"),
                                         (["--fps", "0"], "--fps"), (["--camera", "top"], "--camera")])
def test_bad_video_options_are_one_line_exit_2(tmp_path, capsys, args, field):
    code = main(["run", "lauv_open_loop", "--out", str(tmp_path / "r"), "--video", *args])
    assert code == 2
    assert field in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_no_gl_says_so(monkeypatch):
    import uwsim.app.render as render

    def fail(backend, w, h):
        raise OSError(f"lib{backend} not found")

    monkeypatch.setattr(render, "_try_context", fail)
    monkeypatch.setattr(render, "_purge_pyopengl", lambda: None)  # keep this process's PyOpenGL
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    with pytest.raises(RenderUnavailable, match="egl: OSError: libegl not found; osmesa: OSError"):
        render.open_gl_context(16, 16)


def test_overview_marks_the_vehicle_with_an_arrow(lauv_run, tmp_path):
    from uwsim.app.render import MARKER_RGBA

    out = tmp_path / "overview.mp4"
    assert main(["render", str(lauv_run), "--output", str(out), "--resolution", "320x180", "--fps", "1",
                 "--camera", "overview", "--no-progress"]) == 0
    _, frames = _decode(out)
    marker = np.array(MARKER_RGBA[:3]) * 255
    near = np.linalg.norm(frames[-1].astype(float) - marker, axis=-1) < 90  # fog and H.264 shift the colour
    assert near.sum() >= 6  # a 1 m LAUV in a 40 m mission: an arrow of several pixels, not a speck


def test_seabed_is_redrawn_as_tiling_sand():
    import mujoco

    from uwsim.app.render import SEABED_TILE_M, _texture_seabed
    from uwsim.app.scenario import load_scenario
    from uwsim.app.world import compose_scene

    model = mujoco.MjModel.from_xml_string(compose_scene(load_scenario("lauv_seed003"))[0])
    tex = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "seabed")
    before = model.tex_data.copy()
    _texture_seabed(model)
    h, w, c = model.tex_height[tex], model.tex_width[tex], model.tex_nchannel[tex]
    image = model.tex_data[model.tex_adr[tex]:model.tex_adr[tex] + h * w * c].reshape(h, w, c).astype(float)
    assert not np.array_equal(before, model.tex_data)
    assert 5 < image[..., 0].std() < 40  # ripples and grains, not a flat colour nor a checker
    seam = np.abs(image[:, 0] - image[:, -1]).mean()
    assert seam < np.abs(image[:, 0] - image[:, w // 2]).mean()  # the tile's edges meet
    material = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, "seabed")
    assert np.allclose(model.mat_texrepeat[material], 1 / SEABED_TILE_M)


def test_marine_snow_stays_in_the_water_as_the_vehicle_moves():
    from uwsim.app.render import SNOW_REACH_M, snow_points_mj

    here, there = np.array([0.3, -2.0, -11.0]), np.array([1.0, -2.0, -11.0])
    a, b = snow_points_mj(here), snow_points_mj(there)
    assert len(a) > 50 and np.all(np.linalg.norm(a - here, axis=1) <= SNOW_REACH_M)
    shared = {tuple(np.round(p, 9)) for p in a} & {tuple(np.round(p, 9)) for p in b}
    assert len(shared) > 0.7 * len(a)  # the same particles, fixed in the water, not moved with the vehicle


def test_scenario_reads_back_from_its_summary_with_unbounded_defaults():
    """lauv_gauss_markov's current has lo = -inf and hi = inf by default, which summary.json
    writes as null: the scenario rebuilt for a video equals the one that ran."""
    import dataclasses

    from uwsim.app.recording import finite_or_null
    from uwsim.app.scenario import Scenario, load_scenario
    from uwsim.app.video import without_nulls
    from uwsim.config import load_typed

    scenario = load_scenario("lauv_gauss_markov")
    assert scenario.current.direction_deg.lo == -math.inf  # the case that came back as null
    table = json.loads(json.dumps(finite_or_null(dataclasses.asdict(scenario))))
    assert load_typed(Scenario, without_nulls(table), file="summary.json") == scenario


@pytest.fixture(scope="module")
def chase(request):
    """Render the LAUV's chase camera at a pose: (eta, overlay) -> float RGB image."""
    reason = _gl_available()
    if reason:
        pytest.skip(f"no headless OpenGL here: {reason}")
    import mujoco

    from uwsim.app.render import FrameRenderer
    from uwsim.plant.simulator import Simulator

    sim = Simulator("lauv")
    renderer = FrameRenderer(sim, None, width=320, height=180)
    request.addfinalizer(renderer.close)

    def render(eta, overlay=None):
        sim.reset(np.asarray(eta, dtype=float))
        mujoco.mj_kinematics(sim.model, sim.data)
        return renderer.render("chase", overlay).astype(float)

    return render


def test_open_water_darkens_with_depth_as_beer_lambert(chase):
    """Where nothing is drawn the picture is the water's light, exp(-K_d z) of the surface's: 20 m
    deeper (the camera keeps its height over the vehicle) is exp(-20 K_d). Medians over the top
    right corner (marine snow aside); each is a uint8 value of 40 or more, so truncation moves
    the ratio by under 1/40 of itself: rtol 0.03."""
    from uwsim.app.render import WATER_KD_PER_M

    corner = np.s_[:30, -60:]
    shallow, deep = (np.median(chase([0, 0, z, 0, 0, 0])[corner].reshape(-1, 3), axis=0) for z in (5.0, 25.0))
    assert np.all(deep[1:] >= 40)
    np.testing.assert_allclose(deep[1:] / shallow[1:], math.exp(-20.0 * WATER_KD_PER_M), rtol=0.03)


def test_chase_camera_sees_the_seabed_when_near_it(chase):
    """The scene's seabed is at 50 m: sand (red above blue) in the bottom rows at 40 m depth, blue
    water at 11 m (39 m above it, beyond the 45 m the fog lets through along those rays)."""
    bottom = np.s_[-18:, :]
    near, far = (chase([0, 0, z, 0, 0, 0])[bottom].reshape(-1, 3).mean(axis=0) for z in (40.0, 11.0))
    assert near[0] > near[2] + 10
    assert far[0] < far[2] - 10


def test_see_through_geoms_fade_by_their_own_distance(chase):
    """A waypoint's acceptance sphere (alpha 0.2) over open water: seen 8 m ahead, gone 80 m ahead
    (past the fog's end), where it used to vanish at any distance (it writes no depth)."""
    from uwsim.app.render import Overlay

    eta = [0, 0, 11.0, 0, 0, 0]
    plain = chase(eta)

    def changed(ahead_m, radius_m):
        with_sphere = chase(eta, Overlay(waypoints_n=np.array([[ahead_m, 0, 11.0]]), waypoint_radius_m=radius_m))
        return np.mean(np.abs(with_sphere - plain).max(axis=-1) > 8)

    assert changed(8.0, 2.0) > 0.02
    assert changed(80.0, 20.0) == 0.0
