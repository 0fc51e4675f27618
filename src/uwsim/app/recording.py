"""Run records: an MCAP log Foxglove opens as it is, and a Rerun recording.

Both are written as the run goes (nothing is held back in memory beyond a chunk's worth:
MCAP's 64 KiB chunk and the numbers of its last ``McapRecorder.batch_steps`` control steps or
``flush_seconds`` of wall time, Rerun's rows of the last ``RerunRecorder.flush_steps`` control
steps or ``flush_seconds``) and both take the same steps, stamped in sim time: each step's
numbers as one row of a :class:`RecordLayout`, many steps at once as a :class:`StepBatch`
(``log_steps``; the runner gathers them from the plant in a :class:`StepRows`), one step through
``log_row``, or a :class:`StepRecord` through ``log``, which builds its row.

MCAP: the per-step topics and the trail (``PROTOBUF_TOPICS``) are protobuf messages with protobuf schemas
(:mod:`uwsim.app.mcap_proto`): Foxglove's own ``foxglove.FrameTransforms`` (``/tf``: the transform
tree ``world`` (z up) -> ``ned`` -> ``base_link`` (FRD) -> each fin, and ``ned`` -> each ship),
``foxglove.PoseInFrame`` and ``foxglove.SceneUpdate`` (``/scene/prediction``, the predicted path, and
``/scene/trail``, the path so far, and ``/scene/trail/recent``, its latest part),
and the ``uwsim.*`` topics with the full state, actuators, wrench, current and controller info.
The scene (``foxglove.SceneUpdate``) and the topics added with
:meth:`McapRecorder.add_topic` are JSON messages with JSON schemas. Read them back with
:func:`uwsim.app.records_read.read_messages`.

Rerun: NED view coordinates, a ``sim_time`` timeline, the vehicle's geoms
under ``world/vehicle``, its trail, waypoints, obstacles and ships, the current
arrow, the predicted trajectory, a chase camera (``world/chase_camera``) and time series
under ``plots/``; the blueprint is :func:`default_blueprint`.
"""

from __future__ import annotations

import bisect
import functools
import json
import logging
import math
import os
import re
import threading
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..dynamics import frames
from ..plant.geoms import Geom
from .mcap_proto import (POINT_BYTES, PREDICTED_ETA_WIDTH, TS, LineStripUpdate, StepEncoder, Sub, Var, fixed_bytes,
                         key, length_delimited, packed, points_bytes, protobuf_schemas, varint, vector)


@dataclass
class StepRecord:
    """Everything logged at one control step (SI units, radians, Fossen frames)."""

    t: float
    eta: np.ndarray
    nu: np.ndarray
    nu_r: np.ndarray
    wrench_b: np.ndarray
    current_n: np.ndarray
    actuator_names: tuple = ()
    actuator_command: np.ndarray | None = None
    actuator_actual: np.ndarray | None = None
    thrust: np.ndarray | None = None  # per thruster (N)
    fin_angles: np.ndarray | None = None  # per fin (rad)
    controller_status: str = "ok"
    solve_time: float = 0.0
    cost: float = math.nan
    predicted_eta: np.ndarray | None = None
    controller_extra: dict = field(default_factory=dict)  # e.g. allocation_unmet
    ships: dict = field(default_factory=dict)  # name -> (p_n, psi)
    navigation: object = None  # uwsim.navigation.loop.NavigationStep when [navigation] is set


@dataclass(frozen=True)
class SceneDescription:
    """The static parts of a run for the recorders."""

    vehicle: str
    vehicle_geoms: list
    waypoints_n: np.ndarray  # (K, 3)
    obstacles: list  # Geom in NED
    ships: list  # (name, Geom in the ship's own NED-aligned frame)
    fins: list = field(default_factory=list)  # (name, Geom about its hinge, hinge point FRD, hinge axis FRD)
    thrusters: list = field(default_factory=list)  # (name, position FRD, axis FRD)
    chase_distance_m: float = 2.5  # the video's chase camera: this far behind and above the vehicle


def _stamp(t: float) -> dict:
    sec, nsec = divmod(int(round(t * 1e9)), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _quat_xyzw(R: np.ndarray) -> dict:
    w, x, y, z = frames.quat_from_rotation(R)
    return {"x": x, "y": y, "z": z, "w": w}


def _vec(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _or_empty(a):
    return () if a is None else a


# --------------------------------------------------------------------- MCAP
_SCHEMA_DIR = Path(__file__).with_name("foxglove_schemas")


def _official_schema(name: str) -> dict:
    """Foxglove's official JSON schema of ``foxglove.<name>``, vendored from ``@foxglove/schemas``
    (``foxglove_schemas/README.md`` says which version and how)."""
    return json.loads((_SCHEMA_DIR / f"{name}.json").read_text())


FOXGLOVE_SCHEMAS = {f"foxglove.{name}": _official_schema(name)
                    for name in ("FrameTransforms", "PoseInFrame", "SceneUpdate")}
"""Foxglove's own JSON schemas: the scene topics' in run.mcap; the others' JSON form."""

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_NUM_ARRAY = {"type": "array", "items": {"type": "number"}}
TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/scene": "foxglove.SceneUpdate",
    "/scene/trail": "foxglove.SceneUpdate",
    "/scene/trail/recent": "foxglove.SceneUpdate",
    "/scene/prediction": "foxglove.SceneUpdate",
    "/uwsim/state": "uwsim.State",
    "/uwsim/actuators": "uwsim.Actuators",
    "/uwsim/wrench": "uwsim.Wrench",
    "/uwsim/current": "uwsim.Current",
    "/uwsim/controller": "uwsim.ControllerInfo",
}
"""MCAP topic -> schema name."""

TIME_MODES = ("sim", "wall")
"""``[outputs] time``: stamps from 0 (sim time) or from the wall clock at the run's start plus sim time."""

_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")


_SIM_TIME_TOLERANCE = 1e-6  # s: far above the rounding of summed physics steps, far below any control step
_WORLD_NED = (1.0, 0.0, 0.0, 0.0)  # world (z up) -> ned: half a turn about north
_STAMP_MARK = "\u0000stamp"  # stands for a timestamp in a message serialised once, replaced at each publish
_STAMP_MARK_JSON = json.dumps(_STAMP_MARK).encode()


def _entity(ts: dict, frame_id: str, entity_id: str, frame_locked: bool, **primitives) -> dict:
    """A foxglove.SceneEntity with every field the official schema requires (no lifetime limit)."""
    entity = {"timestamp": ts, "frame_id": frame_id, "id": entity_id, "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": frame_locked, "metadata": [], **{kind: [] for kind in _PRIMITIVES}}
    entity.update(primitives)
    return entity


class McapRecorder:
    """Streams control steps (batches through :meth:`log_steps`, rows through :meth:`log_row`, or
    StepRecords through :meth:`log`) into an MCAP file through Foxglove's SDK writer (chunked): protobuf
    messages for the per-step topics and the trail (``PROTOBUF_TOPICS``), JSON for the scene and added topics.

    Every control step writes one ``/tf`` message holding the whole transform tree (``world`` ->
    ``ned`` -> ``base_link`` -> each fin, ``ned`` -> each ship), so a viewer opened at any point
    of the file has it; ``/vehicle/pose``, and the ``uwsim.*`` topics; the predicted path, when
    the controller has one, as a ``/scene/prediction`` line strip. Every ``scene_period`` seconds
    of sim time (from the first step on) the scene (``/scene``: vehicle, fins, ships in their own
    moving frames, waypoints, obstacles) is published again, and the trail: the whole trail so far
    (``/scene/trail``, a line strip of at most ``trail_points`` points) every ``trail_period``
    seconds (sooner when the part since the last one holds ``trail_points`` points) and at the
    end, and at the other scene times the part since the last whole trail (``/scene/trail/recent``,
    a line strip from its last point). At any time the latest whole trail, and the latest recent
    part when it came after it, are the whole trail up to then; no message repeats the whole
    trail every second (a trail republished whole each second made up most of a long run's file).

    Stamps (MCAP log times and each message's ``timestamp``) are sim time, or with ``time="wall"``
    the wall clock at the recorder's start plus sim time (Foxglove then shows the run's date);
    ``uwsim.*`` messages also carry sim time itself in ``t``. Chunks of ``chunk_size`` bytes
    (before compression) reach the file as each fills: a run killed outright keeps every complete
    chunk (``uwsim repair`` indexes them).

    A step's numbers are kept as a row; every ``batch_steps`` steps or ``flush_seconds`` of wall
    time, and at close, :meth:`flush` encodes the waiting steps' messages (quaternions per column,
    the fixed bytes of every step in one gather, see :class:`_StepMessages`) and writes them with the
    other messages in the order they were logged. A run killed outright also loses these waiting steps.
    """

    chunk_size = 64 * 1024  # before compression: about 1.5 s of sim of the LAUV open-loop scenario
    scene_period = 1.0  # s of sim time between republished scenes and trails
    trail_period = 10.0  # s of sim time between whole trails (the recent part between them, every scene_period)
    trail_points = 2000  # the trail keeps every point until then, then every second one, and so on
    batch_steps = 256  # control steps whose messages are encoded together (12.8 s of the LAUV's sim)
    flush_seconds = 1.0  # and at least this often (wall time), however slow the run

    def __init__(self, path: Path, scene: SceneDescription, *, time_mode: str = "sim"):
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        if time_mode not in TIME_MODES:
            raise ValueError(f"time_mode: expected one of {TIME_MODES}, found {time_mode!r}")
        self.path = Path(path)
        self._foxglove = foxglove
        self._context = foxglove.Context()
        options = MCAPWriteOptions(chunk_size=self.chunk_size, compression=MCAPCompression.Lz4,
                                   compression_threads=0)
        self._writer = foxglove.open_mcap(Path(path), allow_overwrite=True, context=self._context,
                                          writer_options=options)
        self._write_errors = WriterErrors()  # attached last in __init__; close() takes it off
        self._origin_ns = time.time_ns() if time_mode == "wall" else 0
        self._channels = {}
        for topic, name in TOPICS.items():
            if topic in PROTOBUF_TOPICS:
                self._add_protobuf_topic(topic, name)
            else:
                self.add_topic(topic, name, FOXGLOVE_SCHEMAS[name])
        self._step_logs = [self._channels[topic].base.log for topic in _STEP_TOPICS]
        self._scene = scene
        self._prediction = LineStripUpdate("ned", "prediction", (1.0, 0.3, 0.8, 1.0), 0.08)
        self._trail_strip = LineStripUpdate("ned", "trail", _TRAIL_RGBA, _TRAIL_WIDTH_M)
        self._recent_strip = LineStripUpdate("ned", "trail_recent", _TRAIL_RGBA, _TRAIL_WIDTH_M)
        self._fins = tuple((name, tuple(_floats(pivot)), tuple(_floats(axis))) for name, _, pivot, axis in scene.fins)
        self._layout: RecordLayout | None = None
        self._steps: _StepMessages | None = None
        self._values, self._texts = array("d"), []  # the waiting steps' rows, and their strings
        self._pending: list = []  # in the order logged: a step's index, (topic, ns, data), or a call
        self._statuses: dict = {}  # controller status -> its encoded field
        self._last_flush = time.monotonic()
        self._trail = bytearray()  # the trail's points (x, y, z m, NED) encoded (mcap_proto.points_bytes)
        self._recent = bytearray()  # those since the last whole trail, from its last point
        self._trail_stride, self._trail_seen, self._next_whole_trail = 1, 0, -math.inf
        self._next_scene, self._last_t = -math.inf, 0.0
        self._scene_parts: list | None = None  # /scene serialised once, cut where its stamps go
        logging.getLogger("foxglove").addHandler(self._write_errors)  # last: a failed __init__ leaves none

    # --- stamps and writing
    def _ns(self, t: float) -> int:
        return self._origin_ns + round(t * 1e9)

    def stamp(self, t: float) -> dict:
        """The ``timestamp`` of a message at sim time ``t`` (s), as this recorder stamps them."""
        sec, nsec = divmod(self._ns(t), 1_000_000_000)
        return {"sec": sec, "nsec": nsec}

    def _put(self, topic: str, ns: int, data: str | bytes) -> None:
        """One message, written in its turn at the next :meth:`flush`."""
        self._pending.append((topic, ns, data))

    def _emit(self, topic: str, ns: int, data: str | bytes) -> None:
        """Write one message (JSON text or encoded protobuf); raises OSError once the writer has
        failed (it only logs its failures)."""
        if isinstance(data, str):
            data = data.encode()
        self._channels[topic].base.log(data, ns, None)  # bytes, past the wrapper's type checks
        self._raise_write_error()

    def _emit_step(self, ns: int, messages) -> None:
        """Write one step's messages (encoded, in ``_STEP_TOPICS`` order); :meth:`flush` looks for
        a failure after each step (the writer only logs it)."""
        for log, data in zip(self._step_logs, messages):
            log(data, ns, None)

    def _raise_write_error(self) -> None:
        """OSError once the writer has failed (it only logs its failures)."""
        if self._write_errors.first is not None:
            raise writer_error(self._write_errors.first)

    def _write(self, topic: str, t: float, msg: dict) -> None:
        """One message (a dict) at sim time ``t``; non-finite numbers become null."""
        self._put(topic, self._ns(t), _json(msg))

    def log_transform(self, t: float, parent: str, child: str, translation, rotation_xyzw) -> None:
        """One more transform on ``/tf`` at sim time ``t`` (a protobuf foxglove.FrameTransforms holding
        it alone), e.g. the navigation estimate's frame; written in its turn at the next flush."""
        ns = self._ns(t)
        fields = fixed_bytes(_transform_fields(parent, child, tuple(map(float, translation)),
                                               tuple(map(float, rotation_xyzw))))
        self._put("/tf", ns, length_delimited(1, self._steps.timestamp(ns) + fields))

    def add_topic(self, topic: str, schema_name: str, schema: dict) -> None:
        """Register one more topic and its JSON schema (uwsim.navigation's sensors)."""
        if topic in self._channels:
            return
        fg = self._foxglove
        self._channels[topic] = fg.Channel(topic, message_encoding="json", context=self._context,
                                           schema=fg.Schema(name=schema_name, encoding="jsonschema",
                                                            data=json.dumps(schema).encode()))

    def _add_protobuf_topic(self, topic: str, schema_name: str) -> None:
        fg = self._foxglove
        self._channels[topic] = fg.Channel(topic, message_encoding="protobuf", context=self._context,
                                           schema=fg.Schema(name=schema_name, encoding="protobuf",
                                                            data=protobuf_schemas()[schema_name]))

    # --- one control step
    def start(self, layout: RecordLayout) -> None:
        """Fix the layout of the steps' rows (:meth:`log` does at the first step when not called)."""
        self._layout = layout
        self._steps = _step_messages(layout, self._fins)

    def log(self, r: StepRecord):
        """One control step (:meth:`log_row` of its row)."""
        if self._layout is None:
            self.start(RecordLayout.of(r, self._scene))
        self.log_row(r.t, self._layout.row(r), r.controller_status, r.predicted_eta, r.controller_extra, r.navigation)

    def log_row(self, t: float, row: np.ndarray, status: str = "ok", predicted_eta=None, extra: dict | None = None,
                navigation=None) -> None:
        """One control step: its numbers (``row``, :meth:`RecordLayout.pack` in the layout of
        :meth:`start`) and strings (:meth:`log_steps` of one step)."""
        self.log_steps(StepBatch.one(self._layout, t, row, status, predicted_eta, extra, navigation))

    def log_steps(self, steps: "StepBatch") -> None:
        """Keep the steps' numbers and strings; their messages are encoded and written at the next
        :meth:`flush` (every ``batch_steps`` steps or ``flush_seconds`` of wall time, at a batch
        ``complete`` and at close), in the order logged: each step's, its predicted path, the scene
        when one is due, its navigation step's messages. When a step's messages cannot be made,
        the batch ends there (the steps after it are dropped) and the error is raised."""
        _check_batch(steps, self._layout)
        fields = self._step_fields(steps)  # (before the rows: a step whose fields fail leaves nothing)
        self._values.frombytes(steps.rows.tobytes())
        first = len(self._texts)
        self._texts += fields
        times = steps.rows[:, 0].tolist()
        if (steps.navigation.count(None) == len(times) and not steps.predicts()
                and bool(np.all(np.diff(steps.rows[:, 0]) >= 0)) and bool(np.isfinite(steps.rows[:, 0]).all())):
            self._pend_plain_steps(first, times)  # nothing in these steps can fail
        else:
            self._pend_steps(steps, first, times)
        if (steps.complete or len(self._texts) >= self.batch_steps
                or time.monotonic() - self._last_flush >= self.flush_seconds):
            self.flush()

    def _pend_steps(self, steps: "StepBatch", first: int, times: list) -> None:
        """Steps first, first + 1, ... (``steps`` at ``times``, s) waiting in their turn, each
        followed by its predicted path, the scene when one is due and its navigation step's
        messages; when a step's messages cannot be made, the steps from it on are dropped."""
        pending, kept = self._pending, 0
        if steps.navigation.count(None) < len(steps.navigation):
            from .navigation_records import log_mcap
        try:
            for k, (t, predicted, navigation) in enumerate(zip(times, steps.predicted, steps.navigation)):
                path = None
                if predicted is not None:
                    ns = self._ns(t)
                    path = self._prediction.encode(self._steps.timestamp(ns), predicted[:, :3])
                pending.append(first + k)
                kept, self._last_t = k + 1, t
                if path is not None:
                    pending.append(("/scene/prediction", ns, path))
                if t >= self._next_scene - _SIM_TIME_TOLERANCE:  # (the steps' times add up to a rounding error off)
                    self._pend_scene(t)
                if navigation is not None:
                    log_mcap(self, t, navigation)
        finally:
            if kept < len(times):  # the steps without messages waiting: not encoded either
                del self._texts[first + kept:]
                del self._values[(first + kept) * self._layout.width:]

    def _pend_plain_steps(self, first: int, times: list) -> None:
        """Steps first, first + 1, ... at ``times`` (s, in order) without predicted paths or
        navigation, waiting as :meth:`_pend_steps` keeps them: each step, and after it the scene
        when one is due (found by bisection, not step by step)."""
        pending, k = self._pending, 0
        while k < len(times):
            due = bisect.bisect_left(times, self._next_scene - _SIM_TIME_TOLERANCE, k)
            pending.extend(range(first + k, first + min(due + 1, len(times))))
            if due < len(times):
                self._pend_scene(times[due])
            k = due + 1
        if times:
            self._last_t = times[-1]

    def _pend_scene(self, t: float) -> None:
        """The scene and the trail up to the step at ``t`` (s), waiting after it; the next one due
        ``scene_period`` later."""
        self._pending.append(functools.partial(self._publish_scene, t))
        self._next_scene = t + self.scene_period

    def _step_fields(self, steps: "StepBatch") -> list:
        """Each step's encoded status, predicted path and extra (uwsim.ControllerInfo's fields); the
        steps of a status share one tuple when none has a predicted path or an extra (a PID's, an
        open loop's)."""
        if not any(steps.extras) and not steps.predicts():
            shared = {status: (self._status_field(status), b"", _EXTRA_EMPTY) for status in set(steps.statuses)}
            return [shared[status] for status in steps.statuses]
        return [(self._status_field(status), _predicted_field(predicted),
                 length_delimited(_EXTRA, extra) if extra else _EXTRA_EMPTY)
                for status, predicted, extra in zip(steps.statuses, steps.predicted, steps.extras)]

    def _status_field(self, status) -> bytes:
        """uwsim.ControllerInfo's status field, encoded."""
        field = self._statuses.get(status)
        if field is None:
            field = self._statuses[status] = length_delimited(_STATUS, str(status).encode())
        return field

    def flush(self) -> None:
        """Write every waiting message, in the order logged (each step's: /tf, /vehicle/pose, the
        uwsim.* topics); a write failure (the writer only logs it) is raised after the step or
        message it came with."""
        self._last_flush = time.monotonic()
        pending, self._pending = self._pending, []
        steps = self._steps.encode(np.frombuffer(self._values, dtype=float), self._texts,
                                   self._origin_ns) if self._texts else []
        self._values, self._texts = array("d"), []
        errors = self._write_errors
        for item in pending:
            if item.__class__ is int:  # a step
                ns, messages, point = steps[item]
                self._emit_step(ns, messages)
                if errors.first is not None:
                    self._raise_write_error()
                self._add_to_trail(point)
            elif callable(item):
                item()
            else:
                self._emit(*item)

    # --- the trail and the scene
    def _add_to_trail(self, point: bytes | None) -> None:
        """Every ``stride``-th position (encoded; None when not finite); when ``trail_points`` are
        held, every second one is dropped."""
        if self._trail_seen % self._trail_stride == 0 and point is not None:
            self._trail += point
            self._recent += point
            if len(self._trail) >= POINT_BYTES * self.trail_points:
                self._trail = bytearray(np.frombuffer(self._trail, dtype=np.uint8).reshape(-1, POINT_BYTES)[::2])
                self._trail_stride *= 2
        self._trail_seen += 1

    def _publish_scene(self, t: float) -> None:
        """The scene and the trail so far, stamped ``t``."""
        if self._scene_parts is None:
            text = json.dumps(self._scene_message(_STAMP_MARK), allow_nan=False, default=_json_default)
            self._scene_parts = text.encode().split(_STAMP_MARK_JSON)
        stamp = self.stamp(t)  # written as json.dumps writes it
        self._emit("/scene", self._ns(t), f'{{"sec": {stamp["sec"]}, "nsec": {stamp["nsec"]}}}'.encode()
                   .join(self._scene_parts))
        self._publish_trail(t)

    def _scene_message(self, ts) -> dict:
        """The /scene message (what does not move, or moves with its frame), its entities stamped ``ts``."""
        sc = self._scene
        entities = [_entity(ts, "base_link", "vehicle", True, **_foxglove_primitives(sc.vehicle_geoms))]
        world_geoms = list(sc.obstacles) + [
            Geom(f"waypoint_{i}", "sphere", (0.3,), np.asarray(p), np.eye(3), (0.1, 0.8, 0.2, 1.0))
            for i, p in enumerate(sc.waypoints_n)]
        entities.append(_entity(ts, "ned", "world", False, **_foxglove_primitives(world_geoms)))
        for name, geom, _, _ in sc.fins:
            entities.append(_entity(ts, name, name, True, **_foxglove_primitives([geom])))
        for name, geom in sc.ships:  # in the ship's own frame, which /tf moves every step
            entities.append(_entity(ts, name, name, True, **_foxglove_primitives([geom])))
        return {"deletions": [], "entities": entities}

    def _publish_trail(self, t: float, whole: bool = False) -> None:
        """The trail so far as one line strip on /scene/trail (once it has two points), when
        ``whole``, when ``trail_period`` has passed since the last one or when the part since then
        holds ``trail_points`` points; else that part on /scene/trail/recent (once it has two points)."""
        if len(self._trail) < 2 * POINT_BYTES:
            return
        ns = self._ns(t)
        if (whole or t >= self._next_whole_trail - _SIM_TIME_TOLERANCE
                or len(self._recent) >= POINT_BYTES * self.trail_points):
            self._emit("/scene/trail", ns, self._trail_strip.encode_points(self._steps.timestamp(ns), self._trail))
            self._next_whole_trail = t + self.trail_period
            self._recent = self._trail[-POINT_BYTES:]  # the recent part starts where this one ends
        elif len(self._recent) >= 2 * POINT_BYTES:
            self._emit("/scene/trail/recent", ns, self._recent_strip.encode_points(self._steps.timestamp(ns), self._recent))

    def close(self):
        try:
            self.flush()
            if len(self._recent) >= 2 * POINT_BYTES:  # points since the last whole trail: it, to its end
                self._publish_trail(self._last_t, whole=True)
        finally:
            logging.getLogger("foxglove").removeHandler(self._write_errors)
            self._writer.close()


class WriterErrors(logging.Handler):
    """The first write failure foxglove's MCAP writer reports. It does not raise when a write fails
    (a full disk): it logs ``error logging message: McapError(Io(Os { code: 28, ... }))`` for that
    message and every later one, and raises only at its close. Watches the ``foxglove`` logger,
    which is the process's: a failure is seen by every MCAP recorder open at that moment."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.first: str | None = None

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if self.first is None and message.startswith("error logging message"):
            self.first = message


def writer_error(message: str) -> OSError:
    """The OSError a logged writer failure stands for: with its OS error code when it names one."""
    code = re.search(r"\bcode: (\d+)", message)
    if code is None:
        return OSError(message)
    return OSError(int(code.group(1)), os.strerror(int(code.group(1))))


_STEP_TOPICS = ("/tf", "/vehicle/pose", "/uwsim/state", "/uwsim/actuators", "/uwsim/wrench", "/uwsim/current",
                "/uwsim/controller")
"""The messages every control step writes, in this order."""
PROTOBUF_TOPICS = _STEP_TOPICS + ("/scene/prediction", "/scene/trail", "/scene/trail/recent")
"""The topics written as protobuf (the others are JSON)."""


_TRAIL_RGBA, _TRAIL_WIDTH_M = (1.0, 0.78, 0.0, 1.0), 0.05  # the trail's strips (whole and recent): colour, width (m)

_STATUS, _PREDICTED, _WIDTH_FIELD, _EXTRA = 3, 6, 7, 8  # uwsim.ControllerInfo's fields written per step
_EXTRA_EMPTY = length_delimited(_EXTRA, b"{}")


@functools.lru_cache(maxsize=8)
def _step_messages(layout: RecordLayout, fins: tuple) -> "_StepMessages":
    """The step encoder of a layout and fins (name, pivot, axis), shared by the MCAP recorders of
    a process (a sweep's, a Gymnasium environment's runs): its encoding plans, built at first use
    for each timestamp length, are a few ms a run. What else it keeps is bounded: the encoded
    parts of the stamps it met (``mcap_proto.STAMP_PARTS_KEPT`` of each kind)."""
    return _StepMessages(layout, list(fins))


class _StepMessages:
    """The per-step MCAP messages of many steps at once, protobuf (:class:`mcap_proto.StepEncoder`):
    the numbers they need (a step's row, then the quaternions of the vehicle, each fin and each ship,
    computed per column) fill every fixed byte of the ``_STEP_TOPICS`` messages in one gather per
    batch; only the timestamps and the controller's status, predicted path and extra vary."""

    def __init__(self, layout: RecordLayout, fins: list):
        self.layout, self.fins = layout, fins[:layout.n_fins]
        self._encoder = StepEncoder(self.topics())
        assert tuple(self._encoder.topics) == _STEP_TOPICS
        self._position = layout.slices()["eta"].start  # x, y, z: the first three of eta

    def topics(self) -> dict:
        """Each per-step topic's message as encoder items (bytes, columns of :meth:`_numbers`, TS,
        Var: 0 status, 1 predicted path, 2 extra)."""
        layout = self.layout
        col = {k: range(v.start, v.stop) for k, v in layout.slices().items()}
        q = layout.width  # the vehicle's quaternion, then each fin's, then each ship's
        eta = col["eta"]

        def tf(parent: str, child: str, translation, rotation) -> Sub:
            return Sub(1, [TS, *_transform_fields(parent, child, translation, rotation)])

        def quat(i: int) -> range:
            return range(q + 4 * i, q + 4 * i + 4)

        transforms = [tf("world", "ned", (0.0, 0.0, 0.0), _WORLD_NED), tf("ned", "base_link", eta[:3], quat(0))]
        transforms += [tf("base_link", name, pivot, quat(1 + i)) for i, (name, pivot, _) in enumerate(self.fins)]
        transforms += [tf("ned", name, col["ships"][4 * j:4 * j + 3], quat(1 + layout.n_fins + j))
                       for j, name in enumerate(layout.ships)]
        t = [key(2, 1), col["t"][0]]
        return {
            "/tf": transforms,
            "/vehicle/pose": [TS, length_delimited(2, b"ned"), Sub(3, [vector(1, eta[:3]), vector(2, quat(0))])],
            "/uwsim/state": [TS, *t, *packed(3, eta), *packed(4, col["nu"]), *packed(5, col["nu_r"])],
            "/uwsim/actuators": [TS, *t, *[length_delimited(3, n.encode()) for n in layout.actuators],
                                 *packed(4, col["command"]), *packed(5, col["actual"])],
            "/uwsim/wrench": [TS, *packed(2, col["wrench"])],
            "/uwsim/current": [TS, *packed(2, col["current"])],
            "/uwsim/controller": [TS, *t, key(4, 1), col["solve"][0], key(5, 1), col["cost"][0],
                                  key(_WIDTH_FIELD, 0) + varint(PREDICTED_ETA_WIDTH), Var(0), Var(1), Var(2)]}

    def timestamp(self, ns: int) -> bytes:
        """The encoded ``timestamp`` field of a stamp (ns)."""
        return self._encoder.timestamp(ns)

    def _numbers(self, x: np.ndarray) -> np.ndarray:
        """Each step's row, then the quaternions (x, y, z, w) of the vehicle, each fin and each ship."""
        lay, col = self.layout, self.layout.slices()
        cols = [x, quats_from_euler(x[:, col["eta"]][:, 3:])]
        fins = x[:, col["fins"]]
        cols += [_quats_axis_angle(axis, fins[:, i]) for i, (_, _, axis) in enumerate(self.fins)]
        ships = x[:, col["ships"]].reshape(len(x), -1, 4)
        cols += [_quats_axis_angle(_DOWN, ships[:, j, 3]) for j in range(len(lay.ships))]
        return np.column_stack(cols)

    def encode(self, values: np.ndarray, fields: list, origin_ns: int) -> list:
        """(log time ns, the step's messages, its trail point encoded or None when not finite) for
        each step of ``values`` (the rows, flat) and ``fields`` (status, predicted path and extra,
        encoded)."""
        x = values.reshape(len(fields), self.layout.width)
        position = x[:, self._position:self._position + 3]
        on_trail = np.isfinite(position).all(axis=1).tolist()
        encoded = points_bytes(position)
        points = [encoded[i:i + POINT_BYTES] if trail else None
                  for i, trail in zip(range(0, len(encoded), POINT_BYTES), on_trail)]
        ns = (origin_ns + np.round(x[:, self.layout.slices()["t"].start] * 1e9).astype(np.int64)).tolist()
        messages = self._encoder.encode(self._numbers(x), ns, fields)
        return list(zip(ns, messages, points))


def _transform_fields(parent: str, child: str, translation, rotation_xyzw) -> list:
    """A foxglove.FrameTransform's fields after its timestamp, as encoder items (each number a
    constant float or a column of the steps' numbers, :func:`mcap_proto.vector`)."""
    return [length_delimited(2, parent.encode()), length_delimited(3, child.encode()), vector(4, translation),
            vector(5, rotation_xyzw)]


def _check_width(row: np.ndarray, layout: RecordLayout | None, t: float) -> None:
    """A row of the recorder's layout (started), or ValueError."""
    if layout is None:
        raise ValueError("log_row before start(layout): the recorder does not know the rows' layout yet")
    if row.shape != (layout.width,) or row.dtype != np.float64:
        raise ValueError(f"a step's row at t = {t:.3f} s is {row.dtype} of shape {row.shape}; the layout has "
                         f"{layout.width} float64 numbers (RecordLayout.pack)")


def _check_batch(steps: "StepBatch", layout: RecordLayout | None) -> None:
    """A batch of rows of the recorder's layout (started), or ValueError."""
    if layout is None:
        raise ValueError("log_steps before start(layout): the recorder does not know the rows' layout yet")
    if steps.rows.ndim != 2 or steps.rows.shape[1] != layout.width:
        raise ValueError(f"a batch of steps' rows has shape {steps.rows.shape}; the layout has {layout.width} "
                         f"numbers a row (RecordLayout.pack)")


def _predicted_copy(predicted) -> np.ndarray | None:
    """A step's predicted path, copied (the controller may reuse its array): rows of eta,
    (H, ``PREDICTED_ETA_WIDTH``) floats; None when there is none."""
    if predicted is None or not len(predicted):
        return None
    rows = np.array(predicted, dtype="<f8")
    if rows.ndim != 2 or rows.shape[1] != PREDICTED_ETA_WIDTH:
        raise ValueError(f"StepRecord.predicted_eta: expected rows of {PREDICTED_ETA_WIDTH} numbers (eta), "
                         f"found shape {rows.shape}")
    return rows


def _step_strings(predicted_eta, extra: dict | None) -> tuple:
    """A step's predicted path and extra as the recorders keep them, taken now (a controller may
    reuse its array and dict): (:func:`_predicted_copy`, the extra as JSON or b"" for none)."""
    return _predicted_copy(predicted_eta), _json(extra).encode() if extra else b""


def _predicted_field(rows: np.ndarray | None) -> bytes:
    """uwsim.ControllerInfo's predicted_eta (:func:`_predicted_copy`'s rows, flat), encoded; empty when none."""
    return b"" if rows is None else length_delimited(_PREDICTED, rows.tobytes())


def _json(msg) -> str:
    """A message as JSON, every non-finite number null (JSON has no NaN)."""
    try:
        return _JSON.encode(msg)
    except ValueError:
        return _JSON.encode(finite_or_null(msg))


def _floats(a) -> list:
    """A vector as a list of Python floats (empty for None)."""
    return [] if a is None else np.asarray(a, dtype=float).ravel().tolist()


def _foxglove_primitives(geoms: list) -> dict:
    """Foxglove cubes, spheres and cylinders for a list of Geom (full sizes)."""
    out = {"cubes": [], "spheres": [], "cylinders": []}
    for g in geoms:
        color = dict(zip("rgba", map(float, g.rgba)))
        pose = {"position": _vec(g.pos), "orientation": _quat_xyzw(g.R)}
        if g.kind == "box":
            out["cubes"].append({"pose": pose, "size": _vec(2 * np.asarray(g.size)), "color": color})
        elif g.kind == "sphere":
            d = 2 * g.size[0]
            out["spheres"].append({"pose": pose, "size": _vec([d, d, d]), "color": color})
        else:  # cylinder, or capsule drawn as its cylinder plus end spheres
            r, h = g.size[0], g.size[1]
            out["cylinders"].append({"pose": pose, "size": _vec([2 * r, 2 * r, 2 * h]),
                                     "bottom_scale": 1.0, "top_scale": 1.0, "color": color})
            if g.kind == "capsule":
                for sign in (-1.0, 1.0):
                    p = g.pos + sign * h * g.R[:, 2]
                    out["spheres"].append({"pose": {"position": _vec(p), "orientation": _quat_xyzw(g.R)},
                                           "size": _vec([2 * r] * 3), "color": color})
    return out


def finite_or_null(x):
    """A copy of a message with every non-finite number replaced by None."""
    if isinstance(x, dict):
        return {k: finite_or_null(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite_or_null(v) for v in x]
    if isinstance(x, np.ndarray):
        return finite_or_null(x.tolist())
    if isinstance(x, (float, np.floating)) and not math.isfinite(x):
        return None
    return x


def _json_default(x):
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


_JSON = json.JSONEncoder(allow_nan=False, default=_json_default)
"""The encoder of :func:`_json` (``json.dumps`` with these options builds one a call: a message a step)."""


# -------------------------------------------------------------------- Rerun
_WIDTH = {"translation": 3, "quaternion": 4, "positions": 3, "origins": 3, "vectors": 3, "strips": 3,
          "colors": 3, "radii": 1, "scalars": 1}
"""Numbers per element of each component field of :meth:`RerunRecorder.row` (a strip's element is a point)."""


class _Rows:
    """The rows of one entity not yet sent: sim and wall time stamps (ns), and per component field its
    numbers, flat, with how many elements each row has."""

    __slots__ = ("archetype", "fields", "t", "wall")

    def __init__(self, archetype):
        self.archetype, self.t, self.wall, self.fields = archetype, array("q"), array("q"), {}

    def columns(self) -> list:
        out = []
        for name, (values, lengths) in self.fields.items():
            data = np.frombuffer(values, dtype=float).reshape(-1, _WIDTH[name])
            if _WIDTH[name] == 1:
                data = data[:, 0]
            if name == "colors":
                data = data.astype(np.uint8)
            counts = np.frombuffer(lengths, dtype=np.int64)
            if name == "strips":  # one strip a row, its points
                data, counts = np.split(data, np.cumsum(counts)[:-1]), np.ones(len(counts), dtype=np.int64)
            out.extend(self.archetype.columns(**{name: data}).partition(counts))
        return out


def _column(rr, descriptor, batch_type, values: np.ndarray, per_row: int = 1):
    """One Rerun component column of a chunk: ``values`` (rows of ``per_row`` elements each, one
    after the other) as a ``batch_type`` batch (e.g. ``rr.components.Translation3DBatch``) under its
    archetype field's ``descriptor``. The same column as the archetype's ``columns()`` builds, in a
    third of the time (no archetype object, no per-field partition arrays)."""
    rows, left = divmod(len(values), per_row)
    if left:
        raise ValueError(f"{descriptor}: {len(values)} elements are not rows of {per_row}")
    batch = batch_type(np.ascontiguousarray(values, dtype=float))
    return rr.ComponentColumn(descriptor, batch, lengths=None if per_row == 1 else np.full(rows, per_row))


def quats_from_euler(euler: np.ndarray) -> np.ndarray:
    """(K, 4) quaternions x, y, z, w of (K, 3) ZYX Euler angles (phi, theta, psi), vectorized."""
    c, s = np.cos(0.5 * euler), np.sin(0.5 * euler)
    cr, cp, cy, sr, sp, sy = c[:, 0], c[:, 1], c[:, 2], s[:, 0], s[:, 1], s[:, 2]
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=1)


_DOWN = (0.0, 0.0, 1.0)
"""The NED z axis: a turn by psi about it is a heading (yaw) alone."""


def _quats_axis_angle(axis, angles: np.ndarray) -> np.ndarray:
    """(K, 4) quaternions x, y, z, w of rotations by ``angles`` (rad) about the unit vector ``axis``."""
    half = 0.5 * np.asarray(angles, dtype=float)
    return np.column_stack([np.outer(np.sin(half), np.asarray(axis, dtype=float)), np.cos(half)])


@dataclass(frozen=True)
class RecordLayout:
    """Where each quantity sits in a step's row of numbers, fixed for a run: the runner's, from the
    plant, given to each recorder's ``start``; else a recorder's from its first StepRecord (:meth:`of`)."""

    actuators: tuple  # actuator names
    n_fins: int
    n_thrust: int
    ships: tuple  # ship names, in the scene's order

    def __post_init__(self):  # tuples, whatever sequence was given: a layout is a cache key (_step_messages)
        object.__setattr__(self, "actuators", tuple(self.actuators))
        object.__setattr__(self, "ships", tuple(self.ships))

    @classmethod
    def of(cls, r: StepRecord, scene: SceneDescription) -> "RecordLayout":
        """The layout of a run whose first step is ``r``."""
        return cls(tuple(r.actuator_names), len(_or_empty(r.fin_angles)),
                   len(_or_empty(r.thrust)) if scene.thrusters else 0, tuple(name for name, _ in scene.ships))

    @property
    def n_act(self) -> int:
        return len(self.actuators)

    def _sizes(self) -> tuple:
        return (("t", 1), ("solve", 1), ("cost", 1), ("eta", 6), ("nu", 6), ("nu_r", 6), ("wrench", 6),
                ("current", 3), ("command", self.n_act), ("actual", self.n_act), ("fins", self.n_fins),
                ("thrust", self.n_thrust), ("ships", 4 * len(self.ships)))

    @functools.cached_property
    def width(self) -> int:
        return sum(n for _, n in self._sizes())

    @functools.cached_property
    def _slices(self) -> dict:
        out, i = {}, 0
        for name, n in self._sizes():
            out[name] = slice(i, i + n)
            i += n
        return out

    def slices(self) -> dict:
        """Name -> slice of a row: t, solve (time), cost, eta, nu, nu_r, wrench, current, command,
        actual, fins, thrust, ships (x, y, z, psi each)."""
        return self._slices

    def pack(self, t: float, solve_time: float, cost: float, eta, nu, nu_r, wrench_b, current_n, actuators,
             ships: dict, out: np.ndarray | None = None) -> np.ndarray:
        """A step's row of numbers (written into ``out``, a row of ``width`` floats, when given);
        ``actuators``: arrays of the commands, actual outputs, fin angles and thrusts (N), joined
        in that order (2 n_act + n_fins + n_thrust numbers); ``ships``: name -> (p_n, psi)."""
        parts = [(t, solve_time, cost), eta, nu, nu_r, wrench_b, current_n, *actuators]
        for name in self.ships:
            p_n, psi = ships[name]
            parts += [p_n, (psi,)]
        return np.concatenate(parts, dtype=float) if out is None else np.concatenate(parts, out=out)

    def row(self, r: StepRecord) -> np.ndarray:
        """A step's row of numbers (NaN for an actuator quantity the record does not have)."""
        actuators = []
        for name, values, n in (("actuator_command", r.actuator_command, self.n_act),
                                ("actuator_actual", r.actuator_actual, self.n_act),
                                ("fin_angles", r.fin_angles, self.n_fins), ("thrust", r.thrust, self.n_thrust)):
            values = np.full(n, np.nan) if values is None else np.asarray(values).ravel()
            if len(values) != n:
                raise ValueError(f"StepRecord.{name} has {len(values)} values at t = {r.t:.3f} s; "
                                 f"the run's first step had {n}")
            actuators.append(values)
        return self.pack(r.t, r.solve_time, r.cost, r.eta, r.nu, r.nu_r, r.wrench_b, r.current_n, actuators, r.ships)


@dataclass
class StepBatch:
    """Control steps for the recorders (``log_steps``): their rows (K, width) in the run's
    :class:`RecordLayout` and, per step, its wall clock (ns), controller status, predicted path
    (:func:`_predicted_copy`'s rows or None), extra (JSON, b"" for none) and navigation step (or None)."""

    rows: np.ndarray
    wall_ns: np.ndarray
    statuses: list
    predicted: list
    extras: list
    navigation: list
    complete: bool = False  # a whole block of the runner's (StepRows): the MCAP recorder writes it at once

    def predicts(self) -> bool:
        """Whether any step has a predicted path."""
        return any(predicted is not None for predicted in self.predicted)

    @classmethod
    def one(cls, layout: RecordLayout | None, t: float, row: np.ndarray, status: str = "ok", predicted_eta=None,
            extra: dict | None = None, navigation=None) -> "StepBatch":
        """One step (a recorder's ``log_row`` arguments)."""
        _check_width(row, layout, t)
        predicted, extra = _step_strings(predicted_eta, extra)
        return cls(row[None], np.array([time.time_ns()]), [status], [predicted], [extra], [navigation])


class StepRows:
    """A run's control steps gathered for its recorders: each step's row written in place into a
    block of ``capacity`` rows (:meth:`RecordLayout.pack`), with its wall clock and strings; the
    runner hands them over as one :class:`StepBatch` (:meth:`take`) when :meth:`add` says so, so
    that a step costs the recorders nothing until then."""

    def __init__(self, layout: RecordLayout, capacity: int, seconds: float):
        self.layout, self.seconds = layout, seconds
        self._block = np.empty((capacity, layout.width))
        self._wall = np.empty(capacity, dtype=np.int64)
        self._clear()

    def _clear(self) -> None:
        self.n = 0
        self._statuses, self._predicted, self._extras, self._navigation = [], [], [], []
        self._due_ns = time.time_ns() + round(1e9 * self.seconds)

    def add(self, t: float, info, eta, nu, nu_r, wrench_b, current_n, actuators, ships: dict, navigation) -> bool:
        """One step (``info``: its ControllerInfo; the rest as :meth:`RecordLayout.pack` takes
        them); True when the block is full or ``seconds`` of wall time have passed since the last
        :meth:`take`, time to take the steps."""
        n = self.n
        predicted, extra = _step_strings(info.predicted_eta, info.extra)
        self.layout.pack(t, info.solve_time, info.cost, eta, nu, nu_r, wrench_b, current_n, actuators, ships,
                         out=self._block[n])
        self._wall[n] = wall = time.time_ns()  # as Rerun's log() would stamp log_time
        self._statuses.append(info.status)  # (after all that can fail: a step that fails leaves nothing)
        self._predicted.append(predicted)
        self._extras.append(extra)
        self._navigation.append(navigation)
        self.n = n = n + 1
        return n == len(self._block) or wall >= self._due_ns

    def take(self) -> StepBatch:
        """The steps since the last take, ``complete`` (their rows a view of the block: read them
        before the next :meth:`add`)."""
        steps = StepBatch(self._block[:self.n], self._wall[:self.n], self._statuses, self._predicted, self._extras,
                          self._navigation, complete=True)
        self._clear()
        return steps


def default_blueprint(scene: SceneDescription):
    """The Rerun blueprint of a run: the 3D scene (whole, and through the chase camera
    ``CHASE_LENS``, which follows the vehicle) and one time-series view per unit: position (m), attitude (deg, wrapped), velocity (m/s), rates
    (deg/s), force (N), moment (N m), the actuators (commands and outputs; fins in deg) and the solve
    time (ms). The side panels start collapsed, the time panel as its one-line bar."""
    import rerun.blueprint as rrb

    history = rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                   end=rrb.TimeRangeBoundary.cursor_relative())
    # the trail shows all history up to the time cursor; everything else shows the latest
    trail = {"world/trail": rrb.archetypes.VisibleTimeRanges([history])}
    views = [rrb.TimeSeriesView(origin=origin, name=name) for origin, name in (
        ("plots/eta", "position (m, NED)"), ("plots/attitude_deg", "attitude (deg)"),
        ("plots/nu", "velocity (m/s, body)"), ("plots/rates_deg", "angular rates (deg/s)"),
        ("plots/wrench/force", "force (N, body)"), ("plots/wrench/moment", "moment (N m, body)"))]
    fins = [name for name, _, _, _ in scene.fins]
    thrusters = [name for name, _, _ in scene.thrusters]
    for group, names, title in (("thrusters", thrusters, "thrusters: command and output (N; rotor: rad/s)"),
                                ("fins", fins, "fins: command and output (deg)")):
        if names:
            views.append(rrb.TimeSeriesView(origin=f"plots/actuators/{group}", name=title))
    views.append(rrb.TimeSeriesView(origin="plots/controller", name="controller solve time (ms)"))
    everything_but_the_lens = ["+ $origin/**", f"- /{CHASE_LENS}"]
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(rrb.Spatial3DView(origin="world", name="3D (NED)", overrides=trail,
                                       contents=everything_but_the_lens),
                     rrb.Spatial3DView(origin="world", name="chase camera (follows the vehicle)", overrides=trail,
                                       eye_controls=rrb.archetypes.EyeControls3D(tracking_entity=CHASE_LENS))),
        rrb.Grid(*views), column_shares=[2, 3]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="sim_time"))


CHASE_CAMERA = "world/chase_camera"
"""Rerun entity on the vehicle's position, turned by its heading only (as the video's chase camera)."""
CHASE_LENS = f"{CHASE_CAMERA}/lens"
"""Its pinhole, behind and above the vehicle looking down at it; the follow view looks through it."""


def log_chase_lens(rec, distance_m: float) -> None:
    """The static pinhole ``CHASE_LENS``: ``distance_m`` from the vehicle, CHASE_ELEVATION_DEG above
    its heading line, looking at it (camera axes FRD, like the vehicle's)."""
    import rerun as rr

    from .render import CAMERA_FOVY_DEG, CHASE_ELEVATION_DEG

    el = math.radians(CHASE_ELEVATION_DEG)
    rec.log(CHASE_LENS, rr.Transform3D(translation=[-distance_m * math.cos(el), 0.0, -distance_m * math.sin(el)],
                                       rotation=rr.RotationAxisAngle(axis=[0.0, 1.0, 0.0], angle=-el)),
            rr.Pinhole(fov_y=math.radians(CAMERA_FOVY_DEG), aspect_ratio=16 / 9, camera_xyz=rr.ViewCoordinates.FRD,
                       image_plane_distance=0.5 * distance_m), static=True)


_STATE_PLOTS = (  # Rerun plot entity, its series' names (one a column), and its columns from the steps' rows x
    ("plots/eta", ("x", "y", "z"), lambda x, col: x[:, col["eta"]][:, :3]),  # m, NED
    ("plots/attitude_deg", ("phi", "theta", "psi"), lambda x, col: np.degrees(frames.wrap_angle(x[:, col["eta"]][:, 3:]))),
    ("plots/nu", ("u", "v", "w"), lambda x, col: x[:, col["nu"]][:, :3]),  # m/s, body
    ("plots/rates_deg", ("p", "q", "r"), lambda x, col: np.degrees(x[:, col["nu"]][:, 3:])),
    ("plots/wrench/force", ("X", "Y", "Z"), lambda x, col: x[:, col["wrench"]][:, :3]),  # N, body
    ("plots/wrench/moment", ("K", "M", "N"), lambda x, col: x[:, col["wrench"]][:, 3:]),  # N m, body
    ("plots/controller", ("solve_time_ms",), lambda x, col: 1e3 * x[:, col["solve"]]))


class RerunRecorder:
    """Streams control steps (batches through :meth:`log_steps`, rows through :meth:`log_row`, or
    StepRecords through :meth:`log`) into a Rerun .rrd file (NED view, ``sim_time`` and ``log_time`` timelines).

    Each control step is kept as one row of plain numbers (its layout, :class:`RecordLayout`, fixed at
    :meth:`start`) and the rows go out as whole columns, one chunk per entity, every
    ``flush_steps`` control steps or ``flush_seconds`` of wall time, whichever comes first, and at
    ``close``: quaternions, degrees and arrows are computed per column, so a step costs a few list
    operations. The reason for chunks this large: the file sink keeps an index entry (about 2 KiB)
    per chunk in memory until it writes the file's footer, so many small chunks made memory grow with
    the wall time a run took. Other callers (uwsim.navigation) add rows through :meth:`row`.
    """

    flush_steps = 2400  # rows per entity in a chunk: 2 min of sim time at 20 Hz control
    flush_seconds = 10.0  # and at least this often, however slow the run

    def __init__(self, path: Path, scene: SceneDescription, recording_id: str):
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.rec = rr.RecordingStream("uwsim", recording_id=recording_id)
        self.rec.save(str(path), default_blueprint=default_blueprint(scene))
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        self._log_geoms("world/vehicle/geoms", scene.vehicle_geoms)
        log_chase_lens(rec, scene.chase_distance_m)
        if len(scene.waypoints_n):
            rec.log("world/waypoints", rr.Points3D(scene.waypoints_n, radii=0.3, colors=[30, 200, 60]), static=True)
        if scene.obstacles:
            self._log_geoms("world/obstacles", scene.obstacles)
        for name, geom in scene.ships:
            self._log_geoms(f"world/ships/{name}/hull", [geom])
        for name, geom, _, _ in scene.fins:
            self._log_geoms(f"world/vehicle/fins/{name}", [geom])
        self._log_constant_parts(scene)
        self._scene = scene
        self._fin_names = {name for name, _, _, _ in scene.fins}
        self._layout: RecordLayout | None = None
        self._t, self._wall, self._values = array("q"), array("q"), array("d")
        self._predictions: list = []  # (t_ns, wall_ns, (H, 3) points)
        self._prediction_styled = False
        self._pending: dict[str, _Rows] = {}
        self._last_send = time.monotonic()
        self._closing: threading.Thread | None = None  # the file sink's finish (begin_close)
        self._send_error: BaseException | None = None  # the failure of begin_close's send

    def _log_constant_parts(self, scene: SceneDescription) -> None:
        """What the steps' entities hold the same at every step, once (static): colours, sizes and
        the thrusters' positions; the steps' columns carry the rest. (Not the fins' hinge points: a
        Transform3D resolves whole, so a turn logged without its translation would lose it.)"""
        rr, rec = self.rr, self.rec
        rec.log("world/trail", rr.Points3D.from_fields(radii=-2.0, colors=[255, 200, 0]), static=True)  # < 0: UI points
        rec.log("world/current", rr.Arrows3D.from_fields(colors=[60, 140, 255]), static=True)
        if scene.thrusters:
            rec.log("world/vehicle/thrust", rr.Arrows3D.from_fields(
                origins=[r_b for _, r_b, _ in scene.thrusters], colors=[255, 60, 60]), static=True)

    def _log_geoms(self, path: str, geoms: list):
        rr = self.rr
        for g in geoms:
            color = [int(255 * c) for c in g.rgba]
            q = frames.quat_from_rotation(g.R)
            quat = rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]])
            if g.kind == "box":
                arch = rr.Boxes3D(half_sizes=[g.size], centers=[g.pos], quaternions=[quat], colors=[color])
            elif g.kind == "sphere":
                arch = rr.Ellipsoids3D(half_sizes=[[g.size[0]] * 3], centers=[g.pos], colors=[color])
            elif g.kind == "cylinder":
                arch = rr.Cylinders3D(lengths=[2 * g.size[1]], radii=[g.size[0]], centers=[g.pos],
                                      quaternions=[quat], colors=[color])
            else:  # capsule: Rerun's capsule starts at its translation and extends along +z
                base = np.asarray(g.pos) - g.size[1] * g.R[:, 2]
                arch = rr.Capsules3D(lengths=[2 * g.size[1]], radii=[g.size[0]], translations=[base],
                                     quaternions=[quat], colors=[color])
            self.rec.log(f"{path}/{g.name}", arch, static=True)

    # --- one control step
    def start(self, layout: RecordLayout) -> None:
        """Fix the layout of the steps' rows (:meth:`log` does at the first step when not called)
        and name the plots' series."""
        self._layout = layout
        for path, names in self._plot_names().items():
            self.rec.log(path, self.rr.SeriesLines(names=list(names)), static=True)

    def log(self, r: StepRecord):
        """One control step (:meth:`log_row` of its row)."""
        if self._layout is None:
            self.start(RecordLayout.of(r, self._scene))
        self.log_row(r.t, self._layout.row(r), r.controller_status, r.predicted_eta, r.controller_extra, r.navigation)

    def log_row(self, t: float, row: np.ndarray, status: str = "ok", predicted_eta=None, extra: dict | None = None,
                navigation=None) -> None:
        """One control step: its numbers (``row``, :meth:`RecordLayout.pack` in the layout of
        :meth:`start`; ``status`` and ``extra`` are MCAP's only, the arguments of
        :meth:`McapRecorder.log_row`) (:meth:`log_steps` of one step)."""
        self.log_steps(StepBatch.one(self._layout, t, row, status, predicted_eta, extra, navigation))

    def log_steps(self, steps: "StepBatch") -> None:
        """Keep the steps' numbers, predicted paths and navigation rows; their columns go out every
        ``flush_steps`` steps (a batch is split there, so every chunk but the last holds exactly
        that many) or ``flush_seconds`` of wall time, and at close."""
        _check_batch(steps, self._layout)
        start = 0
        while start < len(steps.rows):
            end = min(len(steps.rows), start + self.flush_steps - len(self._t))
            self._keep(steps, start, end)
            start = end
            if len(self._t) >= self.flush_steps or time.monotonic() - self._last_send >= self.flush_seconds:
                self._send()

    def _keep(self, steps: "StepBatch", start: int, end: int) -> None:
        """Steps [start, end) of ``steps``, until the next :meth:`_send`."""
        t = np.round(steps.rows[start:end, 0] * 1e9).astype(np.int64)  # as set_time(duration=t) stamps them
        wall = steps.wall_ns[start:end]
        self._t.frombytes(t.tobytes())
        self._wall.frombytes(wall.tobytes())
        self._values.frombytes(steps.rows[start:end].tobytes())
        for k, predicted in enumerate(steps.predicted[start:end]):
            if predicted is not None:
                self._predictions.append((int(t[k]), int(wall[k]), predicted[:, :3]))
        for k, navigation in enumerate(steps.navigation[start:end]):
            if navigation is not None:
                from .navigation_records import log_rerun

                log_rerun(self.row, self.rr, int(t[k]), int(wall[k]), navigation)

    def row(self, path: str, archetype, t_ns: int, wall_ns: int, **fields):
        """One row of ``archetype`` at ``path``; each field is its batch's numbers, flat."""
        batches = {name: array("d", numbers) for name, numbers in fields.items()}  # a bad number raises here
        rows = self._pending.get(path)
        if rows is None:
            rows = self._pending[path] = _Rows(archetype)
        rows.t.append(t_ns)
        rows.wall.append(wall_ns)
        for name, batch in batches.items():
            if name not in rows.fields:
                rows.fields[name] = (array("d"), array("q"))
            values, lengths = rows.fields[name]
            values.extend(batch)
            lengths.append(len(batch) // _WIDTH[name])

    # --- columns
    def _indexes(self, t, wall) -> list:
        rr = self.rr
        return [rr.TimeColumn("sim_time", duration=np.asarray(t, dtype=np.int64).view("timedelta64[ns]")),
                rr.TimeColumn("log_time", timestamp=np.asarray(wall, dtype=np.int64).view("datetime64[ns]"))]

    def _send(self):
        """Every entity's waiting rows as one chunk each."""
        self._last_send = time.monotonic()
        if len(self._t):
            self._send_steps(np.frombuffer(self._t, dtype=np.int64), np.frombuffer(self._wall, dtype=np.int64),
                             np.frombuffer(self._values, dtype=float).reshape(len(self._t), self._layout.width))
            self._t, self._wall, self._values = array("q"), array("q"), array("d")
        if self._predictions:
            if not self._prediction_styled:  # (the entity only for a controller that predicts)
                self.rec.log("world/prediction", self.rr.LineStrips3D.from_fields(colors=[255, 80, 200]), static=True)
                self._prediction_styled = True
            t, wall, strips = zip(*self._predictions)
            self.rec.send_columns("world/prediction", indexes=self._indexes(t, wall),
                                  columns=self.rr.LineStrips3D.columns(strips=list(strips)))
            self._predictions = []
        pending, self._pending = self._pending, {}
        for path, rows in pending.items():
            self.rec.send_columns(path, indexes=self._indexes(rows.t, rows.wall), columns=rows.columns())

    def _send_steps(self, t: np.ndarray, wall: np.ndarray, x: np.ndarray) -> None:
        """The steps' columns: the vehicle, its trail, the current, fins, thrust arrows, ships, plots."""
        rr, send, sc, lay = self.rr, self.rec.send_columns, self._scene, self._layout
        idx, k, col = self._indexes(t, wall), len(t), self._layout.slices()
        c, T, A = rr.components, rr.Transform3D, rr.Arrows3D
        eta = x[:, col["eta"]]
        p = np.ascontiguousarray(eta[:, :3])

        def transform(translation, quaternion) -> list:
            return [_column(rr, T.descriptor_translation(), c.Translation3DBatch, translation),
                    _column(rr, T.descriptor_quaternion(), c.RotationQuatBatch, quaternion)]

        send("world/vehicle", indexes=idx, columns=transform(p, quats_from_euler(eta[:, 3:])))
        send(CHASE_CAMERA, indexes=idx, columns=transform(p, _quats_axis_angle(_DOWN, eta[:, 5])))
        send("world/trail", indexes=idx, columns=[_column(rr, rr.Points3D.descriptor_positions(), c.Position3DBatch, p)])
        send("world/current", indexes=idx, columns=[  # (colours and sizes static)
            _column(rr, A.descriptor_origins(), c.Position3DBatch, p),
            _column(rr, A.descriptor_vectors(), c.Vector3DBatch, 5.0 * x[:, col["current"]])])
        fins = x[:, col["fins"]]
        for i, (name, _, pivot, axis) in enumerate(sc.fins[:lay.n_fins]):  # turned about their hinge points
            send(f"world/vehicle/fins/{name}", indexes=idx, columns=transform(
                np.tile(np.asarray(pivot, dtype=float), (k, 1)), _quats_axis_angle(axis, fins[:, i])))
        if lay.n_thrust:  # from the thrusters' static positions
            axes = np.asarray([e_b for _, _, e_b in sc.thrusters], dtype=float)
            jets = -0.01 * x[:, col["thrust"], None] * axes[None]  # a jet of 1 cm per newton
            send("world/vehicle/thrust", indexes=idx, columns=[
                _column(rr, A.descriptor_vectors(), c.Vector3DBatch, jets.reshape(-1, 3), per_row=lay.n_thrust)])
        ships = x[:, col["ships"]].reshape(k, -1, 4)
        for i, name in enumerate(lay.ships):
            send(f"world/ships/{name}", indexes=idx, columns=transform(
                np.ascontiguousarray(ships[:, i, :3]), _quats_axis_angle(_DOWN, ships[:, i, 3])))
        self._send_plots(idx, x, col)

    def _send_plots(self, idx: list, x: np.ndarray, col: dict) -> None:
        """Time series, one unit per group: m, deg, m/s, deg/s, N, N m, actuators (fins in deg), ms."""
        series = {path: values(x, col) for path, _, values in _STATE_PLOTS}
        for group, columns, in_degrees in self._actuator_groups():
            for kind in ("command", "actual"):
                values = x[:, col[kind]][:, columns]
                series[f"plots/actuators/{group}/{kind}"] = np.degrees(values) if in_degrees else values
        rr, scalars = self.rr, self.rr.Scalars.descriptor_scalars()
        for path, values in series.items():  # one entity a group, one series a column (named by _plot_names)
            self.rec.send_columns(path, indexes=idx, columns=[
                _column(rr, scalars, rr.components.ScalarBatch, values.ravel(), per_row=values.shape[1])])

    def _plot_names(self) -> dict:
        """Each plot entity's series names (logged once, static)."""
        names = {path: labels for path, labels, _ in _STATE_PLOTS}
        actuators = self._layout.actuators
        for group, columns, _ in self._actuator_groups():
            for kind in ("command", "actual"):
                names[f"plots/actuators/{group}/{kind}"] = tuple(f"{actuators[j]} ({kind})" for j in columns)
        return names

    def _actuator_groups(self) -> list:
        """(group, its columns among the actuators, in degrees?): thrusters, fins (deg) and any
        other inputs (e.g. the point mass's velocities), the non-empty ones."""
        actuators, thrusters = self._layout.actuators, {name for name, _, _ in self._scene.thrusters}
        groups = [("thrusters", [j for j, n in enumerate(actuators) if n in thrusters], False),
                  ("fins", [j for j, n in enumerate(actuators) if n in self._fin_names], True),
                  ("inputs", [j for j, n in enumerate(actuators) if n not in thrusters | self._fin_names], False)]
        return [g for g in groups if g[1]]

    def close(self):
        """Send the rows still waiting and close the file (:meth:`begin_close`, then :meth:`end_close`)."""
        try:
            self.begin_close()
        except BaseException:  # the file sink still finishes before this returns
            self._closing.join()
            raise
        self.end_close()

    def begin_close(self) -> None:
        """Send the rows still waiting; the file sink then writes them and the file's end on a
        thread of its own (its wait releases the GIL), while the caller closes other records.
        Once: a later call does nothing but raise the send's failure again, if it failed (the
        runner begins at the run's last steps, see ``runner._log_steps``, and again when it closes
        every record, which reports the failure)."""
        if self._closing is not None:
            if self._send_error is not None:
                raise self._send_error
            return
        self._closing_error: BaseException | None = None
        try:
            self._send()
        except BaseException as exc:  # raised again by a later call
            self._send_error = exc
            raise
        finally:
            self._closing = threading.Thread(target=self._finish_file, name="rerun close", daemon=True)
            self._closing.start()

    def _finish_file(self) -> None:
        try:
            self.rec.flush()
            self.rec.disconnect()
        except BaseException as exc:  # raised again by end_close, in the caller's thread
            self._closing_error = exc

    def end_close(self) -> None:
        """Wait until the file is complete (:meth:`begin_close`); the file sink's error, if any."""
        self._closing.join()
        if self._closing_error is not None:
            raise self._closing_error


REFERENCE_PATH_SCHEMA = {
    "title": "uwsim.ReferencePath", "type": "object", "description":
    "a path planned before the run, written once: t (s from the start) and eta = [x, y, z (m, NED), "
    "phi, theta, psi (rad)] at each t",
    "properties": {"timestamp": _TIME, "t": _NUM_ARRAY, "eta": {"type": "array", "items": _NUM_ARRAY}}}


def log_reference_path(recorder, t: np.ndarray, eta: np.ndarray, color=(0.2, 0.75, 1.0)) -> None:
    """A planned path (e.g. seed 002's plans), once at the start, so a viewer shows plan against run.

    MCAP: ``/plan`` (uwsim.ReferencePath: every t and eta) and ``/plan/scene`` (a Foxglove line strip
    in ``ned``). Rerun: the static line strip ``world/plan`` and ``plots/eta/plan/<x..psi>`` on the
    ``sim_time`` timeline, beside the executed ``plots/eta`` (x, y, z) in the position view."""
    t, eta = np.asarray(t, dtype=float), np.asarray(eta, dtype=float)
    if isinstance(recorder, McapRecorder):
        recorder.add_topic("/plan", "uwsim.ReferencePath", REFERENCE_PATH_SCHEMA)
        recorder.add_topic("/plan/scene", "foxglove.SceneUpdate", FOXGLOVE_SCHEMAS["foxglove.SceneUpdate"])
        recorder._write("/plan", 0.0, {"timestamp": _stamp(0.0), "t": t.tolist(), "eta": eta.tolist()})
        line = {"type": 0, "pose": {"position": _vec([0, 0, 0]), "orientation": _quat_xyzw(np.eye(3))},
                "thickness": 0.03, "scale_invariant": False, "points": [_vec(p) for p in eta[:, :3]],
                "color": dict(zip("rgba", (*color, 1.0))), "colors": [], "indices": []}
        recorder._write("/plan/scene", 0.0, {"deletions": [], "entities": [{
            "timestamp": _stamp(0.0), "frame_id": "ned", "id": "plan", "lifetime": _stamp(0), "frame_locked": False,
            "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [line],
            "triangles": [], "texts": [], "models": []}]})
    elif isinstance(recorder, RerunRecorder):
        rr = recorder.rr
        recorder.rec.log("world/plan", rr.LineStrips3D([eta[:, :3]], colors=[[int(255 * c) for c in color]],
                                                       radii=0.02), static=True)
        sim_time = rr.TimeColumn("sim_time", duration=np.round(t * 1e9).astype("timedelta64[ns]"))
        for i, name in enumerate(("x", "y", "z", "phi", "theta", "psi")):
            recorder.rec.send_columns(f"plots/eta/plan/{name}", indexes=[sim_time],
                                      columns=rr.Scalars.columns(scalars=eta[:, i]))
