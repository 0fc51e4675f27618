"""Pictures of a run with MuJoCo's renderer: frames, and ``run.mp4`` from a run's records.

Headless OpenGL: EGL first, then OSMesa (``MUJOCO_GL=egl`` or ``osmesa`` picks one);
:class:`RenderUnavailable` says what failed when neither works.

What is drawn besides the MuJoCo scene (as extra scene geoms, the physics model untouched):
the underwater look (blue-green water that swallows what is far and darkens with depth, a
tinted light), the
trail of the vehicle, the predicted path of an MPC, the waypoints (the current one
brighter), the ships' lanes, propeller blades turning at the rotor's speed, and the mounts
that join thrusters standing off the hull to it. Cameras: ``chase`` (behind the vehicle,
along its heading) and ``overview`` (from above the whole mission).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass

import mujoco
import numpy as np

from ..dynamics import frames
from ..errors import ConfigError, UwsimError

CAMERAS = ("chase", "overview")
WATER_RGB = (0.05, 0.28, 0.36)
"""Fog and background colour of the water."""
FOG_START_M, FOG_END_M = 6.0, 45.0
"""Distance from the camera (m) where the fog starts, and where it hides everything."""
WATER_KD_PER_M = 0.03
"""Diffuse attenuation of daylight with depth (1/m): the water's own light at depth z is
exp(-K_d z) of the surface's (clear oceanic water, Jerlov types I-II, at 490 nm: 0.02-0.05)."""
TRAIL_RGBA = (0.3, 0.95, 1.0, 1.0)
PREDICTION_RGBA = (1.0, 0.3, 0.8, 1.0)
WAYPOINT_RGBA = (0.1, 0.9, 0.3, 0.2)
LANE_RGBA = (0.9, 0.9, 0.9, 0.6)
MOUNT_RGBA = (0.25, 0.25, 0.28, 1.0)
BLADE_RGBA = (0.75, 0.7, 0.3, 1.0)
MARKER_RGBA = (1.0, 0.25, 0.1, 1.0)
"""The overview camera's arrow on the vehicle (a 1 m vehicle is a speck in a 60 m mission)."""
HULL_RGBA = (0.45, 0.12, 0.1, 1.0)
SUPERSTRUCTURE_RGBA = (0.92, 0.92, 0.9, 1.0)
SNOW_RGBA = (0.62, 0.72, 0.7, 1.0)  # opaque: the fog reads the depth, which see-through geoms leave unset
SNOW_CELL_M, SNOW_REACH_M = 1.5, 6.0
"""Marine snow in the chase camera: one particle fixed in the water per cell of SNOW_CELL_M,
drawn within SNOW_REACH_M of the vehicle (they stream past as it moves: a sense of speed)."""
CHASE_ELEVATION_DEG = 18.0
"""The chase camera looks down at the vehicle from this angle above its heading line (deg)."""
CAMERA_FOVY_DEG = 45.0
"""Vertical field of view of the cameras (deg; MuJoCo's default, the model's visual/global fovy)."""
SEABED_TILE_M = 8.0
"""Size of one tile of the drawn seabed texture (m)."""


class RenderUnavailable(UwsimError):
    """No headless OpenGL context could be made (neither EGL nor OSMesa)."""


# ----------------------------------------------------------------- GL context
def _purge_pyopengl() -> None:
    """Forget PyOpenGL so that it picks its platform again (it reads it once, at import)."""
    for name in [m for m in sys.modules if m == "OpenGL" or m.startswith("OpenGL.")]:
        del sys.modules[name]
    os.environ.pop("PYOPENGL_PLATFORM", None)


def _try_context(backend: str, width: int, height: int):
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    context = GLContext(width, height)
    context.make_current()
    return context


def open_gl_context(width: int, height: int):
    """A current headless OpenGL context: ``MUJOCO_GL``'s backend, or EGL then OSMesa.

    Raises RenderUnavailable naming each backend tried and why it failed.
    """
    wanted = os.environ.get("MUJOCO_GL", "").lower().strip()
    backends = [wanted] if wanted in ("egl", "osmesa", "glfw") else ["egl", "osmesa"]
    failures = []
    for backend in backends:
        try:
            return _try_context(backend, width, height)
        except Exception as exc:  # ImportError, OSError, RuntimeError from the GL libraries
            failures.append(f"{backend}: {type(exc).__name__}: {exc}")
            _purge_pyopengl()
    raise RenderUnavailable(
        "no OpenGL context for rendering (" + "; ".join(failures) + "). Headless rendering needs EGL "
        "(a GPU driver or Mesa's libegl1) or OSMesa (libosmesa6); set MUJOCO_GL=egl or MUJOCO_GL=osmesa "
        "to choose one")


# ----------------------------------------------------------------- scene extras
@dataclass
class Overlay:
    """What is drawn over the MuJoCo scene in one frame (NED, m)."""

    trail_n: np.ndarray | None = None  # (K, 3) past positions
    prediction_n: np.ndarray | None = None  # (K, 3) predicted positions
    waypoints_n: np.ndarray | None = None  # (K, 3) remaining waypoints, the current first
    waypoint_radius_m: float = 0.5
    lanes_n: tuple = ()  # (K, 3) arrays: ship paths at the surface
    rotor_angle_rad: float = 0.0  # propeller blade angle


def _mj(p_n) -> np.ndarray:
    return frames.S3 * np.asarray(p_n, dtype=float)


def _add_geom(scene: mujoco.MjvScene, kind, size, pos, mat, rgba) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, dtype=float), np.asarray(pos, dtype=float),
                        np.asarray(mat, dtype=float).ravel(), np.asarray(rgba, dtype=np.float32))
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1
    return g


def _add_segment(scene, kind, width: float, a_mj, b_mj, rgba) -> None:
    if np.linalg.norm(np.asarray(b_mj) - np.asarray(a_mj)) < 1e-6:
        return
    g = _add_geom(scene, kind, np.zeros(3), np.zeros(3), np.eye(3), rgba)
    if g is not None:
        mujoco.mjv_connector(g, kind, width, np.asarray(a_mj, dtype=float), np.asarray(b_mj, dtype=float))


def _add_polyline(scene, points_n, width: float, rgba, max_segments: int = 400) -> None:
    if points_n is None or len(points_n) < 2:
        return
    pts = _mj(points_n)
    step = max(1, math.ceil((len(pts) - 1) / max_segments))
    pts = np.vstack([pts[::step], pts[-1:]])
    for a, b in zip(pts[:-1], pts[1:]):
        _add_segment(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, width, a, b, rgba)


@dataclass(frozen=True)
class _Mount:
    """A thruster's mount: from the hull surface to the thruster (body FLU, m)."""

    start_b: np.ndarray
    end_b: np.ndarray
    radius: float


def vehicle_body_id(sim) -> int:
    """MuJoCo id of the vehicle's body."""
    return mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, sim.params.body)


def vehicle_size_m(sim) -> float:
    """Twice the largest bounding radius (m) of the vehicle body's geoms: the cameras' yardstick."""
    m, body = sim.model, vehicle_body_id(sim)
    return 2.0 * max(float(m.geom_rbound[g]) for g in range(m.ngeom) if m.geom_bodyid[g] == body)


def _thruster_mounts(sim) -> list[_Mount]:
    """Mounts of thrusters that stand off the vehicle's hull (its largest geom)."""
    m, body = sim.model, vehicle_body_id(sim)
    geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body]
    hull = max(geoms, key=lambda g: m.geom_rbound[g])
    reach = float(m.geom_size[hull][0])  # a sphere's radius, a capsule's or cylinder's radius
    mounts = []
    for th in sim.actuators.thrusters:
        r_flu = frames.vector_flu_from_frd(th.r_b)
        if th.type == "rotor":
            continue
        distance = float(np.linalg.norm(r_flu))
        if distance > reach * 1.05:
            mounts.append(_Mount(r_flu * (0.8 * reach / distance), r_flu, 0.015))
    return mounts


class FrameRenderer:
    """Renders a :class:`uwsim.Simulator`'s present state, underwater, from a chosen camera.

    Args:
        sim: the simulator (its data are read, never changed; of its model only the looks:
            visual options, light, fog, the seabed's texture, the ships' colour).
        scenario: its scenario (waypoints, ships) or None; sets the overview camera.
        width, height: image size (pixels).
        underwater: fog and tint (False: MuJoCo's own look).
    """

    def __init__(self, sim, scenario=None, *, width: int = 640, height: int = 480, underwater: bool = True):
        if not (16 <= int(width) <= 8192 and 16 <= int(height) <= 8192):
            raise ConfigError(f"image size must be 16..8192 pixels, found {width} x {height}", field="resolution")
        self.sim, self.scenario = sim, scenario
        self.width, self.height = int(width), int(height)
        m = sim.model
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, self.width)
        m.vis.global_.offheight = max(m.vis.global_.offheight, self.height)
        self._underwater = bool(underwater)
        if self._underwater:
            _tint_light(m)
            m.vis.rgba.fog[:] = (0.0, 0.0, 0.0, 1.0)  # OpenGL's fog fades what is far to black: J t
        _texture_seabed(m)
        self._ships = _ship_hulls(m, scenario)
        self._gl = open_gl_context(self.width, self.height)
        self._scene = mujoco.MjvScene(m, maxgeom=m.ngeom + 2000)
        self._context = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._depth = np.empty((self.height, self.width), dtype=np.float32)
        self._background = np.flipud(_water_gradient(self.height, self.width))  # bottom-up, as read
        self._mounts = _thruster_mounts(sim)
        self._propellers = [th for th in sim.actuators.thrusters if th.type == "rotor"]
        self._body = vehicle_body_id(sim)
        self.vehicle_size_m = vehicle_size_m(sim)
        m.vis.global_.fovy = CAMERA_FOVY_DEG
        self._overview = _overview_view(scenario, self.vehicle_size_m)

    # ---------------------------------------------------------- cameras
    def _place_camera(self, camera: str) -> None:
        c, eta = self._camera, self.sim.eta
        if camera == "chase":
            c.lookat[:] = _mj(eta[:3])
            c.distance = chase_distance_m(self.vehicle_size_m)
            c.azimuth = -math.degrees(eta[5]) + 25.0  # behind, a little to one side the vehicle: MuJoCo's azimuth turns z-up
            c.elevation = -CHASE_ELEVATION_DEG
        elif camera == "overview":
            center_n, span = self._overview
            c.lookat[:] = _mj(center_n)
            c.distance = 1.3 * span
            c.azimuth, c.elevation = 200.0, -55.0
        else:
            raise ConfigError(f"unknown camera {camera!r}; expected one of {list(CAMERAS)}", field="camera")

    # ---------------------------------------------------------- drawing
    def _decorate(self, overlay: Overlay, camera: str) -> None:
        s = self._scene
        width = 0.02 if camera == "chase" else max(0.05, 0.004 * self._overview[1])
        _add_polyline(s, overlay.trail_n, width, TRAIL_RGBA)
        if camera == "overview":
            self._draw_marker()
        else:
            for p in snow_points_mj(self.sim.data.xpos[self._body]):
                g = _add_geom(s, mujoco.mjtGeom.mjGEOM_SPHERE, [0.02] * 3, p, np.eye(3), SNOW_RGBA)
                if g is not None:
                    g.emission = 0.3  # lit from within: pale specks whichever way the light falls
        for body, half, hull_pos in self._ships:
            _draw_ship_superstructure(s, self.sim.data, body, half, hull_pos)
        _add_polyline(s, overlay.prediction_n, width, PREDICTION_RGBA)
        for lane in overlay.lanes_n:
            _add_polyline(s, lane, 2 * width, LANE_RGBA)
        if overlay.waypoints_n is not None:
            for i, p in enumerate(overlay.waypoints_n):
                rgba = WAYPOINT_RGBA if i else (0.1, 1.0, 0.3, 0.4)
                _add_geom(s, mujoco.mjtGeom.mjGEOM_SPHERE, [overlay.waypoint_radius_m] * 3, _mj(p), np.eye(3), rgba)
        self._draw_vehicle_parts(overlay.rotor_angle_rad)

    def _draw_marker(self) -> None:
        """A ball on the vehicle (seen from any side) and an arrow through it along its heading,
        a twelfth of the mission's span long."""
        d = self.sim.data
        x_mj, R_mj = d.xpos[self._body], d.xmat[self._body].reshape(3, 3)
        length = max(2.0 * self.vehicle_size_m, self._overview[1] / 12)
        _add_geom(self._scene, mujoco.mjtGeom.mjGEOM_SPHERE, [length / 5] * 3, x_mj, np.eye(3), MARKER_RGBA)
        forward = R_mj[:, 0] * np.array([1.0, 1.0, 0.0])
        if np.linalg.norm(forward) < 1e-6:
            return
        forward /= np.linalg.norm(forward)
        start = x_mj - 0.5 * length * forward
        _add_segment(self._scene, mujoco.mjtGeom.mjGEOM_ARROW, length / 8, start, start + length * forward,
                     MARKER_RGBA)

    def _draw_vehicle_parts(self, rotor_angle: float) -> None:
        d, body = self.sim.data, self._body
        x_mj, R_mj = d.xpos[body].copy(), d.xmat[body].reshape(3, 3).copy()
        for mount in self._mounts:
            _add_segment(self._scene, mujoco.mjtGeom.mjGEOM_CAPSULE, mount.radius,
                         x_mj + R_mj @ mount.start_b, x_mj + R_mj @ mount.end_b, MOUNT_RGBA)
        for th in self._propellers:
            self._draw_propeller(x_mj, R_mj, th, rotor_angle)

    def _draw_propeller(self, x_mj, R_mj, thruster, rotor_angle: float, blades: int = 3) -> None:
        """A hub and ``blades`` blades in the plane normal to the thrust axis."""
        axis_b = frames.vector_flu_from_frd(thruster.e_b)
        center = x_mj + R_mj @ (frames.vector_flu_from_frd(thruster.r_b) - 0.03 * axis_b)
        normal = R_mj @ axis_b
        u = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        _add_geom(self._scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.025] * 3, center, np.eye(3), MOUNT_RGBA)
        for k in range(blades):
            a = rotor_angle + 2 * math.pi * k / blades
            radial = math.cos(a) * u + math.sin(a) * v
            chord = np.cross(normal, radial)
            R = np.column_stack([radial, chord, normal])
            _add_geom(self._scene, mujoco.mjtGeom.mjGEOM_BOX, [0.045, 0.012, 0.003], center + 0.045 * radial,
                      R, BLADE_RGBA)

    def _fog_range(self, camera: str) -> tuple[float, float]:
        """(start, end) distances (m) of the linear fog: FOG_START_M..FOG_END_M for the chase camera,
        scaled by its distance for the overview."""
        if camera == "overview":
            return 0.8 * self._camera.distance, 2.5 * self._camera.distance
        return FOG_START_M, FOG_END_M

    def _apply_look(self, camera: str) -> None:
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = int(self._underwater)
        if self._underwater:  # MuJoCo sets the fog's range once, when its context is made
            from OpenGL import GL

            start, end = self._fog_range(camera)
            GL.glFogf(GL.GL_FOG_START, start)
            GL.glFogf(GL.GL_FOG_END, end)

    def render(self, camera: str = "chase", overlay: Overlay | None = None, label: str = "",
               **overlay_fields) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 of the simulator's present state.

        ``overlay`` (or its fields as keywords: trail_n, prediction_n, waypoints_n, ...) is drawn
        too, and ``label`` in the top left corner.
        """
        overlay = overlay or Overlay(**overlay_fields)
        self._gl.make_current()
        self._place_camera(camera)
        m, d = self.sim.model, self.sim.data
        mujoco.mjv_updateScene(m, d, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        self._apply_look(camera)
        self._decorate(overlay, camera)
        mujoco.mjr_render(self._viewport, self._scene, self._context)
        mujoco.mjr_readPixels(self._rgb, self._depth, self._viewport, self._context)
        picture = self._through_water(self._rgb, self._depth, camera) if self._underwater else self._rgb.copy()
        if label:
            self._put_label(picture, label)
        return np.flipud(picture).copy()  # OpenGL's rows are bottom-up

    def _put_label(self, picture: np.ndarray, label: str) -> None:
        """White text on a darkened box in the top left corner of picture (rows bottom-up).

        The text is drawn alone on black, so that its box darkens the water behind it whatever
        the unfogged scene there was (copying the overlay's pixels brought the unfogged scene
        back inside the box)."""
        mujoco.mjr_rectangle(self._viewport, 0.0, 0.0, 0.0, 1.0)
        mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, self._viewport,
                           label, "", self._context)
        mujoco.mjr_readPixels(self._rgb, None, self._viewport, self._context)
        box, text = np.any(self._rgb > 0, axis=-1), np.min(self._rgb, axis=-1) > 128
        picture[box] //= 2
        picture[text] = 255

    def _through_water(self, rgb: np.ndarray, depth: np.ndarray, camera: str) -> np.ndarray:
        """The underwater image I = J t + B (1 - t) (Jaffe 1990; Akkaynak and Treibitz 2018, eq. 1).

        J t, each fragment's own light faded to black by its own distance, OpenGL's fog has drawn
        (see-through geoms too); here the water's light B (the background, dimmed by the camera's
        depth, :func:`water_light`) is added by the transmission t to the nearest opaque surface
        (t = 0 where there is none)."""
        m = self.sim.model
        near, far = m.vis.map.znear * m.stat.extent, m.vis.map.zfar * m.stat.extent
        distance = near * far / (far - depth.astype(float) * (far - near))  # OpenGL depth -> metres
        t = np.where(depth >= 1.0, 0.0, transmission(distance, *self._fog_range(camera)))
        light = self._background * water_light(-float(self._scene.camera[0].pos[2]))  # MuJoCo z up
        return np.clip(rgb + light * (1.0 - t)[..., None], 0.0, 255.0).astype(np.uint8)

    def close(self) -> None:
        if self._gl is not None:
            self._context.free()
            self._gl.free()
            self._gl = None


def chase_distance_m(vehicle_size_m: float) -> float:
    """The chase camera's distance from the vehicle (m): three vehicle sizes, 2.5 m at least."""
    return max(2.5, 3.0 * vehicle_size_m)


def transmission(distance_m, start_m: float, end_m: float) -> np.ndarray:
    """OpenGL's linear fog factor (end - d) / (end - start), clamped to [0, 1]: the share of an
    object's light that reaches a camera distance_m (m) away."""
    return np.clip((end_m - np.asarray(distance_m, dtype=float)) / (end_m - start_m), 0.0, 1.0)


def water_light(depth_m: float) -> float:
    """exp(-K_d max(z, 0)): the water's light at depth z (m, down) over the surface's (Beer-Lambert)."""
    return math.exp(-WATER_KD_PER_M * max(float(depth_m), 0.0))


def _tint_light(m: mujoco.MjModel) -> None:
    """A blue-green head light in the model's visual options."""
    m.vis.headlight.diffuse[:] = (0.45, 0.6, 0.65)
    m.vis.headlight.ambient[:] = (0.2, 0.3, 0.33)


def snow_points_mj(center_mj: np.ndarray, cell: float = SNOW_CELL_M, reach: float = SNOW_REACH_M) -> np.ndarray:
    """(K, 3) positions (MuJoCo world, m) of the particles within reach of center_mj: one per
    cell of the water, at a pseudo-random place in it that depends on the cell only."""
    lo = np.floor((np.asarray(center_mj) - reach) / cell).astype(int)
    n = int(math.ceil(2 * reach / cell)) + 1
    cells = (lo + np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)).astype(float)
    phase = cells @ np.array([[12.9898, 78.233, 37.719], [39.346, 11.135, 83.155], [73.156, 52.235, 9.151]])
    offset = np.modf(np.abs(np.sin(phase) * 43758.5453))[0]
    points = (cells + offset) * cell
    return points[np.linalg.norm(points - center_mj, axis=1) <= reach]


def _texture_seabed(m: mujoco.MjModel) -> None:
    """Sand with ripples for the texture named "seabed" (the scene's checker of 0.2 m squares
    averages to one flat tan at the distances the cameras see), one tile every SEABED_TILE_M."""
    tex = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, "seabed")
    if tex < 0 or m.tex_nchannel[tex] < 3:
        return
    h, w, c = int(m.tex_height[tex]), int(m.tex_width[tex]), int(m.tex_nchannel[tex])
    start = int(m.tex_adr[tex])
    m.tex_data[start:start + h * w * c] = _sand(h, w, c).ravel()
    for mat in range(m.nmat):
        if m.mat_texid[mat, mujoco.mjtTextureRole.mjTEXROLE_RGB] == tex:
            m.mat_texrepeat[mat] = (1.0 / SEABED_TILE_M, 1.0 / SEABED_TILE_M)
            m.mat_texuniform[mat] = 1


def _sand(h: int, w: int, c: int, seed: int = 3) -> np.ndarray:
    """(h, w, c) uint8 sand that tiles: ripples of whole periods across the tile, patches, grains."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    warp = 0.04 * np.sin(2 * np.pi * (2 * x + y)) + 0.03 * np.sin(2 * np.pi * (3 * y - x))
    ripples = 0.5 + 0.5 * np.sin(2 * np.pi * (7 * x + 3 * y + 7 * warp))
    patches = sum(rng.uniform(0.3, 1.0) * np.sin(2 * np.pi * (kx * x + ky * y) + rng.uniform(0, 2 * np.pi))
                  for kx, ky in ((1, 2), (2, -1), (3, 1), (1, -3)))
    shade = 0.78 + 0.12 * ripples + 0.04 * patches + 0.06 * rng.standard_normal((h, w))
    sand = np.array([0.62, 0.56, 0.42])
    rgb = np.clip(255 * shade[..., None] * sand, 0, 255)
    out = np.full((h, w, c), 255, dtype=np.uint8)
    out[..., :3] = rgb.astype(np.uint8)
    return out


def _ship_hulls(m: mujoco.MjModel, scenario) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(body id, hull box half sizes and centre, FLU m) of each ship of the scenario, its hull box recoloured."""
    out = []
    for o in (scenario.obstacles if scenario is not None else ()):
        geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{o.name}_hull")
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, o.name)
        if o.type != "ship" or geom < 0 or body < 0:
            continue
        m.geom_rgba[geom] = HULL_RGBA
        out.append((body, m.geom_size[geom].copy(), m.geom_pos[geom].copy()))
    return out


def _draw_ship_superstructure(scene, d, body: int, half: np.ndarray, hull_pos: np.ndarray) -> None:
    """A pointed bow, a white deckhouse aft and a funnel on a ship's hull box (its body frame, FLU)."""
    x, R = d.xpos[body], d.xmat[body].reshape(3, 3)
    L, B, H = half
    deck = hull_pos[2] + H

    def put(kind, size, centre_b, R_b, rgba):
        _add_geom(scene, kind, size, x + R @ (hull_pos * [1, 1, 0] + centre_b), R @ R_b, rgba)

    c = math.sqrt(0.5)
    diamond = np.array([[c, -c, 0.0], [c, c, 0.0], [0.0, 0.0, 1.0]])  # a box turned 45 deg about z
    put(mujoco.mjtGeom.mjGEOM_BOX, [B * c, B * c, H], [L, 0.0, hull_pos[2]], diamond, HULL_RGBA)
    put(mujoco.mjtGeom.mjGEOM_BOX, [0.18 * L, 0.8 * B, 0.35 * H], [-0.55 * L, 0.0, deck + 0.35 * H], np.eye(3),
        SUPERSTRUCTURE_RGBA)
    put(mujoco.mjtGeom.mjGEOM_CYLINDER, [0.2 * B, 0.3 * H, 0.0], [-0.45 * L, 0.0, deck + H], np.eye(3),
        (0.15, 0.15, 0.15, 1.0))


def _water_gradient(height: int, width: int) -> np.ndarray:
    """(height, width, 3) uint8 background: lighter water towards the top of the image."""
    top, bottom = np.array(WATER_RGB) * 1.8, np.array(WATER_RGB) * 0.7
    rows = np.linspace(0.0, 1.0, height)[:, None] * (bottom - top) + top
    column = np.clip(255.0 * rows, 0, 255).astype(np.uint8)
    return np.broadcast_to(column[:, None, :], (height, width, 3))


def _overview_view(scenario, vehicle_size_m: float) -> tuple[np.ndarray, float]:
    """(centre NED m, span m) of the mission: start, waypoints, obstacles, ship paths."""
    points = []
    if scenario is not None:
        points.append(scenario.initial.position)
        points += [w.position for w in scenario.waypoints]
        for o in scenario.obstacles:
            if o.type == "ship":
                points += [(p[0], p[1], 0.0) for p in o.path]
            else:
                points.append(o.position)
    if not points:
        return np.zeros(3), 10.0 * vehicle_size_m
    pts = np.array(points, dtype=float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)), 10.0 * vehicle_size_m)
