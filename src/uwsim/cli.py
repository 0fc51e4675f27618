"""The ``uwsim`` command line: run, validate, list, view.

Exit codes: 0 success, 1 a run that did not complete (interrupted, diverged,
controller error), 2 bad input (scenario, arguments, existing run folder).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from .errors import ConfigError, UwsimError

DEFAULT_SCENARIO = "lauv_open_loop"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uwsim", description="Underwater vehicle simulator (MuJoCo + Fossen).")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario headless and write a run folder")
    run.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                     help=f"scenario file or shipped name (default: {DEFAULT_SCENARIO})")
    run.add_argument("--out", type=Path, help="run folder (default: runs/<scenario>-<time>)")
    run.add_argument("--duration", type=float, help="override the scenario's duration (s)")
    run.add_argument("--seed", type=int, help="override the scenario's seed")
    run.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    val = sub.add_parser("validate", help="check scenario files without running them")
    val.add_argument("files", nargs="+")
    sub.add_parser("list", help="list shipped vehicles, controllers and scenarios")
    view = sub.add_parser("view", help="open a run's Rerun recording in the Rerun viewer")
    view.add_argument("run", type=Path, help="run folder (or its run.rrd)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"run": _run, "validate": _validate, "list": _list, "view": _view}[args.command](args)
    except ConfigError as exc:
        print(f"uwsim: error: {exc}", file=sys.stderr)
        return 2
    except (UwsimError, OSError) as exc:
        print(f"uwsim: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("uwsim: interrupted", file=sys.stderr)
        return 130


def _run(args) -> int:
    from .runner import run_scenario
    from .scenario import load_scenario, resolve_scenario_path

    path = resolve_scenario_path(args.scenario)
    scenario = load_scenario(path).with_changes(duration=args.duration, seed=args.seed)
    out = args.out or Path("runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out} exists and is not a folder", field="--out")
    if out.exists() and any(out.iterdir()) and not args.overwrite:
        raise ConfigError(f"run folder already exists and is not empty: {out} (use --overwrite or another --out)",
                          field="--out")
    if args.overwrite and out.exists():
        for name in ("run.mcap", "run.rrd", "summary.json", "states.png", "commands.png", "errors.png"):
            (out / name).unlink(missing_ok=True)
    print(f"uwsim: running {scenario.name} ({scenario.vehicle}, {scenario.duration:g} s) into {out}",
          file=sys.stderr)
    summary = run_scenario(scenario, out, source=str(path), progress=not args.no_progress)
    m = summary["metrics"]
    rtf = m.get("real_time_factor")
    print(f"uwsim: {summary['status']}: {m['sim_time_s']:.2f} s simulated"
          + (f", {rtf:.1f}x real time" if rtf else "")
          + (f"; {summary['message']}" if summary["message"] else ""), file=sys.stderr)
    print(out)
    return 0 if summary["status"] == "completed" else 1


def _validate(args) -> int:
    from .scenario import load_scenario

    bad = 0
    for f in args.files:
        try:
            s = load_scenario(f)
            print(f"{f}: ok ({s.name}: {s.vehicle}, {s.duration:g} s, controller {s.control.controller})")
        except ConfigError as exc:
            print(f"uwsim: error: {exc}", file=sys.stderr)
            bad += 1
    return 2 if bad else 0


def _list(args) -> int:
    from .catalog import data_dir, vehicle_folders
    from .controllers import controller_names
    from .scenario import scenario_names

    shipped = data_dir("models")
    vehicles = [name if folder.parent == shipped else f"{name} ({folder})"
                for name, folder in sorted(vehicle_folders().items())]
    print("vehicles:    " + ", ".join(vehicles))
    print("controllers: " + ", ".join(controller_names()))
    print("scenarios:   " + ", ".join(scenario_names()))
    return 0


def _view(args) -> int:
    rrd = args.run / "run.rrd" if args.run.is_dir() else args.run
    if not rrd.is_file():
        raise ConfigError(f"no Rerun recording at {rrd}", field="run")
    import subprocess

    try:
        return subprocess.call([sys.executable, "-m", "rerun", str(rrd)], env=os.environ.copy())
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
