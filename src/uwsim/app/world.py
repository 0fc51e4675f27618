"""The World: the vehicle's scene composed with obstacles and ships (dm_control.mjcf).

Ships are mocap bodies: driven kinematically along their path, visible, and
colliding with the vehicle. Their motion is a pure function of time
(:meth:`Ship.pose_at`), so controllers can predict it.

A composed scene's MJCF text is cached by a hash of what it is made of (:func:`scene_key`), in
memory and in ``<uwsim cache>/scenes``, so a run whose scene was composed before (in this process
or an earlier one) neither imports dm_control nor parses the vehicle's files again.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..ccompile import cache_dir
from .runfolder import write_text_atomic
from ..dynamics import frames
from ..catalog import vehicle_dir
from .scenario import Obstacle, Scenario

# uwsim composes scenes with dm_control but never renders through it: without this its
# import probes GLFW and warns on every headless machine. An explicit MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "disable")

FREEBOARD_M = 1.0
"""Height of a ship's hull box above the water line (m)."""


@dataclass(frozen=True)
class Ship:
    """A surface ship moving at constant speed along a polyline of NED [north, east] points.

    ``loop``: the ship goes round its lane for ever; a lane whose last point is not its first is
    closed by a straight leg back to the start (a two-point lane is sailed there and back), so the
    ship never jumps. Without ``loop`` it stops at the lane's end and stays there.
    """

    name: str
    path_ne: np.ndarray  # (K, 2)
    speed: float
    loop: bool
    length: float
    beam: float
    draft: float

    @functools.cached_property
    def lane_ne(self) -> np.ndarray:
        """The polyline sailed (K, 2): the path, closed back to its start when it loops."""
        path = np.asarray(self.path_ne, float)
        if self.loop and not np.array_equal(path[0], path[-1]):
            return np.vstack([path, path[:1]])
        return path

    @functools.cached_property
    def _arc(self):
        """(segments, their lengths, cumulative lengths) of the lane: computed once (pose_at runs
        N + 2 times a control step for the NMPC's ship predictions)."""
        seg = np.diff(self.lane_ne, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        return seg, lengths, np.cumsum(lengths)

    def pose_at(self, t: float) -> tuple[np.ndarray, float]:
        """(NED position of the hull centre at the water line, heading psi in rad) at time t (s)."""
        seg, lengths, cumulative = self._arc
        total = float(cumulative[-1])
        s = self.speed * t
        if self.loop and total > 0:
            s = math.fmod(s, total)
        s = min(s, total)
        k = min(int(np.searchsorted(cumulative, s, side="right")), len(lengths) - 1)
        s_k = s - (cumulative[k] - lengths[k])
        direction = seg[k] / lengths[k] if lengths[k] > 0 else np.array([1.0, 0.0])
        ne = self.lane_ne[k] + direction * s_k
        return np.array([ne[0], ne[1], 0.0]), math.atan2(direction[1], direction[0])

    @functools.cached_property
    def half_size_mj(self) -> np.ndarray:
        """Half sizes of the hull box in its own FLU frame (m); read-only (the metrics read it every step)."""
        return _read_only(np.array([self.length / 2, self.beam / 2, (self.draft + FREEBOARD_M) / 2]))

    @functools.cached_property
    def box_center_n(self) -> np.ndarray:
        """Box centre relative to the water-line point, NED (m); read-only."""
        return _read_only(np.array([0.0, 0.0, (self.draft - FREEBOARD_M) / 2]))


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def ship_from_obstacle(o: Obstacle) -> Ship:
    return Ship(name=o.name, path_ne=np.array(o.path, dtype=float), speed=o.speed, loop=o.loop,
                length=o.hull[0], beam=o.hull[1], draft=o.draft)


def compose_scene(scenario: Scenario) -> tuple[str, list[Ship]]:
    """MJCF text of the vehicle's scene with the scenario's obstacles, and its ships.

    The text comes from the cache when this scene (:func:`scene_key`) was composed before."""
    scene_xml = vehicle_dir(scenario.vehicle) / "scene.xml"
    ships = [ship_from_obstacle(o) for o in scenario.obstacles if o.type == "ship"]
    key = scene_key(scene_xml, scenario.obstacles)
    if key is None:
        return _compose_mjcf(scene_xml, scenario.obstacles, ships), ships
    xml = _COMPOSED.pop(key, None) or _read_cached_scene(key)
    if xml is None:
        xml = _compose_mjcf(scene_xml, scenario.obstacles, ships)
        _write_cached_scene(key, xml)
    _COMPOSED[key] = xml  # the newest last: the oldest goes first
    if len(_COMPOSED) > SCENE_CACHE_SIZE:
        del _COMPOSED[next(iter(_COMPOSED))]
    return xml, ships


def _compose_mjcf(scene_xml: Path, obstacles: tuple[Obstacle, ...], ships: list[Ship]) -> str:
    """The vehicle's ``scene.xml`` with the obstacles added, composed by dm_control.mjcf (imported
    here, on a cache miss only); ``ships`` are the ship obstacles' :class:`Ship` (matched by name)."""
    from dm_control import mjcf

    ship_by_name = {ship.name: ship for ship in ships}
    root = mjcf.from_path(str(scene_xml))
    for o in obstacles:
        if o.type == "ship":
            ship = ship_by_name[o.name]
            body = root.worldbody.add("body", name=o.name, mocap=True)
            body.add("geom", name=f"{o.name}_hull", type="box", size=ship.half_size_mj,
                     pos=frames.vector_flu_from_frd(ship.box_center_n), rgba=[0.55, 0.55, 0.6, 1])
            continue
        pos_mj = frames.vector_flu_from_frd(o.position)
        size = list(o.size) if o.type != "sphere" else [o.size[0]]
        root.worldbody.add("geom", name=o.name, type=o.type, size=size, pos=pos_mj,
                           rgba=[0.4, 0.35, 0.3, 1])
    return root.to_xml_string()


SCENE_CACHE_SIZE = 64
"""Composed scenes kept in memory (the least recently used go first) and, times 4, on disk (the
oldest written go first)."""
_COMPOSED: dict[str, str] = {}
"""This process's composed scenes by :func:`scene_key`, the most recently used last."""
_FILE_ATTRIBUTE = re.compile(r"""\b(?:file|meshdir|texturedir|assetdir)\s*=\s*(["'])(.*?)\1""")


def scene_key(scene_xml: Path, obstacles: tuple[Obstacle, ...]) -> str | None:
    """The hash of what a composed scene is made of: every file of the vehicle's folder (names and
    bytes), what the obstacles add (names, types, positions and sizes; ships' hulls and drafts),
    which dm_control composes (:func:`_composer_version`) and this module's own text (its composing
    code). None (compose every time) when an MJCF
    file of the folder names a file outside it (an absolute path or one through ``..``), or when a
    file cannot be read (e.g. one removed while the folder is read)."""
    try:
        return _folder_key(Path(scene_xml), obstacles)
    except OSError:
        return None


def _folder_key(scene_xml: Path, obstacles: tuple[Obstacle, ...]) -> str | None:
    """:func:`scene_key`, raising OSError for a file it cannot read."""
    folder = scene_xml.resolve().parent
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    added = [(o.name, o.type, _floats(o.hull), float(o.draft)) if o.type == "ship" else
             (o.name, o.type, _floats(o.position), _floats(o.size)) for o in obstacles]
    digest = hashlib.sha256(f"uwsim scene 1|{_composer_version()}|{folder}|{Path(scene_xml).name}|{added!r}"
                            .encode())
    digest.update(Path(__file__).read_bytes())  # this module composes the scene: an edit to it is a new scene
    for path in files:
        data = path.read_bytes()
        if path.suffix == ".xml" and any(Path(name).is_absolute() or ".." in Path(name).parts
                                         for _, name in _FILE_ATTRIBUTE.findall(data.decode(errors="replace"))):
            return None
        digest.update(f"|{path.relative_to(folder).as_posix()}|{len(data)}|".encode())
        digest.update(data)
    return digest.hexdigest()[:32]


def _floats(values) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


@functools.cache
def _composer_version() -> str:
    """Which dm_control composes (another install may compose differently): its MJCF writer's path
    and modification time, found without importing it."""
    spec = importlib.util.find_spec("dm_control")
    if spec is None or spec.origin is None:
        return "none"
    writer = Path(spec.origin).parent / "mjcf" / "element.py"
    try:
        return f"{writer}|{writer.stat().st_mtime_ns}"
    except OSError:
        return spec.origin


def _cached_scene_path(key: str) -> Path:
    return cache_dir() / "scenes" / f"{key}.xml"


def _read_cached_scene(key: str) -> str | None:
    try:
        return _cached_scene_path(key).read_text()
    except (OSError, UnicodeDecodeError):
        return None


def _write_cached_scene(key: str, xml: str) -> None:
    """Store a composed scene (atomically: a reader sees all of it or none) and drop the oldest
    beyond 4 * SCENE_CACHE_SIZE; an unwritable cache only costs the next process the composition."""
    path = _cached_scene_path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, xml)
        stored = sorted(path.parent.glob("*.xml"), key=lambda p: p.stat().st_mtime)
        for old in stored[:-4 * SCENE_CACHE_SIZE]:
            old.unlink(missing_ok=True)
    except OSError:  # includes a file another process removed meanwhile
        pass


def ships_positions_ne(ships: list[Ship], t: float) -> np.ndarray:
    """(n_ships, 2) NED [north, east] positions of all ships at time t."""
    return np.array([s.pose_at(t)[0][:2] for s in ships]).reshape(-1, 2)
