"""PNG plots of a run (matplotlib, headless), one unit per axis, angles wrapped, in degrees.

- ``path.png``: top-down path (east right, north up, equal scales) with the waypoints and
  their acceptance circles, obstacles, ship lanes and ships at a few times;
- ``states.png``: each controlled state against its reference (position against the
  current waypoint or the set-point, depth, speed, roll, pitch and heading);
- ``actuators.png``: each actuator's command against its output, with its limits;
- ``commands.png``: body velocity and applied wrench, one component per axis;
- ``errors.png``: distance to the current waypoint, heading error, solver time and, with
  ships, the clearance to each against the controller's required clearance.

The actuator and controller series come from the run's ``run.mcap`` (closed before the
plots are drawn); without it those plots say so.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..dynamics.frames import wrap_angle


def write_plots(out_dir: Path, rows: list, targets: list, scenario=None) -> list[Path]:
    """Write the plots from (t, eta, nu, wrench) rows, the run's targets and (optionally) its scenario."""
    import matplotlib

    matplotlib.use("Agg")
    if not rows:
        return []
    out_dir = Path(out_dir)
    run = _Series(rows, targets, scenario, out_dir / "run.mcap")
    return [_path_plot(run, out_dir / "path.png"), _states_plot(run, out_dir / "states.png"),
            _actuators_plot(run, out_dir / "actuators.png"), _commands_plot(run, out_dir / "commands.png"),
            _errors_plot(run, out_dir / "errors.png")]


class _Series:
    """The arrays the plots draw, in SI units."""

    def __init__(self, rows, targets, scenario, mcap_path: Path):
        self.t = np.array([r[0] for r in rows])
        self.eta = np.array([r[1] for r in rows])
        self.nu = np.array([r[2] for r in rows])
        self.wrench = np.array([r[3] for r in rows])
        self.targets, self.scenario = list(targets), scenario
        self.target_index = _current_targets(self.eta[:, :3], targets)
        self.settings = _controller_settings(scenario)
        self.actuators = _read_mcap(mcap_path) if mcap_path.is_file() else None
        self.ships = []
        if scenario is not None:
            from .world import ship_from_obstacle

            self.ships = [ship_from_obstacle(o) for o in scenario.obstacles if o.type == "ship"]


def _current_targets(p_n: np.ndarray, targets: list) -> np.ndarray:
    """Index of the waypoint being sought at each row (the next one once a waypoint is within tolerance)."""
    index, k = np.zeros(len(p_n), dtype=int), 0
    for i, p in enumerate(p_n):
        while k < len(targets) - 1 and np.linalg.norm(p - targets[k].position_n) <= targets[k].tolerance:
            k += 1
        index[i] = k
    return index


def _controller_settings(scenario):
    if scenario is None:
        return None
    try:
        from ..controllers import load_controller_config

        _, settings = load_controller_config(scenario.control.controller, scenario.control.settings,
                                             file=None, field="control")
    except Exception:  # a user's controller whose file moved: plots without its set-points
        return None
    return settings


def _setting(settings, name: str):
    if settings is None:
        return None
    return settings.get(name) if isinstance(settings, dict) else getattr(settings, name, None)


def _read_mcap(path: Path) -> dict | None:
    """Actuator commands and outputs, solver times and statuses over time, from run.mcap."""
    from mcap.reader import make_reader

    out = {"t": [], "command": [], "actual": [], "names": (), "t_ctrl": [], "solve_ms": [], "status": []}
    try:
        with open(path, "rb") as f:
            for _, channel, msg in make_reader(f).iter_messages(topics=["/uwsim/actuators", "/uwsim/controller"]):
                data = json.loads(msg.data)
                if channel.topic == "/uwsim/actuators":
                    out["names"] = tuple(data["names"])
                    out["t"].append(data.get("t", msg.log_time * 1e-9))  # sim time (older runs: the stamp)
                    out["command"].append(data["command"])
                    out["actual"].append(data["actual"])
                else:
                    out["t_ctrl"].append(data.get("t", msg.log_time * 1e-9))
                    out["solve_ms"].append(1e3 * (data["solve_time"] or 0.0))
                    out["status"].append(data["status"])
    except Exception:  # an unreadable record: the other plots still get drawn
        return None
    return out


# ----------------------------------------------------------------- plots
def _figure(n_rows: int, n_cols: int, title: str, height_per_row: float = 2.1, **kw):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(n_rows, n_cols, figsize=(6 * n_cols, height_per_row * n_rows + 0.8),
                             squeeze=False, **kw)
    fig.suptitle(title)
    return fig, axes


def _path_plot(run: _Series, path: Path) -> Path:
    import matplotlib.patches as mpatches

    fig, axes = _figure(1, 1, "top-down path (NED: north up, east right)", height_per_row=6.5)
    ax = axes[0, 0]
    ax.plot(run.eta[:, 1], run.eta[:, 0], color="C0", label="vehicle")
    ax.plot(run.eta[0, 1], run.eta[0, 0], "o", color="C0", label="start")
    for i, target in enumerate(run.targets):
        n, e = target.position_n[:2]
        ax.add_patch(mpatches.Circle((e, n), target.tolerance, fill=False, color="C2", ls="--"))
        ax.plot(e, n, "x", color="C2", label="waypoint (acceptance circle)" if i == 0 else None)
        ax.annotate(f"{i + 1}", (e, n), textcoords="offset points", xytext=(4, 4), color="C2")
    for o in (run.scenario.obstacles if run.scenario is not None else ()):
        if o.type == "sphere" or o.type == "cylinder":
            ax.add_patch(mpatches.Circle((o.position[1], o.position[0]), o.size[0], color="0.5", alpha=0.5))
        elif o.type == "box":
            ax.add_patch(mpatches.Rectangle((o.position[1] - o.size[1], o.position[0] - o.size[0]),
                                            2 * o.size[1], 2 * o.size[0], color="0.5", alpha=0.5))
    for j, ship in enumerate(run.ships):
        ax.plot(ship.path_ne[:, 1], ship.path_ne[:, 0], ":", color="C3", label="ship lane" if j == 0 else None)
        for t in np.linspace(run.t[0], run.t[-1], 4):
            p_n, _ = ship.pose_at(t)
            ax.plot(p_n[1], p_n[0], "s", color="C3", alpha=0.4)
            ax.annotate(f"{t:.0f} s", (p_n[1], p_n[0]), fontsize=7, color="C3")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def _reference_position(run: _Series) -> np.ndarray | None:
    """(K, 3) NED reference position over time: the set-point, else the current waypoint."""
    if _setting(run.settings, "follow_targets") is False and _setting(run.settings, "position") is not None:
        return np.tile(np.array(_setting(run.settings, "position"), dtype=float), (len(run.t), 1))
    if run.targets:
        return np.array([run.targets[k].position_n for k in run.target_index])
    return None


def _states_plot(run: _Series, path: Path) -> Path:
    fig, axes = _figure(4, 2, "controlled states (solid) and references (dashed)", sharex=True)
    ref = _reference_position(run)
    depth = _setting(run.settings, "depth")
    for i, (label, ax) in enumerate(zip(["north x (m)", "east y (m)", "depth z (m)"], axes[:3, 0])):
        ax.plot(run.t, run.eta[:, i])
        if i == 2 and depth is not None:
            ax.axhline(depth, color="k", ls="--", lw=1, label="depth set-point")
        elif ref is not None:
            ax.plot(run.t, ref[:, i], "k--", lw=1, label="reference")
        ax.set_ylabel(label)
        _pad_flat_axis(ax, run.eta[:, i], 0.5)
    axes[2, 0].invert_yaxis()
    speed = np.linalg.norm(run.nu[:, :3], axis=1)
    axes[3, 0].plot(run.t, run.nu[:, 0], label="surge u")
    axes[3, 0].plot(run.t, speed, alpha=0.6, label="|v|")
    if _setting(run.settings, "speed") is not None:
        axes[3, 0].axhline(_setting(run.settings, "speed"), color="k", ls="--", lw=1, label="speed set-point")
    axes[3, 0].set_ylabel("speed (m/s)")
    heading_ref = _heading_reference(run)
    euler_ref = _setting(run.settings, "euler_deg")
    for i, (label, ax) in enumerate(zip(["roll (deg)", "pitch (deg)", "heading (deg)"], axes[:3, 1])):
        ax.plot(run.t, np.degrees(wrap_angle(run.eta[:, 3 + i])), ".", ms=1.5)
        if i == 2 and heading_ref is not None:
            ax.plot(run.t, np.degrees(wrap_angle(heading_ref)), "k.", ms=1, label="heading reference")
        elif i < 2 and euler_ref is not None:
            ax.axhline(euler_ref[i], color="k", ls="--", lw=1, label="set-point")
        ax.set_ylabel(label)
        _pad_flat_axis(ax, np.degrees(run.eta[:, 3 + i]), 2.0)
    axes[2, 1].set_ylim(-185, 185)
    axes[2, 1].set_yticks([-180, -90, 0, 90, 180])
    axes[3, 1].plot(run.t, np.degrees(run.nu[:, 5]))
    axes[3, 1].set_ylabel("yaw rate r (deg/s)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("sim time (s)")
    return _save(fig, path)


def _heading_reference(run: _Series) -> np.ndarray | None:
    """Heading reference (rad) over time: the set-point, the waypoint's heading, or the bearing to it."""
    euler = _setting(run.settings, "euler_deg")
    if _setting(run.settings, "follow_targets") is False and euler is not None:
        return np.full(len(run.t), math.radians(euler[2]))
    if not run.targets:
        return None
    ref = np.empty(len(run.t))
    for i, k in enumerate(run.target_index):
        target = run.targets[k]
        d = target.position_n - run.eta[i, :3]
        ref[i] = target.heading if target.heading is not None else math.atan2(d[1], d[0])
    return ref


def _pad_flat_axis(ax, values: np.ndarray, half_span: float) -> None:
    """An axis of a nearly constant series spans at least +-half_span about it, in plain numbers
    (no offset such as +1.099e1 over ticks of -0.01..0.01)."""
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    lo, hi = float(np.min(values)), float(np.max(values))
    if hi - lo < 2 * half_span:
        mid = (lo + hi) / 2
        ax.set_ylim(mid - half_span, mid + half_span)


def _actuator_units(run: _Series):
    """Per actuator: (label unit, scale to that unit, limits in command units or None)."""
    from ..plant.actuators import actuator_set_for

    acts = None
    if run.scenario is not None:
        try:
            acts = actuator_set_for(run.scenario.vehicle)
        except Exception:  # a vehicle folder gone since the run: no limits drawn
            acts = None
    out = {}
    if acts is not None:
        for th in acts.thrusters:
            unit = "rad/s" if th.type == "rotor" else "N"
            out[th.name] = (unit, 1.0, (th.command_min, th.command_max))
        for fin in acts.fins:
            out[fin.name] = ("deg", math.degrees(1.0), (-fin.angle_limit, fin.angle_limit))
    return out


def _actuators_plot(run: _Series, path: Path) -> Path:
    a = run.actuators
    if a is None or not a["names"]:
        fig, axes = _figure(1, 1, "actuators")
        axes[0, 0].text(0.5, 0.5, "no actuator records (run.mcap off, or a vehicle without actuators)",
                        ha="center", va="center", transform=axes[0, 0].transAxes)
        return _save(fig, path)
    names, units = a["names"], _actuator_units(run)
    n_cols = 2 if len(names) > 4 else 1
    n_rows = math.ceil(len(names) / n_cols)
    fig, axes = _figure(n_rows, n_cols, "actuators: command (dashed) and output (solid), limits (grey)",
                        sharex=True)
    t, cmd, act = np.array(a["t"]), np.array(a["command"], dtype=float), np.array(a["actual"], dtype=float)
    for j, name in enumerate(names):
        ax = axes.ravel()[j]
        unit, scale, limits = units.get(name, ("command units", 1.0, None))
        ax.plot(t, scale * act[:, j], label="output")
        ax.plot(t, scale * cmd[:, j], "--", lw=1, label="command")
        if limits is not None:
            for lim in limits:
                ax.axhline(scale * lim, color="0.6", lw=1)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes.ravel()[0].legend(fontsize=7, loc="best")
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("sim time (s)")
    return _save(fig, path)


def _commands_plot(run: _Series, path: Path) -> Path:
    fig, axes = _figure(6, 2, "body velocity (FRD, left) and applied wrench (body + actuators, right)",
                        height_per_row=1.5, sharex=True)
    v_labels = ["u (m/s)", "v (m/s)", "w (m/s)", "p (deg/s)", "q (deg/s)", "r (deg/s)"]
    w_labels = ["X (N)", "Y (N)", "Z (N)", "K (N m)", "M (N m)", "N (N m)"]
    for i in range(6):
        v = run.nu[:, i] if i < 3 else np.degrees(run.nu[:, i])
        axes[i, 0].plot(run.t, v)
        axes[i, 0].set_ylabel(v_labels[i])
        axes[i, 1].plot(run.t, run.wrench[:, i], color="C1")
        axes[i, 1].set_ylabel(w_labels[i])
        for ax in axes[i]:
            ax.ticklabel_format(axis="y", useOffset=False)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("sim time (s)")
    return _save(fig, path)


def _ship_clearance(run: _Series, ship) -> np.ndarray:
    """Horizontal distance (m) from the vehicle to the ship's hull outline over time."""
    out = np.empty(len(run.t))
    for i, t in enumerate(run.t):
        p_n, psi = ship.pose_at(t)
        d = run.eta[i, :2] - p_n[:2]
        c, s = math.cos(psi), math.sin(psi)
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        outside = np.maximum(np.abs(local) - [ship.length / 2, ship.beam / 2], 0.0)
        out[i] = float(np.linalg.norm(outside))
    return out


def _errors_plot(run: _Series, path: Path) -> Path:
    n_rows = 3 + (1 if run.ships else 0)
    fig, axes = _figure(n_rows, 1, "errors and controller", sharex=True)
    ax = axes[0, 0]
    if run.targets:
        goal = np.array([run.targets[k].position_n for k in run.target_index])
        ax.plot(run.t, np.linalg.norm(run.eta[:, :3] - goal, axis=1), label="distance to the current waypoint")
        ax.plot(run.t, [run.targets[k].tolerance for k in run.target_index], "k--", lw=1, label="its tolerance")
        for k in np.flatnonzero(np.diff(run.target_index)):
            ax.axvline(run.t[k + 1], color="C2", lw=0.8)
        ax.legend(fontsize=7)
    ax.set_ylabel("distance (m)")
    heading_ref = _heading_reference(run)
    if heading_ref is not None:
        axes[1, 0].plot(run.t, np.degrees(wrap_angle(run.eta[:, 5] - heading_ref)))
    axes[1, 0].set_ylabel("heading error (deg)")
    axes[1, 0].set_ylim(-185, 185)
    a = run.actuators
    if a is not None and a["t_ctrl"]:
        axes[2, 0].plot(a["t_ctrl"], a["solve_ms"], ".", ms=2)
        bad = [i for i, s in enumerate(a["status"]) if s not in ("ok", "optimal")]
        if bad:
            axes[2, 0].plot(np.array(a["t_ctrl"])[bad], np.array(a["solve_ms"])[bad], "rx", label="fallback")
            axes[2, 0].legend(fontsize=7)
        axes[2, 0].set_yscale("log")
    axes[2, 0].set_ylabel("solve time (ms)")
    if run.ships:
        ax = axes[3, 0]
        for ship in run.ships:
            ax.plot(run.t, _ship_clearance(run, ship), label=f"to {ship.name}'s hull outline")
            centre = [np.linalg.norm(run.eta[i, :2] - ship.pose_at(t)[0][:2]) for i, t in enumerate(run.t)]
            ax.plot(run.t, centre, label=f"to {ship.name}'s centre")
        obstacles = _setting(run.settings, "obstacles")
        if obstacles is not None and _setting(obstacles, "radius") is not None:
            required = _setting(obstacles, "radius") + _setting(obstacles, "clearance")
            ax.axhline(required, color="r", ls="--", lw=1, label="controller's radius + clearance (from the centre)")
        ax.set_ylabel("ship distance (m)")
        ax.legend(fontsize=7)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("sim time (s)")
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
