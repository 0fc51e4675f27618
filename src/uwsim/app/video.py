"""``run.mp4`` of a run, replayed from its records (``uwsim render RUN``, ``uwsim run --video``).

The run's scenario (from ``summary.json``) rebuilds its scene; each frame puts the vehicle
at the pose recorded on ``/uwsim/state`` at or before the frame's sim time, the fins at
their recorded angles (``/uwsim/actuators``), the ships where their paths have them, and
draws the trail so far, the controller's last predicted path (``/uwsim/controller``) and
the waypoints not yet reached; the label gives the sim time, the depth and the altitude above
the seabed. Encoded to H.264 by imageio-ffmpeg, whose wheel ships ffmpeg.
"""

from __future__ import annotations

import json
import math
import sys
import time
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ..dynamics import frames
from ..errors import ConfigError
from .metrics import WaypointProgress

LAYOUTS = ("both", "chase", "overview")
"""``both``: the chase camera left, the overview right, each half the width."""
MAX_ROTOR_STEP_RAD = 0.5
"""A propeller's drawn turn per frame is capped here so that it reads as a turn (at 200 rad/s
and 30 frames a second the true turn, 6.7 rad a frame, would alias into a jitter)."""


@dataclass
class RunRecords:
    """What a video needs from ``run.mcap``, as arrays over the control steps."""

    t: np.ndarray  # (K,) s
    eta: np.ndarray  # (K, 6) NED m, ZYX rad
    actuator_names: tuple
    actuator_actual: np.ndarray  # (K, n) N, rad/s or rad
    prediction_t: list  # times (s) of the predicted paths
    prediction_n: list  # (H, 3) NED positions


def read_records(mcap_path: Path) -> RunRecords:
    """States, actuator outputs and predicted paths of a run's ``run.mcap``."""
    from .records_read import read_messages

    t, eta, actual, names, pred_t, pred = [], [], [], (), [], []
    topics = ["/uwsim/state", "/uwsim/actuators", "/uwsim/controller"]
    for topic, log_time, msg in read_messages(mcap_path, topics=topics):
        if topic == "/uwsim/state":
            t.append(msg["t"])
            eta.append(msg["eta"])
        elif topic == "/uwsim/actuators":
            names = tuple(msg["names"])
            actual.append(msg["actual"])
        elif msg.get("predicted_eta"):
            pred_t.append(msg.get("t", log_time * 1e-9))  # sim time (older runs: the stamp)
            pred.append(np.array(msg["predicted_eta"], dtype=float)[:, :3])
    if not t:
        raise ConfigError(f"{mcap_path} holds no /uwsim/state messages", field="run")
    n = len(t)
    actual_a = np.array(actual[:n], dtype=float) if actual and names else np.zeros((n, 0))
    return RunRecords(np.array(t), np.array(eta, dtype=float), names, actual_a, pred_t, pred)


def _scenario_of(run_dir: Path):
    from ..config import load_typed
    from .scenario import Scenario

    summary_path = run_dir / "summary.json"
    if not summary_path.is_file():
        raise ConfigError(f"no summary.json in {run_dir}: not a uwsim run folder", field="run")
    summary = json.loads(summary_path.read_text())
    return load_typed(Scenario, without_nulls(summary["scenario"]), file=str(summary_path), path="scenario")


def without_nulls(table):
    """A scenario table read back from summary.json with its nulls dropped, so their defaults apply.

    JSON has no infinity: the summary writes the unbounded defaults (a Gauss-Markov channel's
    lo = -inf, hi = inf) and unset optional fields as null; a scenario file can give neither
    (its numbers are finite), so every null stands for the field's default."""
    if isinstance(table, dict):
        return {k: without_nulls(v) for k, v in table.items() if v is not None}
    if isinstance(table, list):
        return [without_nulls(v) for v in table]
    return table


def check_video_options(width: int, height: int, fps: float, speed: float, layout: str) -> None:
    if layout not in LAYOUTS:
        raise ConfigError(f"unknown camera layout {layout!r}; expected one of {list(LAYOUTS)}", field="--camera")
    if width % 2 or height % 2 or not (32 <= width <= 7680 and 32 <= height <= 4320):
        raise ConfigError(f"must be even numbers of pixels, 32..7680 x 32..4320, found {width}x{height}",
                          field="--resolution")
    if layout == "both" and width % 4:
        raise ConfigError(f"with both cameras side by side the width must be a multiple of 4, found {width}",
                          field="--resolution")
    if not (math.isfinite(fps) and 1 <= fps <= 120):
        raise ConfigError(f"must be 1..120 frames per second, found {fps}", field="--fps")
    if not (math.isfinite(speed) and 0.01 <= speed <= 1000):
        raise ConfigError(f"must be 0.01..1000 times real time, found {speed}", field="--speed")


class _Replay:
    """A simulator of the run's scene put into the recorded states, frame by frame."""

    def __init__(self, scenario, records: RunRecords, width: int, height: int, layout: str):
        from .render import FrameRenderer
        from .scenario_plant import ScenarioPlant
        from ..plant.simulator import Simulator
        from ..navigation.truth import seabed_depth_n

        plant = ScenarioPlant(scenario)  # the run's own plant: its scene, ships and vehicle overrides
        if not isinstance(plant.sim, Simulator):
            raise ConfigError(f"the video draws a MuJoCo vehicle; {scenario.vehicle!r} is the point-mass model",
                              field="vehicle")
        self.plant, self.sim, self.ships = plant, plant.sim, plant.ships
        self.records, self.scenario, self.layout = records, scenario, layout
        pane = width // 2 if layout == "both" else width
        self.renderer = FrameRenderer(self.sim, scenario, width=pane, height=height)
        fins = self.sim.actuators.fins
        self._fin_index = [records.actuator_names.index(f.name) if f.name in records.actuator_names else -1
                           for f in fins]
        self._fin_base = [self.sim.model.geom_quat[f.geom_id].copy() for f in fins]
        rotors = [th.name for th in self.sim.actuators.thrusters if th.type == "rotor"]
        self._rotor_index = records.actuator_names.index(rotors[0]) if rotors and records.actuator_names else -1
        self._rotor_angle = 0.0
        self._lanes = tuple(np.column_stack([s.lane_ne, np.zeros(len(s.lane_ne))]) for s in self.ships)
        self._progress = WaypointProgress([w.position for w in scenario.waypoints],
                                          [w.tolerance for w in scenario.waypoints])
        self._seabed_depth = seabed_depth_n(self.sim.model)

    def frame(self, t: float, frame_dt: float) -> np.ndarray:
        r = self.records
        k = max(0, min(len(r.t) - 1, bisect_right(r.t.tolist(), t + 1e-9) - 1))
        eta = r.eta[k]
        self.sim.reset(eta)
        self._turn_fins(k)
        self.plant.place_ships(r.t[k])
        mujoco.mj_kinematics(self.sim.model, self.sim.data)
        self._progress.update(r.t[k], eta[:3])
        overlay = self._overlay(k, frame_dt)
        label = f"t = {r.t[k]:6.1f} s   depth {eta[2]:5.1f} m"
        if self._seabed_depth is not None:
            label += f"   altitude {self._seabed_depth - eta[2]:5.1f} m"
        if self.layout != "both":
            return self.renderer.render(self.layout, overlay, label=label)
        return np.hstack([self.renderer.render("chase", overlay, label=label),
                          self.renderer.render("overview", overlay, label="overview")])

    def _turn_fins(self, k: int) -> None:
        m, r = self.sim.model, self.records
        for fin, i, base in zip(self.sim.actuators.fins, self._fin_index, self._fin_base):
            if i < 0 or fin.geom_id < 0:
                continue
            turn = np.empty(4)
            mujoco.mju_axisAngle2Quat(turn, frames.vector_flu_from_frd(fin.hinge_b), float(r.actuator_actual[k, i]))
            mujoco.mju_mulQuat(m.geom_quat[fin.geom_id], turn, base)

    def _overlay(self, k: int, frame_dt: float):
        from .render import Overlay

        r = self.records
        if self._rotor_index >= 0:
            omega = float(r.actuator_actual[k, self._rotor_index])
            self._rotor_angle += float(np.clip(omega * frame_dt, -MAX_ROTOR_STEP_RAD, MAX_ROTOR_STEP_RAD))
        j = bisect_right(r.prediction_t, r.t[k] + 1e-9) - 1
        progress = self._progress
        remaining = progress.tol[progress.next:]
        return Overlay(trail_n=r.eta[: k + 1, :3], prediction_n=r.prediction_n[j] if j >= 0 else None,
                       waypoints_n=progress.w[progress.next:],
                       waypoint_radius_m=float(remaining[0]) if remaining.size else 0.5,
                       lanes_n=self._lanes, rotor_angle_rad=self._rotor_angle)

    def close(self) -> None:
        self.renderer.close()


def render_run(run_dir: Path, out: Path | None = None, *, width: int = 1280, height: int = 480, fps: float = 30.0,
               speed: float = 1.0, layout: str = "both", progress: bool = True) -> dict:
    """Write the run's video (default ``<run_dir>/run.mp4``); returns its path, frame count and timings.

    ``speed``: sim seconds per video second; ``layout``: one of :data:`LAYOUTS`.
    """
    import imageio_ffmpeg

    run_dir = Path(run_dir)
    check_video_options(width, height, fps, speed, layout)
    mcap_path = run_dir / "run.mcap"
    if not mcap_path.is_file():
        raise ConfigError(f"no run.mcap in {run_dir} (a video is replayed from it; the scenario's "
                          f"[outputs] mcap must be on)", field="run")
    records = read_records(mcap_path)
    replay = _Replay(_scenario_of(run_dir), records, width, height, layout)
    out = Path(out) if out is not None else run_dir / "run.mp4"
    frame_dt = speed / fps
    n_frames = max(1, int(math.floor((records.t[-1] - records.t[0]) / frame_dt + 1e-9)) + 1)
    writer = imageio_ffmpeg.write_frames(str(out), (width, height), fps=fps, codec="libx264",
                                         macro_block_size=2, quality=7)
    writer.send(None)
    bar = _bar(n_frames, progress)
    t0 = time.perf_counter()
    try:
        for i in range(n_frames):
            writer.send(np.ascontiguousarray(replay.frame(records.t[0] + i * frame_dt, frame_dt)))
            if bar is not None:
                bar.update(1)
    finally:
        writer.close()
        replay.close()
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    return {"path": out, "frames": n_frames, "fps": fps, "size": (width, height), "wall_s": wall,
            "s_per_frame": wall / n_frames}


def _bar(n_frames: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=n_frames, file=sys.stderr, unit="frame", desc="run.mp4", dynamic_ncols=True)
