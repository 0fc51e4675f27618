"""PNG plots of a run (matplotlib, headless), one unit per axis, angles wrapped, in degrees.

- ``path.png``: top-down path (east right, north up, equal scales) with the waypoints and
  their acceptance circles, obstacles, ship lanes and the ships' hulls at a few times;
- ``states.png``: each controlled state against the reference the controller recorded
  (position, depth, surge, roll, pitch, heading; a torpedo's position against the current
  waypoint, since it steers a course to it); without records, the set-point or waypoints;
- ``actuators.png``: each actuator's command against its output, with its limits and the
  scenario's faults;
- ``commands.png``: body velocity and applied wrench, one component per axis;
- ``errors.png``: distance to the current waypoint, heading error (against the controller's
  heading reference: a holonomic vehicle's waypoint heading, a torpedo's line of sight), solver time and, with
  ships, the clearance to each against the controller's required clearance.

The actuator and controller series come from the run's ``run.mcap`` (closed before the
plots are drawn); without it those plots say so.
"""

from __future__ import annotations

import gc
import math
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import AutoLocator
from matplotlib.transforms import ScaledTranslation
from PIL import Image

from ..dynamics.frames import wrap_angle


def write_plots(out_dir: Path, rows: list, targets: list, scenario=None) -> list[Path]:
    """Write the plots from (t, eta, nu, wrench) rows, the run's targets and (optionally) its scenario."""
    if not rows:
        return []
    out_dir = Path(out_dir)
    with _collector_paused():
        run = _Series(rows, targets, scenario, out_dir / "run.mcap")
        return [_path_plot(run, out_dir / "path.png"), _states_plot(run, out_dir / "states.png"),
                _actuators_plot(run, out_dir / "actuators.png"), _commands_plot(run, out_dir / "commands.png"),
                _errors_plot(run, out_dir / "errors.png")]


@contextmanager
def _collector_paused():
    """No garbage collection while the records are read and the figures built and drawn: their
    many thousand objects (matplotlib's artists above all) set off collections, at least one a
    full walk over the whole process's objects (the run's model, controller and records), the
    largest cost of the drawing after the artists themselves; the figures' reference cycles go at
    the first collection after."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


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
        a = self.actuators
        held = _held(self.t, a["t_ctrl"], a["reference"]) if a is not None else None
        self.reference_eta = None if held is None else held[:, :6]  # (K, 6) the controller's, NED m, rad
        self.reference_surge = None if held is None or np.isnan(held[:, 6]).all() else held[:, 6]
        self.faults = {f.actuator: f.time for f in scenario.faults} if scenario is not None else {}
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
    from .records_read import read_messages

    out = {"t": [], "command": [], "actual": [], "names": (), "t_ctrl": [], "solve_ms": [], "status": [],
           "reference": []}
    try:
        for topic, log_time, data in read_messages(path, topics=["/uwsim/actuators", "/uwsim/controller"]):
            if topic == "/uwsim/actuators":
                out["names"] = tuple(data["names"])
                out["t"].append(data.get("t", log_time * 1e-9))  # sim time (older runs: the stamp)
                out["command"].append(data["command"])
                out["actual"].append(data["actual"])
            else:
                out["t_ctrl"].append(data.get("t", log_time * 1e-9))
                out["solve_ms"].append(1e3 * (data["solve_time"] or 0.0))
                out["status"].append(data["status"])
                out["reference"].append(_recorded_reference(data.get("extra") or {}))
    except Exception:  # an unreadable record: the other plots still get drawn
        return None
    return out


def _recorded_reference(extra: dict) -> list | None:
    """The controller's reference of one step as [eta (6), surge (m/s) or nan], or None.

    PID and MPC controllers record their 12-state reference (``extra.reference``), plan
    playback its pose (``extra.reference_eta``); open loop and the point mass record none.
    """
    ref = extra.get("reference")
    if isinstance(ref, list) and len(ref) == 12:
        return [float(v) for v in ref[:7]]
    ref = extra.get("reference_eta")
    if isinstance(ref, list) and len(ref) == 6:
        return [float(v) for v in ref] + [math.nan]
    return None


def _held(t_rows: np.ndarray, t_steps: list, values: list) -> np.ndarray | None:
    """Per-step values (None where a step has none) held from each step to the next, at t_rows."""
    if not values or any(v is None for v in values):
        return None
    k = np.clip(np.searchsorted(np.asarray(t_steps), t_rows + 1e-9, side="right") - 1, 0, len(values) - 1)
    return np.asarray(values, dtype=float)[k]


def _envelope(t, y, columns: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) cut to about 2 ``columns`` points: the samples in runs of equal length (about
    len / ``columns``), each run keeping its minimum and its maximum in time order. Drawn on an
    axes of fewer pixel columns the line covers the same pixels, peaks included (a 30 min run's
    actuator series has 36000 samples a line); a run holding a NaN also keeps its first NaN, so
    a gap of any length stays a gap (at most 3 points a run then).
    For lines only: a scatter thinned so would lose its density.
    Series of up to 2 ``columns`` samples come back as they are."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    n = len(t)
    if n <= 2 * columns:
        return t, y
    run = -(-n // columns)
    runs = np.full(-(-n // run) * run, np.nan)
    runs[:n] = y
    runs = runs.reshape(-1, run)
    start = np.arange(len(runs)) * run
    nan = np.isnan(runs)
    lo = start + np.argmin(np.where(nan, np.inf, runs), axis=1)
    hi = start + np.argmax(np.where(nan, -np.inf, runs), axis=1)
    gap = (start + np.argmax(nan, axis=1))[nan.any(axis=1)]
    keep = np.unique(np.concatenate([lo, hi, gap]))  # sorted: each run's extremes in time order
    keep = keep[keep < n]  # not the padding of the last run
    return t[keep], y[keep]


def _plot_cut(ax, t, y, *fmt, **style) -> list:
    """``ax.plot`` of (t, y) cut by :func:`_envelope`, with the format string and line style as given."""
    return ax.plot(*_envelope(t, y), *fmt, **style)


# ----------------------------------------------------------------- plots
# The page's margins and gaps (inches), what matplotlib's tight_layout gave these figures: room
# for y tick labels of up to 6 characters and the axis label on the left, the title on top, the
# time axis below, the right column's labels between columns, and the hidden shared time ticks
# between rows. Fixed, so that drawing a figure does not lay out every tick label twice.
_MARGIN_IN = {"left": 0.85, "right": 0.2, "top": 0.5, "bottom": 0.6, "column_gap": 0.95, "row_gap": 0.25}
_DPI = 90  # the PNGs' pixels per inch
# Where matplotlib places an x axis label below a row of tick labels, from the axes' bottom to the
# label's top (points): tick 3.5, pad 3.5, the tick labels' 10 and the label pad 4. Fixed, so that
# no draw measures the tick labels again to place it.
_X_LABEL_BELOW_PT = 21.0


def _figure(n_rows: int, n_cols: int, title: str, height_per_row: float = 2.1, **kw):
    """A figure on its own Agg canvas (not pyplot's: nothing to register or close) and its axes grid."""
    width_in, height_in = 6 * n_cols, height_per_row * n_rows + 0.8
    fig = Figure(figsize=(width_in, height_in), dpi=_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, n_cols, squeeze=False,
                        gridspec_kw=_grid_fractions(n_rows, n_cols, width_in, height_in), **kw)
    below = ScaledTranslation(0.0, -_X_LABEL_BELOW_PT / 72, fig.dpi_scale_trans)
    for ax in axes.ravel():
        ax.xaxis.set_major_locator(_InViewLocator())
        ax.yaxis.set_major_locator(_InViewLocator())
        ax.xaxis.set_label_coords(0.5, 0.0, transform=ax.transAxes + below)  # not placed at each draw
    fig.suptitle(title)
    return fig, axes


class _InViewLocator(AutoLocator):
    """matplotlib's default tick locator without the ticks it places beyond the axis's view
    limits (one or two an axis, never drawn but each built as a tick, the costliest object of a
    plot): the same ticks drawn, a fifth fewer built."""

    def __call__(self):
        lo, hi = sorted(self.axis.get_view_interval())
        slack = 1e-9 * (hi - lo)  # wider than the round-off matplotlib allows a drawn tick
        locs = np.asarray(super().__call__())
        return locs[(locs >= lo - slack) & (locs <= hi + slack)]


def _grid_fractions(n_rows: int, n_cols: int, width_in: float, height_in: float) -> dict:
    """subplots_adjust's figure fractions for the margins of _MARGIN_IN on a figure of this size
    (wspace and hspace are fractions of the mean axes width and height)."""
    m = _MARGIN_IN
    axes_w = (width_in - m["left"] - m["right"] - (n_cols - 1) * m["column_gap"]) / n_cols
    axes_h = (height_in - m["top"] - m["bottom"] - (n_rows - 1) * m["row_gap"]) / n_rows
    return {"left": m["left"] / width_in, "right": 1 - m["right"] / width_in, "top": 1 - m["top"] / height_in,
            "bottom": m["bottom"] / height_in, "wspace": m["column_gap"] / axes_w, "hspace": m["row_gap"] / axes_h}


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
        ax.plot(ship.lane_ne[:, 1], ship.lane_ne[:, 0], ":", color="C3", label="ship lane" if j == 0 else None)
        for k, t in enumerate(np.linspace(run.t[0], run.t[-1], 4)):
            p_n, psi = ship.pose_at(t)
            ax.add_patch(mpatches.Polygon(ship_outline_en(ship, p_n, psi), closed=True, color="C3", alpha=0.35,
                                          label="ship hull at the times marked" if j == k == 0 else None))
            ax.annotate(f"{t:.0f} s", (p_n[1], p_n[0]), textcoords="offset points", xytext=(0, 3 + 2 * ship.beam),
                        fontsize=7, color="C3", ha="center")
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def ship_outline_en(ship, p_n, psi: float) -> np.ndarray:
    """(5, 2) east-north corners of a ship's hull seen from above: a box of its length and beam
    with a pointed bow, at position p_n (NED, m) and heading psi (rad)."""
    half_l, half_b = ship.length / 2, ship.beam / 2
    bow = half_l - min(half_b, half_l / 3)
    body = np.array([[-half_l, -half_b], [bow, -half_b], [half_l, 0.0], [bow, half_b], [-half_l, half_b]])  # fwd, stbd
    c, s = math.cos(psi), math.sin(psi)
    north = p_n[0] + c * body[:, 0] - s * body[:, 1]
    east = p_n[1] + s * body[:, 0] + c * body[:, 1]
    return np.column_stack([east, north])


def _reference_position(run: _Series) -> tuple[np.ndarray | None, str]:
    """(K, 3) NED reference position over time and its legend label.

    The controller's recorded reference where it steers the position; where it steers a course
    (LAUV: its north and east are the vehicle's own), the current waypoint; without records,
    the set-point or the current waypoint.
    """
    waypoints = np.array([run.targets[k].position_n for k in run.target_index]) if run.targets else None
    ref = run.reference_eta
    if ref is not None and not _mirrors_state(run, ref[:, :2], run.eta[:, :2]):
        return ref[:, :3], "reference"
    if ref is not None and waypoints is not None:
        return np.column_stack([waypoints[:, :2], ref[:, 2]]), "current waypoint (course steered to it)"
    if _setting(run.settings, "follow_targets") is False and _setting(run.settings, "position") is not None:
        return np.tile(np.array(_setting(run.settings, "position"), dtype=float), (len(run.t), 1)), "set-point"
    return waypoints, "current waypoint"


def _mirrors_state(run: _Series, ref: np.ndarray, state: np.ndarray) -> bool:
    """Whether a recorded reference is the measured state itself (not steered) at nearly every
    control step (the last record's state may come after its step)."""
    rows = np.clip(np.searchsorted(run.t, np.asarray(run.actuators["t_ctrl"]) - 1e-9), 0, len(run.t) - 1)
    same = np.all(np.abs(ref[rows] - state[rows]) <= 1e-6, axis=1)
    return bool(np.mean(same) >= 0.9)


def _states_plot(run: _Series, path: Path) -> Path:
    fig, axes = _figure(4, 2, "controlled states (solid) and the controller's references (dashed)", sharex=True)
    ref, ref_label = _reference_position(run)
    for i, (label, ax) in enumerate(zip(["north x (m)", "east y (m)", "depth z (m)"], axes[:3, 0])):
        _plot_cut(ax, run.t, run.eta[:, i])
        values = run.eta[:, i]
        if ref is not None:
            _plot_cut(ax, run.t, ref[:, i], "k--", lw=1, label=ref_label if i < 2 else "depth reference")
            values = np.concatenate([values, ref[:, i]])
        ax.set_ylabel(label)
        _pad_flat_axis(ax, values, 0.5)
    axes[2, 0].invert_yaxis()
    _speed_panel(run, axes[3, 0])
    euler_ref = _euler_reference(run)
    for i, (label, ax) in enumerate(zip(["roll (deg)", "pitch (deg)", "heading (deg)"], axes[:3, 1])):
        state = np.degrees(wrap_angle(run.eta[:, 3 + i]))
        ax.plot(run.t, state, ".", ms=1.5)
        series = [state]
        if euler_ref[i] is not None:
            ax.plot(run.t, np.degrees(wrap_angle(euler_ref[i])), "k.", ms=1, label="reference")
            series.append(np.degrees(wrap_angle(euler_ref[i])))
        ax.set_ylabel(label)
        _angle_axis(ax, np.concatenate(series), 2.0)
    _plot_cut(axes[3, 1], run.t, np.degrees(run.nu[:, 5]))
    axes[3, 1].set_ylabel("yaw rate r (deg/s)")
    _pad_flat_axis(axes[3, 1], np.degrees(run.nu[:, 5]), 0.5)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("sim time (s)")
    return _save(fig, path)


def _speed_panel(run: _Series, ax) -> None:
    _plot_cut(ax, run.t, run.nu[:, 0], label="surge u")
    _plot_cut(ax, run.t, np.linalg.norm(run.nu[:, :3], axis=1), alpha=0.6, label="|v|")
    if run.reference_surge is not None:
        _plot_cut(ax, run.t, run.reference_surge, "k--", lw=1, label="surge reference")
    elif _setting(run.settings, "speed") is not None:
        ax.axhline(_setting(run.settings, "speed"), color="k", ls="--", lw=1, label="speed set-point")
    ax.set_ylabel("speed (m/s)")
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")


def _euler_reference(run: _Series) -> list:
    """Roll, pitch and heading references (rad) over time, each None where there is none.

    The controller's recorded reference; without records, the set-point (``euler_deg``) or,
    for the heading, the waypoints' headings where each has one (never the bearing to a
    waypoint: a holonomic vehicle holds its waypoint's heading whatever the bearing).
    """
    if run.reference_eta is not None:
        return [run.reference_eta[:, 3 + i] for i in range(3)]
    euler = _setting(run.settings, "euler_deg")
    out = [None if euler is None else np.full(len(run.t), math.radians(euler[i])) for i in range(3)]
    if run.targets and _setting(run.settings, "follow_targets") is not False:
        headings = [run.targets[k].heading for k in run.target_index]
        out[2] = None if any(h is None for h in headings) else np.array(headings, dtype=float)
    return out


def _pad_flat_axis(ax, values: np.ndarray, half_span: float) -> None:
    """An axis spans at least +-half_span about the values, in plain numbers
    (no offset such as +1.099e1 over ticks of -0.01..0.01)."""
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    if hi - lo < 2 * half_span:
        mid = (lo + hi) / 2
        ax.set_ylim(mid - half_span, mid + half_span)


def _angle_axis(ax, values_deg: np.ndarray, half_span: float) -> None:
    """A wrapped angle's axis: -180..180 in steps of 90 when the values wrap or span most of a
    turn, else fitted to the values (at least +-half_span)."""
    lo, hi = float(np.nanmin(values_deg)), float(np.nanmax(values_deg))
    if hi - lo > 200.0:
        ax.set_ylim(-185, 185)
        ax.set_yticks([-180, -90, 0, 90, 180])
    else:
        _pad_flat_axis(ax, values_deg, half_span)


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
    if run.scenario is not None and run.scenario.vehicle == "pointmass":
        from ..plant.pointmass import INPUT_NAMES

        return {name: ("m/s", 1.0, None) for name in INPUT_NAMES}
    if acts is not None:
        for th in acts.thrusters:
            unit = "rad/s" if th.type == "rotor" else "N"
            out[th.name] = (unit, 1.0, (th.command_min, th.command_max))
        for fin in acts.fins:
            out[fin.name] = ("deg", math.degrees(1.0), (-fin.angle_limit, fin.angle_limit))
    return out


def _idle_actuators_note(run: _Series) -> str | None:
    """Why actuators.png has no actuator curves to draw, or None when it has."""
    a = run.actuators
    if a is None or not a["names"]:
        return "no actuator records (run.mcap off, or a vehicle without actuators)"
    if np.any(np.array(a["command"], dtype=float)) or np.any(np.array(a["actual"], dtype=float)):
        return None
    if run.scenario is not None and run.scenario.control.allocator == "none":
        return ('[control] allocator = "none": the controller\'s body wrench is applied to the body\n'
                "directly and the actuators stay idle (the wrench: commands.png)")
    return "every actuator command and output is zero over the run"


def _actuators_plot(run: _Series, path: Path) -> Path:
    a, note = run.actuators, _idle_actuators_note(run)
    if note is not None:
        fig, axes = _figure(1, 1, "actuators")
        axes[0, 0].set_axis_off()
        fig.text(0.5, 0.5, note, ha="center", va="center")  # centred on the page: no axes, no margins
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
        _plot_cut(ax, t, scale * act[:, j], label="output")
        _plot_cut(ax, t, scale * cmd[:, j], "--", lw=1, label="command")
        if limits is not None:
            for lim in limits:
                ax.axhline(scale * lim, color="0.6", lw=1)
        if name in run.faults:
            ax.axvspan(run.faults[name], t[-1], color="r", alpha=0.08, label="failed (scenario fault)")
            ax.legend(fontsize=7, loc="upper right")
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(alpha=0.3)
    axes.ravel()[0].legend(fontsize=7, loc="best")
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    for column in range(n_cols):  # the lowest drawn plot of each column carries the time axis
        lowest = axes[(len(names) - 1 - column) // n_cols, column] if len(names) > column else axes[-1, column]
        lowest.xaxis.set_tick_params(labelbottom=True)
        lowest.set_xlabel("sim time (s)")
    return _save(fig, path)


def _commands_plot(run: _Series, path: Path) -> Path:
    fig, axes = _figure(6, 2, "body velocity (FRD, left) and applied wrench (body + actuators, right)",
                        height_per_row=1.5, sharex=True)
    v_labels = ["u (m/s)", "v (m/s)", "w (m/s)", "p (deg/s)", "q (deg/s)", "r (deg/s)"]
    w_labels = ["X (N)", "Y (N)", "Z (N)", "K (N m)", "M (N m)", "N (N m)"]
    for i in range(6):
        v = run.nu[:, i] if i < 3 else np.degrees(run.nu[:, i])
        _plot_cut(axes[i, 0], run.t, v)
        axes[i, 0].set_ylabel(v_labels[i])
        _pad_flat_axis(axes[i, 0], v, 0.01 if i < 3 else 0.1)  # round-off (1e-17 m/s) drawn flat, not as noise
        _plot_cut(axes[i, 1], run.t, run.wrench[:, i], color="C1")
        axes[i, 1].set_ylabel(w_labels[i])
        _pad_flat_axis(axes[i, 1], run.wrench[:, i], 0.1 if i < 3 else 0.01)
        for ax in axes[i]:
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("sim time (s)")
    return _save(fig, path)


def _plain_log_ticks(ax) -> None:
    """A log axis labelled 0.01, 0.1, 1, 10 (not 10^-2 ... or 6x10^1)."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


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


def _heading_error_panel(run: _Series, ax) -> None:
    """Heading minus its reference (the controller's: the waypoint's heading for a holonomic
    vehicle, the line of sight for a torpedo), wrapped, in degrees."""
    heading_ref = _euler_reference(run)[2]
    ax.set_ylabel("heading error (deg)")
    note = None
    if heading_ref is None:
        note = "no heading reference (open loop, or a controller that records none)"
    elif _heading_left_free(run):
        note = ("heading not steered: the controller's reference is the vehicle's own heading\n"
                "(a waypoint without heading_deg)")
    if note is not None:
        ax.text(0.5, 0.5, note, ha="center", va="center", transform=ax.transAxes, fontsize=8)
        return
    error = np.degrees(wrap_angle(run.eta[:, 5] - heading_ref))
    _plot_cut(ax, run.t, error, label="heading - reference")
    ax.axhline(0.0, color="k", ls="--", lw=1)
    _angle_axis(ax, error, 5.0)


def _heading_left_free(run: _Series) -> bool:
    """Whether the recorded heading reference is the vehicle's heading as it turns (a pose
    controller given a waypoint without a heading): an error of zero that means nothing."""
    if run.reference_eta is None or np.ptp(run.eta[:, 5]) < 1e-3:
        return False
    return _mirrors_state(run, run.reference_eta[:, 5:6], run.eta[:, 5:6])


def _errors_plot(run: _Series, path: Path) -> Path:
    n_rows = 3 + (1 if run.ships else 0)
    fig, axes = _figure(n_rows, 1, "errors and controller", sharex=True)
    ax = axes[0, 0]
    if run.targets:
        goal = np.array([run.targets[k].position_n for k in run.target_index])
        _plot_cut(ax, run.t, np.linalg.norm(run.eta[:, :3] - goal, axis=1), label="distance to the current waypoint")
        _plot_cut(ax, run.t, [run.targets[k].tolerance for k in run.target_index], "k--", lw=1, label="its tolerance")
        for k in np.flatnonzero(np.diff(run.target_index)):
            ax.axvline(run.t[k + 1], color="C2", lw=0.8)
        ax.legend(fontsize=7, loc="upper right")
    else:
        ax.text(0.5, 0.5, "no waypoints in this scenario", ha="center", va="center", transform=ax.transAxes,
                fontsize=8)
    ax.set_ylabel("distance (m)")
    _heading_error_panel(run, axes[1, 0])
    a = run.actuators
    if a is not None and a["t_ctrl"]:
        axes[2, 0].plot(a["t_ctrl"], a["solve_ms"], ".", ms=2)  # every point: a cloud's density is its message
        bad = [i for i, s in enumerate(a["status"]) if s not in ("ok", "optimal")]
        if bad:
            axes[2, 0].plot(np.array(a["t_ctrl"])[bad], np.array(a["solve_ms"])[bad], "rx", label="fallback")
            axes[2, 0].legend(fontsize=7)
        axes[2, 0].set_yscale("log")
        _plain_log_ticks(axes[2, 0])
    axes[2, 0].set_ylabel("solve time (ms)")
    if run.ships:
        ax = axes[3, 0]
        for ship in run.ships:
            _plot_cut(ax, run.t, _ship_clearance(run, ship), label=f"to {ship.name}'s hull outline")
            centre = [np.linalg.norm(run.eta[i, :2] - ship.pose_at(t)[0][:2]) for i, t in enumerate(run.t)]
            _plot_cut(ax, run.t, centre, label=f"to {ship.name}'s centre")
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
    """The figure drawn once and written as an RGB PNG (a plot is opaque: no alpha channel to
    encode) at zlib level 1: the size of matplotlib's RGBA PNG at level 6, in 60 % of its time."""
    fig.canvas.draw()
    rgba = fig.canvas.buffer_rgba()
    Image.frombuffer("RGBA", (rgba.shape[1], rgba.shape[0]), rgba, "raw", "RGBA", 0, 1).convert("RGB").save(
        path, format="png", compress_level=1)
    return path
