"""run.mcap's Foxglove topics against Foxglove's official schemas, and its protobuf messages
against their embedded schemas.

The JSON schemas are ``@foxglove/schemas`` 2.1.0's, vendored unchanged in
``src/uwsim/app/foxglove_schemas`` (its README says how they were taken). Every message on
a channel with a ``foxglove.*`` schema, from real runs, is validated against them: the JSON
topics as written, the protobuf ones (``/tf``, ``/vehicle/pose``, ``/scene/prediction``, ``/scene/trail``,
``/scene/trail/recent``, whose
schemas must be the foxglove SDK's own) in their decoded JSON form. Every protobuf message decodes with the
standard protobuf decoder and carries every field of its schema on the wire.
"""

import json
import time
from collections import Counter
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from uwsim.app.recording import _STEP_TOPICS, PROTOBUF_TOPICS
from uwsim.app.records_read import decoder, message_class, read_messages
from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario

SCHEMA_DIR = Path(__file__).parents[1] / "src" / "uwsim" / "app" / "foxglove_schemas"
FOXGLOVE_TOPICS = {"/tf", "/vehicle/pose", "/scene", "/scene/trail", "/scene/trail/recent", "/scene/prediction"}
LINE_STRIP_TOPICS = ("/scene/prediction", "/scene/trail", "/scene/trail/recent")  # foxglove.SceneUpdate, one line strip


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
    scenario = scenario.with_outputs(**outputs)
    out = tmp_path / name
    summary = run_scenario(scenario, out, progress=False)
    assert summary["status"] == "completed", summary["message"]
    return summary, out / "run.mcap"


def sdk_schema(name: str) -> bytes:
    """The foxglove SDK's protobuf schema (a FileDescriptorSet) of ``foxglove.<name>``."""
    from foxglove import messages

    return getattr(messages, name.removeprefix("foxglove.")).get_schema().data


def validate_every_foxglove_message(path: Path) -> Counter:
    """Validate each message on a foxglove.* channel (a protobuf one in its decoded JSON form); the
    messages validated per topic."""
    validated, validators, decoders = Counter(), {}, {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if not schema.name.startswith("foxglove."):
                continue
            if schema.id not in validators:  # (a name may have both encodings: a schema each)
                if schema.encoding == "protobuf":
                    assert schema.data == sdk_schema(schema.name), f"{schema.name} is not the SDK's schema"
                else:
                    assert json.loads(schema.data) == official(schema.name), f"{schema.name} is not the official schema"
                validators[schema.id] = validator(schema.name)
            if channel.id not in decoders:
                decoders[channel.id] = decoder(channel.message_encoding, schema.name, schema.data)
            errors = list(validators[schema.id].iter_errors(decoders[channel.id](message.data)))
            assert not errors, f"{channel.topic} at {message.log_time} ns: {errors[0].message} at {list(errors[0].path)}"
            validated[channel.topic] += 1
    return validated


def wire_fields(data: bytes) -> dict:
    """Field number -> the payloads of its length-delimited records (None for the others), in
    the order on the wire, of one encoded protobuf message (its top level)."""
    fields, i = {}, 0
    while i < len(data):
        tag, i = varint_at(data, i)
        wire, payload = tag & 7, None
        if wire == 0:
            _, i = varint_at(data, i)
        elif wire == 1:
            i += 8
        elif wire == 2:
            n, i = varint_at(data, i)
            payload, i = data[i:i + n], i + n
        else:
            assert wire == 5, f"wire type {wire}"
            i += 4
        fields.setdefault(tag >> 3, []).append(payload)
    assert i == len(data)
    return fields


def varint_at(data: bytes, i: int) -> tuple:
    value, shift = 0, 0
    while True:
        value |= (data[i] & 0x7F) << shift
        shift += 7
        i += 1
        if data[i - 1] < 0x80:
            return value, i


SCENE_EMPTY = ("deletions", "metadata", "arrows", "cubes", "spheres", "cylinders", "triangles", "texts", "models",
               "colors", "indices")
"""The repeated fields of the predicted path's and the trail's foxglove.SceneUpdate that they leave empty."""


def assert_every_field(message, data: bytes, where: str, may_be_empty=()) -> None:
    """Every field of ``message`` (decoded from ``data``) is on the wire, nested messages' too
    (a Timestamp leaves out its zero parts, as protobuf does), but repeated fields in ``may_be_empty``
    (at any depth) when they are empty."""
    on_wire = wire_fields(data)
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        if field.is_repeated and field.name in may_be_empty and not len(value):
            continue
        assert field.number in on_wire, f"{where}: {field.name} missing"
        if field.message_type is not None and field.message_type.full_name != "google.protobuf.Timestamp":
            nested = value if field.is_repeated else [value]
            assert len(nested) == len(on_wire[field.number]), where
            for v, payload in zip(nested, on_wire[field.number]):
                assert_every_field(v, payload, f"{where}.{field.name}", may_be_empty)


def check_every_protobuf_message(path: Path, may_be_empty=()) -> Counter:
    """Each protobuf message decodes against its channel's embedded schema with every field there and
    nothing unknown; the messages checked per topic."""
    from google.protobuf import unknown_fields

    checked, classes = Counter(), {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != "protobuf":
                continue
            assert schema.encoding == "protobuf", channel.topic
            if schema.id not in classes:
                classes[schema.id] = message_class(schema.name, schema.data)
            decoded = classes[schema.id].FromString(message.data)
            assert not len(unknown_fields.UnknownFieldSet(decoded)), channel.topic
            empty = may_be_empty + SCENE_EMPTY if channel.topic in LINE_STRIP_TOPICS else may_be_empty
            assert_every_field(decoded, message.data, channel.topic, empty)
            checked[channel.topic] += 1
    return checked


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A LAUV run (fins, a ship, an open-loop trail) and an ODIN NMPC run (a predicted path, a ship)."""
    tmp = tmp_path_factory.mktemp("foxglove")
    return {name: run(tmp, name, duration) for name, duration in
            (("lauv_open_loop", 2.0), ("odin_goal_ship_traffic", 1.2))}


NOT_WRITTEN = {"lauv_open_loop": {"/scene/prediction"},  # open loop predicts nothing
               "odin_goal_ship_traffic": {"/scene/trail/recent"}}  # 1.2 s: the whole trail at 1 s and the end only
"""The topics each of the two runs has no message on."""


@pytest.mark.parametrize("name", ["lauv_open_loop", "odin_goal_ship_traffic"])
def test_every_foxglove_message_passes_the_official_schema(runs, name):
    _, path = runs[name]
    validated = validate_every_foxglove_message(path)
    expected = FOXGLOVE_TOPICS - NOT_WRITTEN[name]
    assert set(validated) == expected, validated  # each Foxglove topic is there and was checked
    print(f"{name}: {sum(validated.values())} Foxglove messages valid: {dict(validated)}")


@pytest.mark.parametrize("name", ["lauv_open_loop", "odin_goal_ship_traffic"])
def test_every_step_message_decodes_against_its_protobuf_schema(runs, name):
    _, path = runs[name]
    may_be_empty = ("predicted_eta",) if name == "lauv_open_loop" else ()  # open loop predicts nothing
    checked = check_every_protobuf_message(path, may_be_empty)
    expected = set(PROTOBUF_TOPICS) - NOT_WRITTEN[name]
    steps = {checked[topic] for topic in _STEP_TOPICS}
    assert set(checked) == expected and len(steps) == 1, checked  # every step, each per-step topic


def test_tree_trail_and_prediction_from_any_point(runs):
    """Each /tf message holds the whole tree; the scene comes again every second; the trail and the
    predicted path are line strips in ned."""
    _, path = runs["odin_goal_ship_traffic"]
    messages = [(topic, m, ns) for topic, ns, m in read_messages(path)]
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


def test_the_latest_whole_trail_and_recent_part_make_the_trail_at_every_scene_time(tmp_path):
    """/scene/trail (the whole trail) comes at the first scene with two points, every trail_period
    after and at the end; /scene/trail/recent at the other scene times. At every scene time the
    latest whole trail, then the latest recent part when it came after it (from the whole trail's
    last point on), are every position up to that time, in order: what a viewer opened there shows."""
    from uwsim.app.recording import McapRecorder

    _, path = run(tmp_path, "lauv_open_loop", 23.0)
    messages = list(read_messages(path))
    positions = [tuple(m["eta"][:3]) for topic, _, m in messages if topic == "/uwsim/state"]

    def points(m):
        line = m["entities"][0]["lines"][0]
        return [(p["x"], p["y"], p["z"]) for p in line["points"]]

    whole = {ns: points(m) for topic, ns, m in messages if topic == "/scene/trail"}
    recent = {ns: points(m) for topic, ns, m in messages if topic == "/scene/trail/recent"}
    assert sorted(whole) == [round(t * 1e9) for t in (1.0, 11.0, 21.0, 23.0)]
    assert McapRecorder.trail_period == 10.0
    assert sorted(recent) == [round(t * 1e9) for t in (*range(2, 11), *range(12, 21), 22, 23)]  # 23 s: the last step's
    for ns in sorted(whole | recent):
        latest_whole = max(w for w in whole if w <= ns)
        shown = list(whole[latest_whole])
        later = [r for r in recent if latest_whole < r <= ns]
        if later:
            part = recent[max(later)]
            assert part[0] == shown[-1]  # the recent strip starts where the whole one ends
            shown += part[1:]
        assert shown == positions[:round(ns / 5e7) + 1], ns  # every control step's position (20 Hz)


def test_the_trail_from_any_point_through_thinning_and_lost_positions(tmp_path):
    """The same through the trail's thinning (a cap of 400 points at 100 steps a second: it halves
    every few seconds, and early on the recent part reaches the cap within trail_period, which
    brings the whole trail sooner) and positions that are not finite (left out): at every scene
    time what a viewer shows (the latest whole trail, then the latest recent part when it came
    after it, joined at the whole trail's last point) is the first finite position and then
    finite positions up to then, in their order; the last whole trail, at most the cap, ends
    within one stride of the last finite position."""
    import numpy as np

    from uwsim.app.recording import McapRecorder, SceneDescription, StepRecord

    dt, n = 0.01, 3000  # 30 s at 100 points a second
    p_n = np.column_stack([np.arange(n) * 0.1, np.sin(np.arange(n) / 50.0), np.full(n, 2.0)])
    p_n[:150, 1] = np.nan  # none finite before 1.5 s: the first whole trail comes at 2 s
    p_n[1200:1450, 0] = np.inf
    p_n[2000::7, 2] = np.nan
    recorder = McapRecorder(tmp_path / "run.mcap", SceneDescription("v", [], np.zeros((0, 3)), [], []))
    recorder.trail_points = 400
    for k in range(n):
        recorder.log(StepRecord(t=dt * k, eta=np.concatenate([p_n[k], np.zeros(3)]), nu=np.zeros(6), nu_r=np.zeros(6),
                                wrench_b=np.zeros(6), current_n=np.zeros(3)))
    recorder.close()
    index = {tuple(p): k for k, p in enumerate(p_n.tolist()) if np.isfinite(p).all()}  # each position's step
    messages = list(read_messages(tmp_path / "run.mcap"))

    def points(m):
        return [(q["x"], q["y"], q["z"]) for q in m["entities"][0]["lines"][0]["points"]]

    whole = {ns: points(m) for topic, ns, m in messages if topic == "/scene/trail"}
    recent = {ns: points(m) for topic, ns, m in messages if topic == "/scene/trail/recent"}
    assert min(whole) == 2 * 10**9  # the first scene time with two finite positions
    assert min(np.diff(sorted(whole))[:-1]) < 1e9 * recorder.trail_period  # one came sooner: the recent part's cap
    assert max(len(r) for r in recent.values()) < recorder.trail_points and recorder._trail_stride >= 8  # thinned
    for ns in sorted(set(whole) | set(recent)):
        latest = max(w for w in whole if w <= ns)
        shown = list(whole[latest])
        later = [r for r in recent if latest < r <= ns]
        if later:
            part = recent[max(later)]
            assert part[0] == shown[-1]
            shown += part[1:]
        steps = [index[q] for q in shown]
        assert steps[0] == 150 and steps == sorted(set(steps)) and steps[-1] <= round(ns / 1e7), ns
    final = [index[q] for q in whole[max(whole)]]  # the close's whole trail: within one stride of the last finite step
    assert len(final) <= recorder.trail_points and max(index.values()) - recorder._trail_stride < final[-1]


def test_the_scene_comes_at_every_whole_second_of_sim_time(tmp_path):
    """/scene at 0, 1, ..., 6 s of a 6 s run (the last with the final record): not one control step
    late when the steps' sim times add up to a rounding error short of a second (they came at
    3.05, 4.1, 5.15 s)."""
    _, path = run(tmp_path, "lauv_open_loop", 6.0)
    times = [ns for topic, ns, _ in read_messages(path) if topic == "/scene"]
    assert times == [k * 1_000_000_000 for k in range(7)]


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
    states = [(m, ns) for _, ns, m in read_messages(path, topics=["/uwsim/state"])]
    assert before <= states[0][1] <= after and states[0][0]["t"] == 0.0
    first, last = states[0], states[-1]
    assert (last[1] - first[1]) * 1e-9 == pytest.approx(last[0]["t"] - first[0]["t"], abs=1e-6)
    stamp = last[0]["timestamp"]
    assert stamp["sec"] * 10**9 + stamp["nsec"] == last[1]
    assert (path.parent / "actuators.png").stat().st_size > 0  # the plots read sim time back


def test_batched_steps_keep_their_content_and_order(tmp_path):
    """Steps written in batches (here of 3, with other messages between): every step's messages
    carry its own numbers, bit for bit (a NaN only where it was), and the file keeps the order logged."""
    import numpy as np

    from uwsim.app.recording import McapRecorder, SceneDescription, StepRecord, log_reference_path
    from uwsim.dynamics import frames
    from uwsim.plant.geoms import Geom

    fin = Geom("fin", "box", (0.05, 0.01, 0.03), np.zeros(3), np.eye(3), (1, 1, 1, 1))
    scene = SceneDescription("v", [], np.zeros((0, 3)), [], [("ship", fin)], fins=[("f", fin, (-0.5, 0, 0), (0, 0, 1))],
                             thrusters=[("a", (0, 0, 0), (1, 0, 0))])
    rng = np.random.default_rng(3)
    records = [StepRecord(t=0.1 * k, eta=rng.normal(size=6), nu=rng.normal(size=6), nu_r=rng.normal(size=6),
                          wrench_b=rng.normal(size=6), current_n=rng.normal(size=3), actuator_names=("a", "f"),
                          actuator_command=rng.normal(size=2), actuator_actual=rng.normal(size=2),
                          thrust=rng.normal(size=1), fin_angles=rng.normal(size=1), controller_status=f"s{k}",
                          solve_time=1e-3 * k, cost=float(k), ships={"ship": (rng.normal(size=3), 0.1 * k)},
                          controller_extra={"allocation_unmet": [k]} if k % 2 else {})
               for k in range(8)]
    records[4].eta[1] = np.nan
    recorder = McapRecorder(tmp_path / "run.mcap", scene)
    recorder.batch_steps = 3
    log_reference_path(recorder, np.array([0.0, 1.0]), np.zeros((2, 6)))
    for r in records:
        recorder.log(r)
    recorder.close()
    messages = [(topic, m, ns) for topic, ns, m in read_messages(tmp_path / "run.mcap", log_time_order=False)]
    assert [topic for topic, _, _ in messages[:2]] == ["/plan", "/plan/scene"]  # logged before the first step
    times = [ns for _, _, ns in messages]
    assert times == sorted(times)
    states = [m for topic, m, _ in messages if topic == "/uwsim/state"]
    controllers = [m for topic, m, _ in messages if topic == "/uwsim/controller"]
    trees = [m for topic, m, _ in messages if topic == "/tf"]
    assert len(states) == len(controllers) == len(trees) == len(records)
    for r, state, controller, tree in zip(records, states, controllers, trees):
        assert np.array(state["eta"]).tobytes() == r.eta.tobytes()  # bitwise, NaN included
        assert state["nu_r"] == r.nu_r.tolist() and state["t"] == r.t
        assert controller["status"] == r.controller_status and controller["extra"] == r.controller_extra
        assert controller["cost"] == r.cost and controller["solve_time"] == r.solve_time
        base = next(tf for tf in tree["transforms"] if tf["child_frame_id"] == "base_link")
        if not np.isnan(r.eta).any():
            R = frames.rotation_from_quat(np.array([base["rotation"][k] for k in "wxyz"]))
            assert R == pytest.approx(frames.rotation_from_euler(*r.eta[3:]))
        else:
            assert np.isnan(base["translation"]["y"]) and not np.isnan(base["translation"]["x"])
    trail = [m for topic, m, _ in messages if topic == "/scene/trail"][-1]["entities"][0]["lines"][0]["points"]
    assert len(trail) == len(records) - 1  # every finite position


def test_the_encoder_gets_lengths_right_across_varint_boundaries():
    """Nested messages holding a timestamp whose lengths cross 127 bytes (a two-byte length), and
    stamps of every timestamp length (zero parts left out, seconds past 2**35): each decodes with
    the standard decoder to its own numbers and strings."""
    import numpy as np

    from uwsim.app.mcap_proto import TS, StepEncoder, Sub, length_delimited, vector

    transforms = message_class("foxglove.FrameTransforms", sdk_schema("foxglove.FrameTransforms"))
    rng = np.random.default_rng(5)
    stamps = [0, 7, 10**9, 10**9 + 5 * 10**8, 2**35 * 10**9 + 999_999_999, 123 * 10**9 + 1]
    for name_length in (82, 85, 88, 90, 92, 95, 140):  # first transform: 31 + name + 2..15 bytes of stamp
        name = b"n" * name_length
        encoder = StepEncoder({"/tf": [Sub(1, [TS, length_delimited(2, name), vector(4, [0, 1, 2])]),
                                       Sub(1, [TS, length_delimited(3, b"c"), vector(5, [3, 4, 5, 6])])]})
        numbers = rng.normal(size=(len(stamps), 7))
        for ns, row, (message,) in zip(stamps, numbers, encoder.encode(numbers, stamps, [()] * len(stamps))):
            tree = transforms.FromString(message)
            first, second = tree.transforms
            assert first.parent_frame_id == name.decode() and second.child_frame_id == "c"
            for tf in tree.transforms:
                assert tf.timestamp.seconds * 10**9 + tf.timestamp.nanos == ns
            t, q = first.translation, second.rotation
            assert [t.x, t.y, t.z, q.x, q.y, q.z, q.w] == row.tolist()


def test_line_strip_updates_decode_to_their_points_across_length_boundaries():
    """The trail's and the predicted path's foxglove.SceneUpdate (LineStripUpdate.encode_points,
    which joins the message's parts once) decode with the standard decoder to their frame, id,
    style, stamp and every point, from an empty strip to 2000 points (lengths crossing the one-,
    two- and three-byte varints), the points given as bytes or as the recorder's bytearray."""
    import numpy as np

    from uwsim.app.mcap_proto import LineStripUpdate, StepEncoder, points_bytes

    updates = message_class("foxglove.SceneUpdate", sdk_schema("foxglove.SceneUpdate"))
    strip, stamps = LineStripUpdate("ned", "trail", (1.0, 0.78, 0.0, 1.0), 0.05), StepEncoder({})
    rng = np.random.default_rng(11)
    for n, ns in ((0, 0), (1, 50_000_000), (4, 10**9), (564, 61 * 10**9), (565, 2**35 * 10**9 + 1), (2000, 300 * 10**9)):
        points = rng.normal(scale=100.0, size=(n, 3))
        for encoded in (points_bytes(points), bytearray(points_bytes(points))):
            (entity,) = updates.FromString(strip.encode_points(stamps.timestamp(ns), encoded)).entities
            (line,) = entity.lines
            assert (entity.frame_id, entity.id, entity.timestamp.seconds * 10**9 + entity.timestamp.nanos) == ("ned", "trail", ns)
            assert line.thickness == 0.05 and (line.color.r, line.color.g, line.color.b, line.color.a) == (1.0, 0.78, 0.0, 1.0)
            assert [(p.x, p.y, p.z) for p in line.points] == [tuple(p) for p in points.tolist()]


def test_step_rows_keep_each_steps_own_values_and_say_when_to_hand_them_over():
    """StepRows (the runner's block of steps for the recorders): ``add`` says True at the block's
    capacity (or once its wall-time budget is spent), each step keeps a copy of its predicted path
    and its extra as JSON as they were (a controller may reuse its array and dict), a step that
    fails leaves nothing behind, and ``take`` hands over exactly the steps added."""
    import numpy as np

    from uwsim.app.recording import RecordLayout, StepRows
    from uwsim.controllers import ControllerInfo

    layout = RecordLayout(("a",), 0, 0, ())
    rows = StepRows(layout, capacity=3, seconds=3600.0)
    predicted, extra = np.zeros((2, 6)), {"k": [0]}
    info = ControllerInfo(status="ok", predicted_eta=predicted, extra=extra)
    z = np.zeros

    def add(k, info=info):
        return rows.add(0.1 * k, info, z(6) + k, z(6), z(6), z(6), z(3), (np.array([k]), np.array([-k])), {}, None)

    assert [add(0), add(1)] == [False, False]
    predicted[:] = 1.0  # the controller's own array and dict, changed after the step
    extra["k"].append(1)
    bad = ControllerInfo(predicted_eta=np.zeros((2, 5)))
    with pytest.raises(ValueError, match="rows of 6 numbers"):
        add(9, bad)
    assert rows.n == 2
    assert add(2) is True  # the block is full
    steps = rows.take()
    assert steps.rows[:, 0].tolist() == [0.0, 0.1, 0.2] and steps.rows[:, 3].tolist() == [0.0, 1.0, 2.0]
    assert steps.rows[:, -2:].tolist() == [[0.0, 0.0], [1.0, -1.0], [2.0, -2.0]]  # command, actual
    assert [p[0, 0] for p in steps.predicted] == [0.0, 0.0, 1.0]
    assert steps.extras == [b'{"k": [0]}', b'{"k": [0]}', b'{"k": [0, 1]}']
    assert len(steps.statuses) == len(steps.navigation) == len(steps.wall_ns) == 3
    assert rows.n == 0 and StepRows(layout, capacity=3, seconds=0.0).add(0.0, info, z(6), z(6), z(6), z(6), z(3),
                                                                         (z(1), z(1)), {}, None) is True


def test_rerun_chunks_hold_flush_steps_rows_whatever_the_batches(tmp_path):
    """Batches of 3 steps into a Rerun recorder that sends every 5 rows: the vehicle's chunks hold
    5, 5, 5 and the last 2 rows (a batch is split where a chunk fills), stamped in order."""
    import uuid

    import numpy as np
    from rerun.chunk import RrdReader

    from uwsim.app.recording import RecordLayout, RerunRecorder, SceneDescription

    scene = SceneDescription("v", [], np.zeros((0, 3)), [], [])
    layout = RecordLayout(("a",), 0, 0, ())
    recorder = RerunRecorder(tmp_path / "run.rrd", scene, recording_id=str(uuid.uuid4()))
    recorder.flush_steps, recorder.flush_seconds = 5, 3600.0
    recorder.start(layout)
    rows = np.zeros((17, layout.width))
    rows[:, 0] = 0.1 * np.arange(17)
    for a in range(0, 17, 3):
        recorder.log_steps(_batch(rows[a:a + 3]))
    recorder.close()
    chunks = [c for c in RrdReader(str(tmp_path / "run.rrd")).stream().to_chunks()
              if c.entity_path == "/world/vehicle" and not c.is_static]
    assert [c.num_rows for c in chunks] == [5, 5, 5, 2]


def _batch(rows, complete=False, navigation=None):
    import numpy as np

    from uwsim.app.recording import StepBatch

    k = len(rows)
    return StepBatch(rows, np.arange(k, dtype=np.int64), ["ok"] * k, [None] * k, [b""] * k,
                     navigation or [None] * k, complete=complete)


def test_mcap_batches_complete_ones_written_at_once_and_a_failing_step_ends_the_batch(tmp_path):
    """A batch the runner marks complete is encoded and written at once (another waits for
    batch_steps); a step whose messages cannot be made (here its navigation step) ends the batch:
    the error comes out, the steps up to it are written, the ones after it are not."""
    import numpy as np

    from uwsim.app.recording import McapRecorder, RecordLayout, SceneDescription

    scene = SceneDescription("v", [], np.zeros((0, 3)), [], [])
    layout = RecordLayout(("a",), 0, 0, ())
    recorder = McapRecorder(tmp_path / "run.mcap", scene)
    recorder.batch_steps = 1000
    recorder.start(layout)
    rows = np.zeros((8, layout.width))
    rows[:, 0] = 0.1 * np.arange(8)
    recorder.log_steps(_batch(rows[:2]))
    assert len(recorder._texts) == 2  # waiting
    recorder.log_steps(_batch(rows[2:4], complete=True))
    assert len(recorder._texts) == 0  # written with the ones before
    with pytest.raises(AttributeError):
        recorder.log_steps(_batch(rows[4:8], navigation=[None, "not a navigation step", None, None]))
    assert len(recorder._texts) == 2 and len(recorder._values) == 2 * layout.width  # steps 4 and 5 wait
    recorder.close()
    states = [m["t"] for _, _, m in read_messages(tmp_path / "run.mcap", ["/uwsim/state"])]
    assert states == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])


def test_a_batch_whose_fields_fail_leaves_the_mcap_recorder_as_it_was(tmp_path):
    """McapRecorder.log_steps: when a step's controller fields cannot be encoded (an extra that is
    not JSON bytes), the error comes out and nothing of that batch is kept; later batches and the
    close still work. A layout given lists is a layout of tuples (it keys the shared encoder)."""
    import numpy as np

    from uwsim.app.recording import McapRecorder, RecordLayout, SceneDescription, StepBatch

    layout = RecordLayout(["a"], 0, 0, [])
    assert layout == RecordLayout(("a",), 0, 0, ()) and hash(layout) == hash(RecordLayout(("a",), 0, 0, ()))
    recorder = McapRecorder(tmp_path / "run.mcap", SceneDescription("v", [], np.zeros((0, 3)), [], []))
    recorder.start(layout)
    rows = np.zeros((4, layout.width))
    rows[:, 0] = 0.1 * np.arange(4)
    bad = StepBatch(rows[:2], np.arange(2), ["ok"] * 2, [None] * 2, [b"", "not bytes"], [None] * 2)
    with pytest.raises(TypeError):
        recorder.log_steps(bad)
    assert len(recorder._values) == 0 and len(recorder._texts) == 0
    recorder.log_steps(_batch(rows[2:], complete=True))
    recorder.close()
    states = [m["t"] for _, _, m in read_messages(tmp_path / "run.mcap", ["/uwsim/state"])]
    assert states == pytest.approx([0.2, 0.3])


def test_the_stamp_parts_an_encoder_keeps_stay_bounded():
    """StepEncoder.timestamp keeps at most STAMP_PARTS_KEPT encoded parts of each kind (stamps on
    the wall clock bring a new nanoseconds part every step, and a process shares one encoder
    between its runs); the stamps encoded after it dropped them are the bytes a new encoder gives."""
    from uwsim.app.mcap_proto import STAMP_PARTS_KEPT, StepEncoder

    encoder = StepEncoder({})
    stamps = [1_700_000_000 * 10**9 + 50_000_017 * k for k in range(2 * STAMP_PARTS_KEPT + 100)]
    first = [encoder.timestamp(ns) for ns in stamps]
    assert 0 < len(encoder._nanos) <= STAMP_PARTS_KEPT and 0 < len(encoder._seconds) <= STAMP_PARTS_KEPT
    assert len(set(ns % 10**9 for ns in stamps)) > STAMP_PARTS_KEPT  # (the cap was reached)
    assert first == [encoder.timestamp(ns) for ns in stamps] == [StepEncoder({}).timestamp(ns) for ns in stamps]


def test_plain_steps_are_written_as_the_step_by_step_path_writes_them(tmp_path, monkeypatch):
    """McapRecorder.log_steps: steps without predicted paths or navigation wait through a shortcut
    (_pend_plain_steps: the scenes' steps found by bisection); its file holds the same messages in
    the same order as the step-by-step path's (_pend_steps), over 3 batches of a 7 s run whose step
    times add up to a rounding error off each second (a scene at every second, 0 to 7 s)."""
    from types import SimpleNamespace

    import numpy as np

    from uwsim.app.recording import McapRecorder, RecordLayout, SceneDescription

    scene = SceneDescription("v", [], np.zeros((0, 3)), [], [])
    layout = RecordLayout(("a",), 0, 0, ())
    rows = np.zeros((141, layout.width))
    rows[:, 0] = np.cumsum([0.0] + [0.05] * 140)  # 3.05 and 5.15 come out a rounding error short
    rows[:, 3:6] = np.arange(141)[:, None]  # positions: the trail
    plain = []

    def written(name: str) -> list:
        recorder = McapRecorder(tmp_path / name, scene)
        recorder.start(layout)
        for part in np.split(rows, [50, 100]):
            recorder.log_steps(_batch(part, complete=True))
        recorder.close()
        with open(tmp_path / name, "rb") as f:  # in the file's order
            return [(channel.topic, message.log_time, message.data)
                    for _, channel, message in make_reader(f).iter_messages(log_time_order=False)]

    shortcut = McapRecorder._pend_plain_steps
    monkeypatch.setattr(McapRecorder, "_pend_plain_steps",
                        lambda self, first, times: plain.append(len(times)) or shortcut(self, first, times))
    fast = written("plain.mcap")
    assert plain == [50, 50, 41]
    monkeypatch.setattr(McapRecorder, "_pend_plain_steps", lambda self, first, times: self._pend_steps(
        SimpleNamespace(predicted=[None] * len(times), navigation=[None] * len(times)), first, times))
    assert fast == written("steps.mcap")
    assert [ns for topic, ns, _ in fast if topic == "/scene"] == [k * 1_000_000_000 for k in range(8)]


def test_rerun_close_waits_for_the_file_when_sending_fails(tmp_path):
    """RerunRecorder.close: when sending the last columns fails, the error comes out only after the
    file sink has finished the file (its thread joined, the file readable with its footer)."""
    import uuid

    import numpy as np
    from rerun.chunk import RrdReader

    from uwsim.app.recording import RecordLayout, RerunRecorder, SceneDescription

    recorder = RerunRecorder(tmp_path / "run.rrd", SceneDescription("v", [], np.zeros((0, 3)), [], []),
                             recording_id=str(uuid.uuid4()))
    recorder.start(RecordLayout(("a",), 0, 0, ()))

    def fail():
        raise RuntimeError("send failed")

    recorder._send = fail
    with pytest.raises(RuntimeError, match="send failed"):
        recorder.close()
    assert not recorder._closing.is_alive()
    assert "/world" in RrdReader(str(tmp_path / "run.rrd")).store().schema().entity_paths()
