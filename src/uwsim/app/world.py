"""The World: the vehicle's scene composed with obstacles and ships (dm_control.mjcf).

Ships are mocap bodies: driven kinematically along their path, visible, and
colliding with the vehicle. Their motion is a pure function of time
(:meth:`Ship.pose_at`), so controllers can predict it.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np

# uwsim composes scenes with dm_control but never renders through it: without this its
# import probes GLFW and warns on every headless machine. An explicit MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "disable")
from dm_control import mjcf  # noqa: E402

from ..dynamics import frames
from ..catalog import vehicle_dir
from .scenario import Obstacle, Scenario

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

    @property
    def half_size_mj(self) -> np.ndarray:
        """Half sizes of the hull box in its own FLU frame (m)."""
        return np.array([self.length / 2, self.beam / 2, (self.draft + FREEBOARD_M) / 2])

    @property
    def box_center_n(self) -> np.ndarray:
        """Box centre relative to the water-line point, NED (m)."""
        return np.array([0.0, 0.0, (self.draft - FREEBOARD_M) / 2])


def ship_from_obstacle(o: Obstacle) -> Ship:
    return Ship(name=o.name, path_ne=np.array(o.path, dtype=float), speed=o.speed, loop=o.loop,
                length=o.hull[0], beam=o.hull[1], draft=o.draft)


def compose_scene(scenario: Scenario) -> tuple[str, list[Ship]]:
    """MJCF text of the vehicle's scene with the scenario's obstacles, and its ships."""
    root = mjcf.from_path(str(vehicle_dir(scenario.vehicle) / "scene.xml"))
    ships = []
    for o in scenario.obstacles:
        if o.type == "ship":
            ship = ship_from_obstacle(o)
            ships.append(ship)
            body = root.worldbody.add("body", name=o.name, mocap=True)
            body.add("geom", name=f"{o.name}_hull", type="box", size=ship.half_size_mj,
                     pos=frames.vector_flu_from_frd(ship.box_center_n), rgba=[0.55, 0.55, 0.6, 1])
            continue
        pos_mj = frames.vector_flu_from_frd(o.position)
        size = list(o.size) if o.type != "sphere" else [o.size[0]]
        root.worldbody.add("geom", name=o.name, type=o.type, size=size, pos=pos_mj,
                           rgba=[0.4, 0.35, 0.3, 1])
    return root.to_xml_string(), ships


def ships_positions_ne(ships: list[Ship], t: float) -> np.ndarray:
    """(n_ships, 2) NED [north, east] positions of all ships at time t."""
    return np.array([s.pose_at(t)[0][:2] for s in ships]).reshape(-1, 2)
