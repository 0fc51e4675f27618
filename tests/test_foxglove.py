"""run.mcap's Foxglove topics against Foxglove's official JSON schemas.

The schemas are ``@foxglove/schemas`` 2.1.0's, vendored unchanged in
``src/uwsim/app/foxglove_schemas`` (its README says how they were taken). Every message on
a channel with a ``foxglove.*`` schema, from real runs, is validated against them.
"""

import dataclasses
import json
import time
from collections import Counter
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario

SCHEMA_DIR = Path(__file__).parents[1] / "src" / "uwsim" / "app" / "foxglove_schemas"
FOXGLOVE_TOPICS = {"/tf", "/vehicle/pose", "/scene", "/scene/trail", "/scene/prediction"}


def official(name: str) -> dict:
    """The vendored official schema of ``foxglove.<name>``."""
    return json.loads((SCHEMA_DIR / f"{name.removeprefix('foxglove.')}.json").read_text())


def validator(name: str):
    schema = official(name)
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    return cls(schema)


def run(tmp_path: Path, name: str, duration: float, **outputs) -> tuple[dict, Path]:
    scenario = load_scenario(name).with_changes(duration=duration)
    outputs = {"rrd": False, "plots": False} | outputs
    scenario = dataclasses.replace(scenario, outputs=dataclasses.replace(scenario.outputs, **outputs))
    out = tmp_path / name
    summary = run_scenario(scenario, out, progress=False)
    assert summary["status"] == "completed", summary["message"]
    return summary, out / "run.mcap"


def validate_every_foxglove_message(path: Path) -> Counter:
    """Validate each message on a foxglove.* channel; the messages validated per topic."""
    validated, validators = Counter(), {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if not schema.name.startswith("foxglove."):
                continue
            if schema.name not in validators:
                assert json.loads(schema.data) == official(schema.name), f"{schema.name} is not the official schema"
                validators[schema.name] = validator(schema.name)
            errors = list(validators[schema.name].iter_errors(json.loads(message.data)))
            assert not errors, f"{channel.topic} at {message.log_time} ns: {errors[0].message} at {list(errors[0].path)}"
            validated[channel.topic] += 1
    return validated


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A LAUV run (fins, a ship, an open-loop trail) and an ODIN NMPC run (a predicted path, a ship)."""
    tmp = tmp_path_factory.mktemp("foxglove")
    return {name: run(tmp, name, duration) for name, duration in
            (("lauv_open_loop", 2.0), ("odin_goal_ship_traffic", 1.2))}


@pytest.mark.parametrize("name", ["lauv_open_loop", "odin_goal_ship_traffic"])
def test_every_foxglove_message_passes_the_official_schema(runs, name):
    _, path = runs[name]
    validated = validate_every_foxglove_message(path)
    expected = FOXGLOVE_TOPICS - ({"/scene/prediction"} if name == "lauv_open_loop" else set())
    assert set(validated) == expected, validated  # each Foxglove topic is there and was checked
    print(f"{name}: {sum(validated.values())} Foxglove messages valid: {dict(validated)}")


def test_tree_trail_and_prediction_from_any_point(runs):
    """Each /tf message holds the whole tree; the scene comes again every second; the trail and the
    predicted path are line strips in ned."""
    _, path = runs["odin_goal_ship_traffic"]
    with open(path, "rb") as f:
        messages = [(c.topic, json.loads(m.data), m.log_time) for _, c, m in make_reader(f).iter_messages()]
    trees = [m for topic, m, _ in messages if topic == "/tf"]
    pairs = {(tf["parent_frame_id"], tf["child_frame_id"]) for tf in trees[0]["transforms"]}
    assert {("world", "ned"), ("ned", "base_link")} <= pairs and any(p == "ned" and c != "base_link" for p, c in pairs)
    assert all({(tf["parent_frame_id"], tf["child_frame_id"]) for tf in m["transforms"]} == pairs for m in trees)
    scene_times = [ns for topic, _, ns in messages if topic == "/scene"]
    assert scene_times[0] == 0 and len(scene_times) == 2  # t = 0 and t = 1 s of a 1.2 s run
    ships = {e["id"] for topic, m, _ in messages if topic == "/scene" for e in m["entities"] if e["frame_locked"]}
    assert "vehicle" in ships and len(ships) >= 2  # the vehicle and the ship ride their frames
    prediction = [m for topic, m, _ in messages if topic == "/scene/prediction"]
    states = [m for topic, m, _ in messages if topic == "/uwsim/state"]
    assert len(prediction) == len(states)  # the NMPC predicts at every step
    line = prediction[-1]["entities"][0]["lines"][0]
    assert line["type"] == 0 and len(line["points"]) > 2  # LINE_STRIP over the horizon
    trail = [m for topic, m, _ in messages if topic == "/scene/trail"][-1]["entities"][0]["lines"][0]
    assert trail["points"][0] == pytest.approx({k: v for k, v in zip("xyz", states[0]["eta"][:3])})


def test_a_message_missing_a_required_field_fails_validation():
    """The check can fail: a scene entity without its ``lines`` is rejected."""
    entity = {"timestamp": {"sec": 0, "nsec": 0}, "frame_id": "ned", "id": "x", "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": False, "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
              "triangles": [], "texts": [], "models": []}
    check = validator("foxglove.SceneUpdate")
    assert check.is_valid({"deletions": [], "entities": [entity | {"lines": []}]})
    assert not check.is_valid({"deletions": [], "entities": [entity]})


def test_wall_clock_stamps(tmp_path):
    """``[outputs] time = "wall"``: stamps from the wall clock at the start, sim time still in ``t``."""
    before = time.time_ns()
    _, path = run(tmp_path, "lauv_open_loop", 0.5, time="wall", plots=True)
    after = time.time_ns()
    validate_every_foxglove_message(path)
    with open(path, "rb") as f:
        states = [(json.loads(m.data), m.log_time) for _, _, m in make_reader(f).iter_messages(topics=["/uwsim/state"])]
    assert before <= states[0][1] <= after and states[0][0]["t"] == 0.0
    first, last = states[0], states[-1]
    assert (last[1] - first[1]) * 1e-9 == pytest.approx(last[0]["t"] - first[0]["t"], abs=1e-6)
    stamp = last[0]["timestamp"]
    assert stamp["sec"] * 10**9 + stamp["nsec"] == last[1]
    assert (path.parent / "actuators.png").stat().st_size > 0  # the plots read sim time back
