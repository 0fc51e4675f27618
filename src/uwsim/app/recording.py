"""Run records: an MCAP log Foxglove opens as it is, and a Rerun recording.

Both are written as the run goes (nothing is held back in memory beyond a chunk's worth:
MCAP's 1 MiB chunk, Rerun's rows of the last ``RerunRecorder.flush_steps`` control steps or
``flush_seconds`` of wall time) and both take the same :class:`StepRecord` at every control
step, stamped in sim time.

MCAP: JSON messages with JSON schemas. Foxglove's well-known schemas
(``foxglove.FrameTransform``, ``foxglove.PoseInFrame``, ``foxglove.SceneUpdate``)
carry the transform tree ``world`` (z up) -> ``ned`` -> ``base_link`` (FRD) and
``ned`` -> each ship, and the 3D scene; ``uwsim.*`` topics carry the full state,
actuators, wrench, current and controller info.

Rerun: NED view coordinates, a ``sim_time`` timeline, the vehicle's geoms
under ``world/vehicle``, its trail, waypoints, obstacles and ships, the current
arrow, the predicted trajectory and time series under ``plots/``.
"""

from __future__ import annotations

import json
import math
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..dynamics import frames
from ..plant.geoms import Geom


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


def _axis_angle(axis, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` (rad) about the unit vector ``axis`` (Rodrigues)."""
    K = frames.skew(np.asarray(axis, dtype=float))
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def _list(a):
    return None if a is None else np.asarray(a, dtype=float).tolist()


# --------------------------------------------------------------------- MCAP
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}
_PRIM = {"type": "object", "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR}}

FOXGLOVE_SCHEMAS = {
    "foxglove.FrameTransform": {
        "title": "foxglove.FrameTransform", "type": "object",
        "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                       "child_frame_id": {"type": "string"}, "translation": _VEC3, "rotation": _QUAT},
    },
    "foxglove.PoseInFrame": {
        "title": "foxglove.PoseInFrame", "type": "object",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
    },
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate", "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {"type": "object"}},
            "entities": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
                "lifetime": _TIME, "frame_locked": {"type": "boolean"},
                "metadata": {"type": "array", "items": {"type": "object"}},
                "arrows": {"type": "array", "items": {"type": "object"}},
                "cubes": {"type": "array", "items": _PRIM},
                "spheres": {"type": "array", "items": _PRIM},
                "cylinders": {"type": "array", "items": _PRIM},
                "lines": {"type": "array", "items": {"type": "object"}},
                "triangles": {"type": "array", "items": {"type": "object"}},
                "texts": {"type": "array", "items": {"type": "object"}},
                "models": {"type": "array", "items": {"type": "object"}},
            }}},
        },
    },
}

_NUM_ARRAY = {"type": "array", "items": {"type": "number"}}
UWSIM_SCHEMAS = {
    "uwsim.State": {"title": "uwsim.State", "type": "object", "description":
                    "eta = [x, y, z (m, NED), phi, theta, psi (rad)]; nu, nu_r = [u, v, w (m/s), p, q, r (rad/s)], "
                    "body FRD; nu_r relative to the water",
                    "properties": {"timestamp": _TIME, "t": {"type": "number"}, "eta": _NUM_ARRAY,
                                   "nu": _NUM_ARRAY, "nu_r": _NUM_ARRAY}},
    "uwsim.Actuators": {"title": "uwsim.Actuators", "type": "object", "description":
                        "actuator commands and actual values, in the order of 'names' (N or rad)",
                        "properties": {"timestamp": _TIME, "names": {"type": "array", "items": {"type": "string"}},
                                       "command": _NUM_ARRAY, "actual": _NUM_ARRAY}},
    "uwsim.Wrench": {"title": "uwsim.Wrench", "type": "object", "description":
                     "applied body wrench [X, Y, Z (N), K, M, N (N m)], FRD, about the body origin",
                     "properties": {"timestamp": _TIME, "wrench": _NUM_ARRAY}},
    "uwsim.Current": {"title": "uwsim.Current", "type": "object", "description":
                      "water velocity at the vehicle (m/s, NED)",
                      "properties": {"timestamp": _TIME, "velocity_ned": _NUM_ARRAY}},
    "uwsim.ControllerInfo": {"title": "uwsim.ControllerInfo", "type": "object", "description":
                             "status, solve time (s), cost, predicted poses (rows of eta), and extra "
                             "details (e.g. allocation_unmet: wrench components the allocator could not meet)",
                             "properties": {"timestamp": _TIME, "status": {"type": "string"},
                                            "solve_time": {"type": "number"}, "cost": {"type": ["number", "null"]},
                                            "predicted_eta": {"type": ["array", "null"]},
                                            "extra": {"type": "object"}}},
}

TOPICS = {
    "/tf": "foxglove.FrameTransform",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/scene": "foxglove.SceneUpdate",
    "/uwsim/state": "uwsim.State",
    "/uwsim/actuators": "uwsim.Actuators",
    "/uwsim/wrench": "uwsim.Wrench",
    "/uwsim/current": "uwsim.Current",
    "/uwsim/controller": "uwsim.ControllerInfo",
}
"""MCAP topic -> schema name."""


def _foxglove_primitives(geoms: list, t: float) -> dict:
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


class McapRecorder:
    """Streams StepRecords into an MCAP file (JSON encoding, chunked).

    Chunks of ``chunk_size`` bytes (before compression) reach the file as each fills: a run killed
    outright keeps every complete chunk (``uwsim repair`` indexes them) and loses at most the last.
    """

    chunk_size = 64 * 1024  # about 4 s of sim of the LAUV scenario (mcap's default 1 MiB: about 60 s)

    def __init__(self, path: Path, scene: SceneDescription):
        from mcap.writer import Writer

        self._file = open(path, "wb")
        self._writer = Writer(self._file, chunk_size=self.chunk_size)
        self._writer.start(profile="", library="uwsim")
        schema_ids = {}
        for name, schema in (FOXGLOVE_SCHEMAS | UWSIM_SCHEMAS).items():
            schema_ids[name] = self._writer.register_schema(name=name, encoding="jsonschema",
                                                            data=json.dumps(schema).encode())
        self._channels = {topic: self._writer.register_channel(topic=topic, message_encoding="json",
                                                               schema_id=schema_ids[name])
                          for topic, name in TOPICS.items()}
        self.counts = {topic: 0 for topic in TOPICS}
        self._scene = scene
        self._scene_written = False

    def _write(self, topic: str, t: float, msg: dict):
        ns = int(round(t * 1e9))
        try:
            data = json.dumps(msg, allow_nan=False, default=_json_default)
        except ValueError:  # NaN or infinity somewhere: JSON has no such numbers, write null
            data = json.dumps(finite_or_null(msg), allow_nan=False, default=_json_default)
        self._writer.add_message(self._channels[topic], log_time=ns, publish_time=ns, data=data.encode())
        self.counts[topic] += 1

    def _write_scene(self, t: float):
        ts = _stamp(t)
        sc = self._scene
        self._write("/tf", t, {"timestamp": ts, "parent_frame_id": "world", "child_frame_id": "ned",
                               "translation": _vec([0, 0, 0]), "rotation": {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}})
        entities = [{"timestamp": ts, "frame_id": "base_link", "id": "vehicle", "lifetime": _stamp(0),
                     "frame_locked": True, "metadata": [], "arrows": [], "lines": [], "triangles": [],
                     "texts": [], "models": [], **_foxglove_primitives(sc.vehicle_geoms, t)}]
        world_geoms = list(sc.obstacles) + [
            Geom(f"waypoint_{i}", "sphere", (0.3,), np.asarray(p), np.eye(3), (0.1, 0.8, 0.2, 1.0))
            for i, p in enumerate(sc.waypoints_n)]
        entities.append({"timestamp": ts, "frame_id": "ned", "id": "world", "lifetime": _stamp(0),
                         "frame_locked": False, "metadata": [], "arrows": [], "lines": [], "triangles": [],
                         "texts": [], "models": [], **_foxglove_primitives(world_geoms, t)})
        for name, geom, _, _ in sc.fins:
            entities.append({"timestamp": ts, "frame_id": name, "id": name, "lifetime": _stamp(0),
                             "frame_locked": True, "metadata": [], "arrows": [], "lines": [], "triangles": [],
                             "texts": [], "models": [], **_foxglove_primitives([geom], t)})
        for name, geom in sc.ships:
            entities.append({"timestamp": ts, "frame_id": name, "id": name, "lifetime": _stamp(0),
                             "frame_locked": True, "metadata": [], "arrows": [], "lines": [], "triangles": [],
                             "texts": [], "models": [], **_foxglove_primitives([geom], t)})
        self._write("/scene", t, {"deletions": [], "entities": entities})

    def log(self, r: StepRecord):
        if not self._scene_written:
            self._write_scene(r.t)
            self._scene_written = True
        ts = _stamp(r.t)
        R_nb = frames.rotation_from_euler(*r.eta[3:])
        self._write("/tf", r.t, {"timestamp": ts, "parent_frame_id": "ned", "child_frame_id": "base_link",
                                 "translation": _vec(r.eta[:3]), "rotation": _quat_xyzw(R_nb)})
        for (name, _, pivot, axis), delta in zip(self._scene.fins, _or_empty(r.fin_angles)):
            self._write("/tf", r.t, {"timestamp": ts, "parent_frame_id": "base_link", "child_frame_id": name,
                                     "translation": _vec(pivot), "rotation": _quat_xyzw(_axis_angle(axis, delta))})
        for name, (p_n, psi) in r.ships.items():
            self._write("/tf", r.t, {"timestamp": ts, "parent_frame_id": "ned", "child_frame_id": name,
                                     "translation": _vec(p_n),
                                     "rotation": _quat_xyzw(frames.rotation_from_euler(0, 0, psi))})
        self._write("/vehicle/pose", r.t, {"timestamp": ts, "frame_id": "ned", "pose": {
            "position": _vec(r.eta[:3]), "orientation": _quat_xyzw(R_nb)}})
        self._write("/uwsim/state", r.t, {"timestamp": ts, "t": r.t, "eta": _list(r.eta), "nu": _list(r.nu),
                                          "nu_r": _list(r.nu_r)})
        self._write("/uwsim/actuators", r.t, {"timestamp": ts, "names": list(r.actuator_names),
                                              "command": _list(r.actuator_command) or [],
                                              "actual": _list(r.actuator_actual) or []})
        self._write("/uwsim/wrench", r.t, {"timestamp": ts, "wrench": _list(r.wrench_b)})
        self._write("/uwsim/current", r.t, {"timestamp": ts, "velocity_ned": _list(r.current_n)})
        self._write("/uwsim/controller", r.t, {
            "timestamp": ts, "status": r.controller_status, "solve_time": r.solve_time,
            "cost": None if not math.isfinite(r.cost) else r.cost,
            "predicted_eta": _list(r.predicted_eta), "extra": r.controller_extra})
        if r.navigation is not None:
            from ..navigation.records import log_mcap

            log_mcap(self, r.t, r.navigation)

    def add_topic(self, topic: str, schema_name: str, schema: dict) -> None:
        """Register one more topic and its JSON schema (uwsim.navigation's sensors)."""
        if topic in self._channels:
            return
        schema_id = self._writer.register_schema(name=schema_name, encoding="jsonschema",
                                                 data=json.dumps(schema).encode())
        self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="json",
                                                              schema_id=schema_id)
        self.counts[topic] = 0

    def close(self):
        self._writer.finish()
        self._file.close()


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


# -------------------------------------------------------------------- Rerun
_WIDTH = {"translation": 3, "quaternion": 4, "positions": 3, "origins": 3, "vectors": 3, "strips": 3,
          "colors": 3, "radii": 1, "scalars": 1}
"""Numbers per element of each component field the recorder sends (a strip's element is a point)."""


class _Rows:
    """The rows of one entity not yet sent: sim and wall time stamps (ns), and per component field its
    numbers, flat, with how many elements each row has (about 2 KB a control step in all)."""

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


class RerunRecorder:
    """Streams StepRecords into a Rerun .rrd file (NED view, sim_time timeline).

    The time-varying rows wait here as plain numbers (about 2 KB a control step) and go out as
    columns, one chunk per entity, every ``flush_steps`` control steps or ``flush_seconds`` of wall
    time, whichever comes first, and at ``close``. Each row carries the same components and the same
    ``sim_time`` and ``log_time`` stamps as a ``log`` call would give it; only the chunking differs.
    The reason: the file sink keeps an index entry (about 2 KiB) per chunk in memory until it
    writes the file's footer at the end, and logging row by row lets Rerun's batcher cut a chunk
    per entity every 200 ms of wall time (about 40 entities here), so memory grew with the wall
    time a run took: 1-3 MiB per simulated minute at 10-20x real time. Holding longer in Rerun's
    batcher instead costs about 3 KiB per pending row.
    """

    flush_steps = 1200  # rows per entity in a chunk: 2 min of sim time at 10 Hz control
    flush_seconds = 10.0  # and at least this often, however slow the run

    def __init__(self, path: Path, scene: SceneDescription, recording_id: str):
        import rerun as rr
        import rerun.blueprint as rrb

        self.rr = rr
        self.rec = rr.RecordingStream("uwsim", recording_id=recording_id)
        history = rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                       end=rrb.TimeRangeBoundary.cursor_relative())
        # the trail shows all history up to the time cursor; everything else shows the latest
        blueprint = rrb.Blueprint(rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="3D (NED)",
                              overrides={"world/trail": rrb.archetypes.VisibleTimeRanges([history])}),
            rrb.Vertical(rrb.TimeSeriesView(origin="plots/eta", name="pose"),
                         rrb.TimeSeriesView(origin="plots/nu", name="velocity"),
                         rrb.TimeSeriesView(origin="plots/controller", name="controller"))))
        self.rec.save(str(path), default_blueprint=blueprint)
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        self._log_geoms("world/vehicle/geoms", scene.vehicle_geoms)
        if len(scene.waypoints_n):
            rec.log("world/waypoints", rr.Points3D(scene.waypoints_n, radii=0.3, colors=[30, 200, 60]), static=True)
        if scene.obstacles:
            self._log_geoms("world/obstacles", scene.obstacles)
        for name, geom in scene.ships:
            self._log_geoms(f"world/ships/{name}/hull", [geom])
        for name, geom, _, _ in scene.fins:
            self._log_geoms(f"world/vehicle/fins/{name}", [geom])
        self._scene = scene
        self._pending: dict[str, _Rows] = {}
        self._steps = 0
        self._last_send = time.monotonic()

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

    def _row(self, path: str, archetype, t_ns: int, wall_ns: int, **fields):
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

    def _send(self):
        """Every entity's waiting rows as one chunk each."""
        rr, pending = self.rr, self._pending
        self._pending, self._steps, self._last_send = {}, 0, time.monotonic()
        for path, rows in pending.items():
            if len(rows.t):
                self.rec.send_columns(path, indexes=[
                    rr.TimeColumn("sim_time", duration=np.frombuffer(rows.t, dtype="timedelta64[ns]")),
                    rr.TimeColumn("log_time", timestamp=np.frombuffer(rows.wall, dtype="datetime64[ns]"))],
                    columns=rows.columns())

    def log(self, r: StepRecord):
        rr, row = self.rr, self._row
        t, wall = round(1e9 * float(r.t)), time.time_ns()  # as set_time(duration=t) and log() stamp them
        p = np.asarray(r.eta[:3], dtype=float).tolist()
        w, x, y, z = frames.quat_from_rotation(frames.rotation_from_euler(*r.eta[3:]))
        row("world/vehicle", rr.Transform3D, t, wall, translation=p, quaternion=(x, y, z, w))
        row("world/trail", rr.Points3D, t, wall, positions=p, radii=(0.05,), colors=(255, 200, 0))
        row("world/current", rr.Arrows3D, t, wall, origins=p,
            vectors=(5.0 * np.asarray(r.current_n, dtype=float)).tolist(), colors=(60, 140, 255))
        for (name, _, pivot, axis), delta in zip(self._scene.fins, _or_empty(r.fin_angles)):
            w, x, y, z = frames.quat_from_rotation(_axis_angle(axis, float(delta)))
            row(f"world/vehicle/fins/{name}", rr.Transform3D, t, wall,
                translation=np.asarray(pivot, dtype=float).tolist(), quaternion=(x, y, z, w))
        if self._scene.thrusters and r.thrust is not None:
            origins = np.asarray([p_b for _, p_b, _ in self._scene.thrusters], dtype=float).ravel().tolist()
            vectors = [c for (_, _, e), f in zip(self._scene.thrusters, r.thrust)
                       for c in (-0.01 * f * np.asarray(e, dtype=float)).tolist()]  # jet: 1 cm/N
            row("world/vehicle/thrust", rr.Arrows3D, t, wall, origins=origins, vectors=vectors, colors=(255, 60, 60))
        for name, (p_n, psi) in r.ships.items():
            w, x, y, z = frames.quat_from_rotation(frames.rotation_from_euler(0, 0, psi))
            row(f"world/ships/{name}", rr.Transform3D, t, wall, translation=np.asarray(p_n, dtype=float).tolist(),
                quaternion=(x, y, z, w))
        if r.predicted_eta is not None and len(r.predicted_eta):
            row("world/prediction", rr.LineStrips3D, t, wall,
                strips=np.asarray(r.predicted_eta, dtype=float)[:, :3].ravel().tolist(), colors=(255, 80, 200))
        for group, names, values in (("eta", ("x", "y", "z", "phi", "theta", "psi"), r.eta),
                                     ("nu", ("u", "v", "w", "p", "q", "r"), r.nu),
                                     ("wrench", ("X", "Y", "Z", "K", "M", "N"), r.wrench_b)):
            for name, v in zip(names, values):
                row(f"plots/{group}/{name}", rr.Scalars, t, wall, scalars=(float(v),))
        if r.actuator_command is not None:
            for name, c in zip(r.actuator_names, r.actuator_command):
                row(f"plots/actuators/command/{name}", rr.Scalars, t, wall, scalars=(float(c),))
        if r.actuator_actual is not None:
            for name, a in zip(r.actuator_names, r.actuator_actual):
                row(f"plots/actuators/actual/{name}", rr.Scalars, t, wall, scalars=(float(a),))
        row("plots/controller/solve_time_ms", rr.Scalars, t, wall, scalars=(1e3 * r.solve_time,))
        if r.navigation is not None:
            from ..navigation.records import log_rerun

            log_rerun(row, rr, t, wall, r.navigation)
        self._steps += 1
        if self._steps >= self.flush_steps or time.monotonic() - self._last_send >= self.flush_seconds:
            self._send()

    def close(self):
        try:
            self._send()
        finally:
            self.rec.flush()
            self.rec.disconnect()


REFERENCE_PATH_SCHEMA = {
    "title": "uwsim.ReferencePath", "type": "object", "description":
    "a path planned before the run, written once: t (s from the start) and eta = [x, y, z (m, NED), "
    "phi, theta, psi (rad)] at each t",
    "properties": {"timestamp": _TIME, "t": _NUM_ARRAY, "eta": {"type": "array", "items": _NUM_ARRAY}}}


def log_reference_path(recorder, t: np.ndarray, eta: np.ndarray, color=(0.2, 0.75, 1.0)) -> None:
    """A planned path (e.g. seed 002's plans), once at the start, so a viewer shows plan against run.

    MCAP: ``/plan`` (uwsim.ReferencePath: every t and eta) and ``/plan/scene`` (a Foxglove line strip
    in ``ned``). Rerun: the static line strip ``world/plan`` and ``plots/eta/plan/<x..psi>`` on the
    ``sim_time`` timeline, beside the executed ``plots/eta/<x..psi>`` in the pose view."""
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
