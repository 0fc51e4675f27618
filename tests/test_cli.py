"""Scenarios through the command line: validation, runs, records, interruption."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from uwsim.app.recording import PROTOBUF_TOPICS, TOPICS
from uwsim.app.records_read import read_messages
from uwsim.app.scenario import load_scenario, scenario_names

ENV = os.environ | {"MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}


def uwsim(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "uwsim.app.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=ENV)


def read_mcap(path: Path):
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    schema_of = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    messages = [(schema_of[topic], topic, msg, ns) for topic, ns, msg in read_messages(path)]
    return summary, messages


def rerun_entities(path: Path) -> set:
    from rerun.chunk import RrdReader

    return set(RrdReader(str(path)).store().schema().entity_paths())


@pytest.mark.parametrize("name", scenario_names())
def test_every_shipped_scenario_validates_and_runs(name, tmp_path):
    """Each shipped scenario runs 0.5 s through the CLI and leaves a complete run folder."""
    assert uwsim("validate", name).returncode == 0
    out = tmp_path / "run"
    result = uwsim("run", name, "--out", out, "--duration", 0.5, "--no-progress")
    assert result.returncode == 0, result.stderr
    for f in ("run.mcap", "run.rrd", "summary.json", "states.png", "commands.png", "errors.png"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["metrics"]["sim_time_s"] == pytest.approx(0.5, abs=1e-6)
    assert summary["versions"]["mujoco"]
    paths = summary["compute_paths"]  # which code ran the water and the actuators, and why
    for part in ("water", "actuators"):
        assert paths[part] in ("compiled", "python")
        assert (paths[f"{part}_reason"] is None) == (paths[part] == "compiled"), paths
    if name == "odin_goal_ship_traffic":  # its NMPC's QPs: generated C, or CasADi without a compiler
        assert paths["controller"].split()[0] in ("compiled", "casadi"), paths
        assert (paths["controller_reason"] is None) == paths["controller"].startswith("compiled"), paths
    if name == "lauv_open_loop" and not os.environ.get("UWSIM_NO_NATIVE"):
        assert paths["water"] == paths["actuators"] == "compiled", paths


def test_mcap_and_rerun_records_read_back(tmp_path):
    out = tmp_path / "run"
    assert uwsim("run", "lauv_open_loop", "--out", out, "--duration", 1.0, "--no-progress").returncode == 0
    scenario = load_scenario("lauv_open_loop")
    steps = round(1.0 / scenario.control.dt) + 1  # every control step, plus the final state
    summary, messages = read_mcap(out / "run.mcap")
    schemas = {s.id: s for s in summary.schemas.values()}
    for channel in summary.channels.values():
        assert channel.schema_id in schemas, channel.topic  # every channel has a schema
        assert schemas[channel.schema_id].name == TOPICS[channel.topic]
        binary = channel.topic in PROTOBUF_TOPICS  # the per-step topics and the trail protobuf, the scene JSON
        assert schemas[channel.schema_id].encoding == ("protobuf" if binary else "jsonschema"), channel.topic
        assert channel.message_encoding == ("protobuf" if binary else "json"), channel.topic
    names = {s.name for s in schemas.values()}
    assert {"foxglove.FrameTransforms", "foxglove.PoseInFrame", "foxglove.SceneUpdate"} <= names
    count = {}
    for _, topic, _, _ in messages:
        count[topic] = count.get(topic, 0) + 1
    for topic in ("/vehicle/pose", "/uwsim/state", "/uwsim/wrench", "/uwsim/current", "/uwsim/controller"):
        assert count[topic] == steps, topic
    ships = sum(o.type == "ship" for o in scenario.obstacles)
    fins = 4  # the LAUV's fins are frames of their own, turned by their angles
    assert count["/tf"] == steps  # the whole tree each step: world->ned, base_link, fins, ships
    trees = [m for _, topic, m, _ in messages if topic == "/tf"]
    assert all(len(m["transforms"]) == 2 + fins + ships for m in trees)
    assert {(tf["parent_frame_id"], tf["child_frame_id"]) for tf in trees[-1]["transforms"]} >= {
        ("world", "ned"), ("ned", "base_link"), ("base_link", "fin_top"), ("ned", "ferry")}
    assert count["/scene"] == 2 and count["/scene/trail"] == 1  # at t = 0 and 1 s (the trail once it has 2 points)
    states = [m for _, topic, m, _ in messages if topic == "/uwsim/state"]
    stamps = [ns for _, topic, _, ns in messages if topic == "/uwsim/state"]
    assert stamps == sorted(stamps) and stamps[0] == 0  # sim time, nanoseconds
    assert states[-1]["t"] == pytest.approx(1.0) and len(states[0]["eta"]) == 6
    assert states[0]["eta"][2] == pytest.approx(5.0)  # the scenario starts at 5 m depth
    scene = next(m for _, topic, m, _ in messages if topic == "/scene")
    assert {e["id"] for e in scene["entities"]} >= {"vehicle", "world", "ferry"}
    assert scene["entities"][0]["cylinders"]  # the hull came from the MJCF geoms
    entities = rerun_entities(out / "run.rrd")
    for path in ("/world", "/world/vehicle", "/world/trail", "/world/current", "/world/waypoints",
                 "/world/vehicle/fins/fin_top", "/world/vehicle/thrust", "/plots/actuators/thrusters/actual",
                 "/plots/actuators/fins/command", "/world/ships/ferry", "/plots/eta", "/plots/nu", "/plots/controller"):
        assert path in entities, path
    assert any(p.startswith("/world/vehicle/geoms/") for p in entities)


def bad(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


GOOD = """
name = "t"
vehicle = "odin"
duration = 1.0
"""

BAD_SCENARIOS = [
    ("durations = 1.0\nname='t'\nvehicle='odin'\nduration=1.0", "unknown field 'durations'; did you mean 'duration'"),
    ("name='t'\nvehicle='odin'\nduration='10 s'", "duration: expected a number, found str '10 s'"),
    (GOOD + "[initial]\neuler = [0, 0, 90]", "initial.euler: unknown field 'euler'; did you mean 'euler_deg'"),
    ("name='t'\nvehicle='remus'\nduration=1.0", "vehicle: unknown vehicle 'remus'"),
    (GOOD + "[control]\ncontroller='mpc9'", "control.controller: unknown controller 'mpc9'"),
    (GOOD + "[physics]\ndt=0.004\n[control]\ndt=0.05", "control.dt: control.dt = 0.05 s is not an integer multiple"),
    ("name='t'\nvehicle='odin'\nduration=-5.0", "duration: must be > 0"),
    (GOOD + "[initial]\nposition=[1, 2]", "initial.position: expected an array of 3 numbers"),
    (GOOD + "[physics]\nintegrator='rk45'", "physics.integrator: found 'rk45', expected one of"),
    ("name='t'\nduration=1.0", "vehicle: missing required field"),
    ("name='t'\nvehicle=", "not valid TOML"),
    (GOOD + "[[obstacles]]\nname='s'\ntype='ship'\nhull=[10.0, 2.0]", "obstacles[0].path: a ship needs"),
    (GOOD + "[[obstacles]]\nname='b'\ntype='box'\nposition=[0,0,5]\nsize=[1.0]", "obstacles[0].size: a box needs"),
    (GOOD + "[current]\ntype='gauss_markov'", "current.type: type 'gauss_markov' needs"),
    (GOOD + "[[control.settings.schedule]]\ntime=0.0\nwrench=[1,2,3,4,5]",
     "control.settings.schedule[0].wrench: expected an array of 6 numbers"),
    (GOOD + "seed = 1.5", "seed: expected an integer, found float 1.5"),
    (GOOD + "[[faults]]\nactuator='thruster_h1'\ntime=-1.0", "faults[0].time: must be >= 0"),
    (GOOD + "[[faults]]\nactuator='thruster_h9'", "faults[0].actuator: unknown actuator 'thruster_h9'"),
    (GOOD + "[control]\nallocator='lsq'", "control.allocator: found 'lsq', expected one of"),
    (GOOD + "[control]\ncontroller='odin_pid'\n[control.settings]\nwrench_max=[100, 100, 150, 40, -1, 40]",
     "control.settings.wrench_max: every limit must be > 0"),
    (GOOD + "[control]\ncontroller='lauv_pid'", "control.controller: controller 'lauv_pid' is tuned for vehicle 'lauv'"),
    (GOOD + "[[control.settings.schedule]]\ntime=0.0\nactuators=[1.0, 2.0]",
     "control.settings.schedule[0].actuators: expected 8 actuator commands"),
    (GOOD + "[current]\ntype='gauss_markov'\n[current.speed]\nmean=0.3\nlo=0.5\n[current.direction_deg]\nmean=0.0",
     "current.speed: need lo <= mean <= hi"),
]


def test_rerun_step_columns_are_the_archetypes_columns():
    """The recorder's step columns (recording._column: a component batch under its archetype
    field's descriptor) hold the same arrow arrays under the same descriptors as each archetype's
    own columns() builds, for every field the recorder sends, one element a row or several (the
    thrust arrows, a plot group's series); checked against the installed rerun-sdk."""
    import rerun as rr

    from uwsim.app.recording import _column

    rng = np.random.default_rng(2)
    k, c = 7, rr.components
    p, q, v3, s3 = rng.normal(size=(k, 3)), rng.normal(size=(k, 4)), rng.normal(size=(3 * k, 3)), rng.normal(size=(k, 3))
    cases = [  # (the archetype's columns, ours)
        (rr.Transform3D.columns(translation=p, quaternion=q),
         [_column(rr, rr.Transform3D.descriptor_translation(), c.Translation3DBatch, p),
          _column(rr, rr.Transform3D.descriptor_quaternion(), c.RotationQuatBatch, q)]),
        (rr.Points3D.columns(positions=p), [_column(rr, rr.Points3D.descriptor_positions(), c.Position3DBatch, p)]),
        (rr.Arrows3D.columns(origins=p, vectors=p),
         [_column(rr, rr.Arrows3D.descriptor_origins(), c.Position3DBatch, p),
          _column(rr, rr.Arrows3D.descriptor_vectors(), c.Vector3DBatch, p)]),
        (rr.Arrows3D.columns(vectors=v3).partition(np.full(k, 3)),
         [_column(rr, rr.Arrows3D.descriptor_vectors(), c.Vector3DBatch, v3, per_row=3)]),
        (rr.Scalars.columns(scalars=s3), [_column(rr, rr.Scalars.descriptor_scalars(), c.ScalarBatch, s3.ravel(), per_row=3)]),
        (rr.Scalars.columns(scalars=s3[:, 0]), [_column(rr, rr.Scalars.descriptor_scalars(), c.ScalarBatch, s3[:, 0])])]
    def described(column) -> tuple:
        d = column.component_descriptor()
        return d.archetype, d.component, d.component_type

    for theirs, ours in cases:  # (a chunk's columns are keyed by their descriptors, in any order)
        theirs = {described(col): col for col in theirs}
        assert {described(col) for col in ours} == theirs.keys()
        for col in ours:
            assert col.as_arrow_array().equals(theirs[described(col)].as_arrow_array()), described(col)


@pytest.mark.parametrize("text, message", BAD_SCENARIOS, ids=[m.split(":")[0][:30] for _, m in BAD_SCENARIOS])
def test_bad_scenarios_give_one_clear_message(tmp_path, text, message):
    path = bad(tmp_path, text)
    for command in ("validate", "run"):
        result = uwsim(command, path, "--no-progress") if command == "run" else uwsim(command, path)
        assert result.returncode == 2, result.stderr
        assert str(path) in result.stderr
        assert message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert len(lines) == 1, result.stderr


def test_no_plots_leaves_the_pngs_out_and_keeps_the_records(tmp_path):
    out = tmp_path / "run"
    assert uwsim("run", "lauv_open_loop", "--out", out, "--duration", 0.5, "--no-progress", "--no-plots").returncode == 0
    assert not list(out.glob("*.png"))
    assert (out / "run.mcap").stat().st_size > 0 and (out / "run.rrd").stat().st_size > 0
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"


def test_existing_run_folder_is_not_overwritten(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    result = uwsim("run", "--out", out, "--duration", 0.1, "--no-progress")
    assert result.returncode == 2 and "already exists" in result.stderr
    assert (out / "keep.txt").read_text() == "mine"


def test_list_shows_the_catalogues():
    result = uwsim("list")
    assert result.returncode == 0
    assert "lauv" in result.stdout and "odin" in result.stdout
    assert "open_loop" in result.stdout and "lauv_open_loop" in result.stdout


def test_interrupted_run_leaves_readable_records(tmp_path):
    """SIGINT mid-run: the run stops at the next control step and closes its records."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "uwsim.app.cli", "run", "lauv_open_loop", "--out", str(out),
                             "--duration", "600", "--no-progress"], env=ENV, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not ((out / "run.mcap").exists() and (out / "run.mcap").stat().st_size > 0):
        time.sleep(0.2)
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert 0 < summary["metrics"]["sim_time_s"] < 600
    _, messages = read_mcap(out / "run.mcap")
    states = [m for _, topic, m, _ in messages if topic == "/uwsim/state"]
    assert states and states[-1]["t"] == pytest.approx(summary["metrics"]["sim_time_s"])
    assert "/world/vehicle" in rerun_entities(out / "run.rrd")


def test_faults_and_allocation_reach_the_actuators(tmp_path):
    """ODIN with its horizontal set failed, asked for surge through the QP allocator: it cannot
    surge, the records say which actuators are stuck and what the allocator could not meet."""
    path = tmp_path / "faulty.toml"
    path.write_text(GOOD + """
[control]
allocator = "qp"
dt = 0.05
[[control.settings.schedule]]
time = 0.0
wrench = [50.0, 0.0, 0.0, 0.0, 0.0, 0.0]
""" + "".join(f"[[faults]]\nactuator = 'thruster_h{i}'\n" for i in range(1, 5)))
    out = tmp_path / "run"
    result = uwsim("run", path, "--out", out, "--no-progress")
    assert result.returncode == 0, result.stderr
    _, messages = read_mcap(out / "run.mcap")
    states = [m for _, topic, m, _ in messages if topic == "/uwsim/state"]
    assert abs(states[-1]["eta"][0]) < 1e-6  # no surge at all
    actuators = [m for _, topic, m, _ in messages if topic == "/uwsim/actuators"]
    assert actuators[-1]["names"][:4] == [f"thruster_h{i}" for i in range(1, 5)]
    assert actuators[-1]["actual"][:4] == [0.0, 0.0, 0.0, 0.0]
    controller = [m for _, topic, m, _ in messages if topic == "/uwsim/controller"]
    assert "X" in controller[0]["extra"]["allocation_unmet"]


def test_readme_scenario_example_validates(tmp_path):
    """The scenario shown in the README is a valid scenario."""
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    start = readme.index('```toml\nname = "lauv_open_loop"') + len("```toml\n")
    path = tmp_path / "readme.toml"
    path.write_text(readme[start:readme.index("```", start)])
    result = uwsim("validate", path)
    assert result.returncode == 0, result.stderr


def test_sim_time_stamps_never_step_back():
    """Just below a whole second the nanoseconds round up into the next second."""
    from uwsim.app.recording import _stamp

    assert _stamp(2.9999999999999996) == {"sec": 3, "nsec": 0}
    assert _stamp(1.25) == {"sec": 1, "nsec": 250_000_000}
