"""Parameter sweeps: a base scenario, the values of any of its fields, one run per point.

A sweep file (TOML)::

    scenario = "lauv_seed003"        # shipped name, or a path relative to the sweep file
    duration = 75.0                  # optional override (s)
    replicates = 1                   # seeds per point: seed, seed + 1, ...
    records = false                  # run.mcap / run.rrd / plots per run (default off)
    [grid]                           # the full product of these lists ...
    "control.settings.prediction_horizon" = [5, 10, 37]
    "control.settings.r_bar" = [10.0]
    # ... or explicit points: [[points]] tables of dotted fields (not both)

Every point is validated (the scenario loaded with its values put in) before anything
runs. The runs go to Ray (:func:`run_sweep` with ``workers`` > 1 or an ``address``) or one
after another; each writes ``runs/<id>/summary.json`` under the sweep's folder, and the
sweep writes one row per run to ``results.csv`` and ``results.parquet`` as each run ends
(the point's values, seed, status, message, wall time, every summary metric), and at the
end a plot of each seed 003 metric against each swept field. Runs with ``[navigation]`` also
give the filter's consistency per point over its replicates (``nees_consistency.json`` and
``nees.png``: the run-averaged NEES against its chi-square interval, see
:func:`nees_consistency_by_point`). A failing run is a row with its status and message; Ctrl-C stops the sweep and keeps the finished rows; ``resume``
runs only the points without a finished row.
"""

from __future__ import annotations

import copy
import csv
import itertools
import json
import math
import os
import signal
import time
import dataclasses
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..config import read_toml
from ..errors import ConfigError

SWEEP_KEYS = {"scenario", "duration", "replicates", "records", "grid", "points", "description"}
FINISHED = ("completed", "diverged", "controller_error", "error")
"""Statuses of a run that is done (a rerun would give the same); "interrupted" is not."""
PLOTTED_METRICS = ("yaw_total_deviation_rad", "fin_total_deviation_rad", "cross_track_rms_m",
                   "fin_angle_integral_rad_s", "energy_proxy_J")


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep: its id (run folder name), values by dotted field, seed."""

    id: str
    index: int
    values: dict
    seed: int


@dataclass(frozen=True)
class Sweep:
    """A read and checked sweep file: the base scenario table and its points."""

    file: Path
    scenario_path: Path
    base_table: dict
    fields: tuple[str, ...]
    points: tuple[SweepPoint, ...]
    records: bool


# ------------------------------------------------------------------ reading
def set_dotted(table: dict, field: str, value: Any) -> dict:
    """A deep copy of ``table`` with ``value`` at the dotted path ``field`` ("a.b.0.c"; an
    integer segment indexes a list, a missing table on the way is created)."""
    out = copy.deepcopy(table)
    node: Any = out
    keys = field.split(".")
    for depth, key in enumerate(keys):
        last = depth == len(keys) - 1
        if isinstance(node, list):
            if not key.isdigit() or int(key) >= len(node):
                raise ConfigError(f"'{key}' is no index of a list of {len(node)}", field=field)
            key = int(key)
        elif not isinstance(node, dict):
            raise ConfigError(f"'{'.'.join(keys[:depth])}' is a value, not a table", field=field)
        if last:
            node[key] = copy.deepcopy(value)
        else:
            if isinstance(node, dict) and key not in node:
                node[key] = {}
            node = node[key]
    return out


def _point_values(raw: dict, file: str) -> tuple[tuple[str, ...], list[dict]]:
    """The swept fields and one {field: value} per point, from [grid] or [[points]]."""
    grid, points = raw.get("grid"), raw.get("points")
    if (grid is None) == (points is None):
        raise ConfigError("expected exactly one of [grid] (a product of lists) and [[points]]", file=file,
                          field="grid")
    if grid is not None:
        if not isinstance(grid, dict) or not grid:
            raise ConfigError("expected a table of dotted fields = [values]", file=file, field="grid")
        for f, values in grid.items():
            if not isinstance(values, list) or not values:
                raise ConfigError(f"expected a non-empty list of values, found {values!r}", file=file,
                                  field=f"grid.{f}")
        fields = tuple(grid)
        return fields, [dict(zip(fields, combo)) for combo in itertools.product(*grid.values())]
    if not isinstance(points, list) or not points or not all(isinstance(p, dict) and p for p in points):
        raise ConfigError("expected a non-empty list of tables of dotted fields", file=file, field="points")
    fields = tuple(dict.fromkeys(f for p in points for f in p))
    return fields, [dict(p) for p in points]


def load_sweep(path: str | Path) -> Sweep:
    """Read a sweep file (a path, or the name of a shipped one in ``sweeps/``) and validate every point (module docstring); raises ConfigError
    naming the sweep file, the point and the field."""
    from .scenario import resolve_scenario_path, scenario_from_table

    path = Path(path)
    if not path.exists() and path.suffix != ".toml":  # a shipped sweep by name: "seed003_horizon"
        from ..catalog import data_dir

        shipped = data_dir("sweeps") / f"{path}.toml"
        path = shipped if shipped.is_file() else path
    file = str(path)
    raw = read_toml(path)
    unknown = sorted(set(raw) - SWEEP_KEYS)
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown}; expected {sorted(SWEEP_KEYS)}", file=file, field=unknown[0])
    name = raw.get("scenario")
    if not isinstance(name, str):
        raise ConfigError(f"expected a scenario name or path, found {name!r}", file=file, field="scenario")
    relative = path.parent / name
    try:
        scenario_path = resolve_scenario_path(str(relative) if relative.is_file() else name)
    except ConfigError as exc:
        raise ConfigError(exc.message, file=file, field="scenario") from exc
    replicates = raw.get("replicates", 1)
    if not isinstance(replicates, int) or isinstance(replicates, bool) or replicates < 1:
        raise ConfigError(f"expected an integer >= 1, found {replicates!r}", file=file, field="replicates")
    records = raw.get("records", False)
    if not isinstance(records, bool):
        raise ConfigError(f"expected true or false, found {records!r}", file=file, field="records")
    base = read_toml(scenario_path)
    if "duration" in raw:
        base = set_dotted(base, "duration", raw["duration"])
    fields, values = _point_values(raw, file)
    base_seed = base.get("seed", 0) if isinstance(base.get("seed", 0), int) else 0
    points = []
    for i, point in enumerate(values):
        for r in range(replicates):
            seed = base_seed + r
            table = _point_table(base, point, seed, records, file, i)
            try:
                scenario_from_table(table, scenario_path)
            except ConfigError as exc:
                raise ConfigError(f"{exc}", file=file, field=f"point {i} {_describe(point)}") from None
            points.append(SweepPoint(id=f"p{i:03d}_s{seed}", index=i, values=point, seed=seed))
    return Sweep(path, scenario_path, base, fields, tuple(points), records)


def _describe(point: dict) -> str:
    return "(" + ", ".join(f"{k} = {v!r}" for k, v in point.items()) + ")"


def _point_table(base: dict, point: dict, seed: int, records: bool, file: str, index: int) -> dict:
    """The scenario table of one run: the point's values, the seed, records on or off."""
    table = base
    for field, value in point.items():
        try:
            table = set_dotted(table, field, value)
        except ConfigError as exc:
            raise ConfigError(exc.message, file=file, field=f"point {index}: {field}") from None
    table = set_dotted(table, "seed", seed)
    for kind in ("mcap", "rrd", "plots"):
        table = set_dotted(table, f"outputs.{kind}", records and table.get("outputs", {}).get(kind, True))
    return table


# ------------------------------------------------------------------ one run
def run_point(table: dict, scenario_path: str, out_dir: str) -> dict:
    """Run one point's scenario table into ``out_dir``; its summary (a failure as a summary
    with status "error" and the message). Runs in a Ray worker or in this process."""
    from .runner import run_scenario
    from .scenario import scenario_from_table

    t0 = time.perf_counter()
    try:
        scenario = scenario_from_table(table, Path(scenario_path))
        summary = run_scenario(scenario, Path(out_dir), source=scenario_path, progress=False)
    except Exception as exc:  # a point that cannot run is a row, not the end of the sweep
        summary = {"status": "error", "message": f"{type(exc).__name__}: {exc}", "metrics": {}}
    summary["sweep_wall_time_s"] = time.perf_counter() - t0
    return summary


def flatten(d: dict, prefix: str = "") -> dict:
    """Nested dicts and lists as one level of dotted keys ("metrics.waypoint_times_s.0")."""
    out = {}
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        key = f"{prefix}{k}"
        if isinstance(v, (dict, list, tuple)):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def result_row(point: SweepPoint, summary: dict) -> dict:
    """A table row: id, the point's values, seed, status, message, wall time, the metrics."""
    row = {"id": point.id, **point.values, "seed": point.seed, "status": summary.get("status"),
           "message": summary.get("message", ""), "point_wall_time_s": summary.get("sweep_wall_time_s")}
    metrics = {k: v for k, v in summary.get("metrics", {}).items()
               if k not in ("final_eta", "final_euler_deg", "final_roll_pitch_deg")}
    row.update(flatten(metrics))
    return row


# ------------------------------------------------------------------ the table
def write_table(rows: list[dict], out: Path) -> None:
    """results.csv and results.parquet (through temporary files and renames)."""
    columns = list(dict.fromkeys(k for r in rows for k in r))
    tmp = out / "results.csv.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    os.replace(tmp, out / "results.csv")
    import pyarrow as pa
    import pyarrow.parquet as pq

    data = {c: [r.get(c) for r in rows] for c in columns}
    arrays = {}
    for c, vals in data.items():
        try:
            arrays[c] = pa.array(vals)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed kinds in a column: as text
            arrays[c] = pa.array([None if v is None else str(v) for v in vals])
    pq.write_table(pa.table(arrays), out / "results.parquet.tmp")
    os.replace(out / "results.parquet.tmp", out / "results.parquet")


def read_finished(out: Path) -> dict[str, dict]:
    """Rows of an earlier sweep into ``out`` whose runs finished, by id (results.json)."""
    path = out / "results.json"
    if not path.is_file():
        return {}
    rows = json.loads(path.read_text())
    return {r["id"]: r for r in rows if r.get("status") in FINISHED}


def _save(rows_by_id: dict[str, dict], sweep: Sweep, out: Path) -> list[dict]:
    order = {p.id: i for i, p in enumerate(sweep.points)}
    rows = sorted(rows_by_id.values(), key=lambda r: order.get(r["id"], len(order)))
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(rows, indent=1, default=str, allow_nan=True))
    os.replace(tmp, out / "results.json")
    write_table(rows, out)
    return rows


# ------------------------------------------------------------------ executors
class _Sequential:
    """Runs the points one after another in this process."""

    def __init__(self, jobs):
        self.jobs = list(jobs)

    def results(self):
        for point, args in self.jobs:
            summary = run_point(*args)
            yield point, summary
            if summary.get("status") == "interrupted":  # Ctrl-C inside a run: the run said so
                raise KeyboardInterrupt

    def cancel(self):
        pass


class _Ray:
    """Runs the points as Ray tasks (one CPU each), results as they finish."""

    def __init__(self, jobs, workers: int | None, address: str | None):
        try:
            import ray
        except ImportError:
            raise ConfigError("Ray is not installed: pip install 'uwsim[sweep]' (or use --workers 1)",
                              field="--workers") from None
        self.ray = ray
        import uwsim

        src = str(Path(uwsim.__file__).resolve().parents[1])
        path = os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH", "")) if p)
        env = {"PYTHONPATH": path, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        self.started = not ray.is_initialized()
        if self.started:
            kw = dict(address=address) if address else dict(num_cpus=workers or os.cpu_count() or 1)
            ray.init(**kw, include_dashboard=False, log_to_driver=False, logging_level="ERROR",
                     runtime_env={"env_vars": env})
        task = ray.remote(num_cpus=1, max_retries=0)(run_point)
        self.refs = {task.remote(*args): point for point, args in jobs}

    def results(self):
        pending = list(self.refs)
        while pending:
            done, pending = self.ray.wait(pending, num_returns=1)
            ref = done[0]
            try:
                summary = self.ray.get(ref)
            except Exception as exc:  # a worker that died: the point's row says so
                summary = {"status": "error", "message": f"{type(exc).__name__}: {exc}", "metrics": {}}
            yield self.refs.pop(ref), summary

    def cancel(self):
        for ref in list(self.refs):
            self.ray.cancel(ref, force=True)
        if self.started:
            self.ray.shutdown()


@dataclass
class SweepResult:
    """What :func:`run_sweep` did: the rows (finished ones, in point order), the folder,
    whether it was interrupted, and the plots written."""

    rows: list[dict]
    out_dir: Path
    interrupted: bool
    plots: list[Path]
    nees: list[dict] = dataclasses.field(default_factory=list)


def run_sweep(sweep: str | Path | Sweep, out_dir: str | Path, *, workers: int | None = None,
              address: str | None = None, resume: bool = False, progress: bool = True,
              records: bool | None = None) -> SweepResult:
    """Run a sweep into ``out_dir`` (module docstring). ``workers``: 1 runs the points in this
    process; more (default: one per core) or an ``address`` of a Ray cluster runs them on Ray.
    ``resume``: keep the finished rows in ``out_dir`` and run only the other points.
    ``records``: override the sweep file's ``records``."""
    sweep = sweep if isinstance(sweep, Sweep) else load_sweep(sweep)
    if records is not None:
        sweep = replace(sweep, records=records)
    if workers is not None and workers < 1:
        raise ConfigError(f"must be >= 1, found {workers}", field="--workers")
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()) and not resume:
        raise ConfigError(f"{out} is not empty; use --resume to carry on a sweep there, or another --out",
                          field="--out")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    rows_by_id = read_finished(out) if resume else {}
    todo = [p for p in sweep.points if p.id not in rows_by_id]
    jobs = [(p, (_point_table(sweep.base_table, p.values, p.seed, sweep.records, str(sweep.file), p.index),
                 str(sweep.scenario_path), str(out / "runs" / p.id))) for p in todo]
    use_ray = address is not None or (workers or os.cpu_count() or 1) > 1
    bar = _bar(len(sweep.points), len(sweep.points) - len(todo), progress)
    interrupted = False
    executor = None
    previous = signal.getsignal(signal.SIGINT)
    try:
        if previous is signal.SIG_IGN:  # a caller that ignores SIGINT (uwsim's cli between commands)
            signal.signal(signal.SIGINT, signal.default_int_handler)
        executor = _Ray(jobs, workers, address) if use_ray and jobs else _Sequential(jobs)
        for point, summary in executor.results():
            if summary.get("status") in FINISHED:
                rows_by_id[point.id] = result_row(point, summary)
                _save(rows_by_id, sweep, out)
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
        if executor is not None:
            executor.cancel()
            executor = None
    finally:
        if isinstance(executor, _Ray):
            executor.cancel()
        if bar is not None:
            bar.close()
        signal.signal(signal.SIGINT, previous)
    rows = _save(rows_by_id, sweep, out)
    plots, nees = [], []
    if not interrupted:
        plots = write_sweep_plots(rows, sweep.fields, out)
        nees = nees_consistency_by_point(rows, sweep, out)
        if nees:
            from ..navigation.plots import write_nees_plot

            plots.append(write_nees_plot(out, nees))
    return SweepResult(rows, out, interrupted, plots, nees)


def nees_consistency_by_point(rows: list[dict], sweep: Sweep, out: Path) -> list[dict]:
    """For each point whose completed runs recorded a NEES series (``navigation_nees`` in their
    summary.json), the run-averaged NEES test over its replicates
    (:func:`uwsim.navigation.metrics.nees_consistency`: R runs, chi2 with R * NEES_DOF dof), with the
    point's values and the run-averaged series; written to ``nees_consistency.json``. [] when no
    run has navigation."""
    from ..navigation.metrics import nees_consistency

    done = {r["id"] for r in rows if r.get("status") == "completed"}
    by_point: dict[int, list[dict]] = {}
    for p in sweep.points:
        summary_path = out / "runs" / p.id / "summary.json"
        if p.id in done and summary_path.is_file():
            series = json.loads(summary_path.read_text()).get("navigation_nees")
            if series is not None:
                by_point.setdefault(p.index, []).append(series)
    results = []
    for index, runs in sorted(by_point.items()):
        nees = [[math.nan if v is None else v for v in r["nees"]] for r in runs]
        values = next(p.values for p in sweep.points if p.index == index)
        results.append({"point": index, "values": values, **nees_consistency(nees, runs[0]["t"])})
    if results:
        tmp = out / "nees_consistency.json.tmp"
        tmp.write_text(json.dumps(results, indent=1, default=str, allow_nan=False))
        os.replace(tmp, out / "nees_consistency.json")
    return results


def _bar(total: int, done: int, enabled: bool):
    """A progress bar over the points with the time left (tqdm's estimate), or None."""
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="run", desc="sweep", smoothing=0.0)


# ------------------------------------------------------------------ plots
def _hashable(value):
    """A swept value as a dict key: a list or table (e.g. a list of windows) as its JSON text."""
    return json.dumps(value) if isinstance(value, (list, dict)) else value


def metric_series(rows: list[dict], field: str, metric: str, others: tuple[str, ...]):
    """{values of the other fields (lists as JSON text): (x, mean of metric over replicates)}
    over the completed rows with a finite metric, x sorted."""
    groups: dict[tuple, dict] = {}
    for r in rows:
        y = r.get(metric)
        if r.get("status") != "completed" or not isinstance(y, (int, float)) or not math.isfinite(y):
            continue
        key = tuple((o, _hashable(r.get(o))) for o in others)
        groups.setdefault(key, {}).setdefault(r[field], []).append(float(y))
    return {k: (sorted(v), [sum(v[x]) / len(v[x]) for x in sorted(v)]) for k, v in groups.items()}


def write_sweep_plots(rows: list[dict], fields: tuple[str, ...], out: Path) -> list[Path]:
    """One PNG per numeric swept field: each seed 003 metric against it (one line per
    combination of the other fields, replicates averaged)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for field in fields:
        if not all(isinstance(r.get(field), (int, float)) for r in rows if field in r):
            continue
        others = tuple(f for f in fields if f != field)
        fig, axes = plt.subplots(len(PLOTTED_METRICS), 1, figsize=(6, 2.0 * len(PLOTTED_METRICS)), sharex=True)
        for ax, metric in zip(axes, PLOTTED_METRICS):
            for key, (x, y) in metric_series(rows, field, metric, others).items():
                ax.plot(x, y, "o-", label=", ".join(f"{k.split('.')[-1]}={v}" for k, v in key) or None)
            ax.set_ylabel(metric, fontsize=7)
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel(field)
        if others:
            axes[0].legend(fontsize=6)
        fig.tight_layout()
        path = out / f"plot_{field.split('.')[-1]}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        written.append(path)
    return written
