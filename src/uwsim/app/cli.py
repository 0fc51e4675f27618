"""The ``uwsim`` command line: run, sweep, validate, list, view, repair.

Exit codes, one per outcome:

- 0: success (``run``: status ``completed``, even if a signal came after the
  simulation ended: the records were still finished; ``repair``: records repaired
  or nothing to repair);
- 1: a run that failed (status ``diverged``, ``controller_error`` or ``error``,
  a record file or ``summary.json`` that could not be written, e.g. a full disk);
- 2: bad input: a scenario, an argument, an ``--out`` that exists and is not
  empty, is claimed by another run (of two runs started into one folder, one
  gets it), holds a killed run, or cannot be written;
- 130: a run stopped by SIGINT (Ctrl-C), status ``interrupted``;
- 143: a run stopped by SIGTERM, status ``interrupted`` (``stopped_by``: ``SIGTERM``).

Either signal stops the run at its next control step (or within 1000 physics
steps); a second one inside a controller call that has not returned stops it
there; every further signal is noted in ``summary.json`` and never cuts the
close of the records, the plots or the summary short.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path

from ..errors import ConfigError, UwsimError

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
    run.add_argument("--no-plots", action="store_true",
                     help="skip the PNG plots (most of a short recorded run's time; run.rrd holds the same series)")
    run.add_argument("--video", action="store_true", help="also write run.mp4 (see 'uwsim render')")
    _video_options(run)
    sweep = sub.add_parser("sweep", help="run a parameter sweep (a sweep file) on Ray or one run after another")
    sweep.add_argument("sweep", type=Path, help="sweep file (TOML: scenario, [grid] or [[points]])")
    sweep.add_argument("--out", type=Path, help="sweep folder (default: sweeps_out/<file>-<time>)")
    sweep.add_argument("--workers", type=int, help="parallel runs (default: one per core; 1: no Ray)")
    sweep.add_argument("--address", help="address of a running Ray cluster")
    sweep.add_argument("--resume", action="store_true", help="carry on a sweep in --out: run only unfinished points")
    sweep.add_argument("--records", action="store_true", help="write run.mcap, run.rrd and plots for every run")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    val = sub.add_parser("validate", help="check scenario files without running them")
    val.add_argument("files", nargs="+")
    sub.add_parser("list", help="list shipped vehicles, controllers and scenarios")
    view = sub.add_parser("view", help="open a run's Rerun recording in the Rerun viewer (native, web or headless)")
    view.add_argument("run", type=Path, help="run folder (or its run.rrd)")
    how = view.add_mutually_exclusive_group()
    how.add_argument("--web", action="store_true", help="serve the web viewer (prints its URL; Ctrl-C stops it)")
    how.add_argument("--screenshot", type=Path, metavar="OUT.png",
                     help="no window: render the recording headless and save a PNG (needs a Vulkan driver; "
                          "a software one such as Mesa's lavapipe will do)")
    view.add_argument("--time", type=float, help="with --screenshot: the sim time (s) shown (default: the end)")
    view.add_argument("--view", metavar="TITLE", help="with --screenshot: only the view with this title")
    view.add_argument("--port", type=int, default=9090, help="with --web: the web viewer's HTTP port (default 9090)")
    render = sub.add_parser("render", help="write a run's video, run.mp4, replayed from its records")
    render.add_argument("run", type=Path, help="run folder")
    render.add_argument("--output", type=Path, help="video file (default: RUN/run.mp4)")
    render.add_argument("--no-progress", action="store_true", help="no progress bar")
    _video_options(render)
    repair = sub.add_parser("repair", help="recover the records of a killed run (indexed run.mcap, run.rrd, "
                                           "summary with status killed)")
    repair.add_argument("run", type=Path, help="run folder")
    return p


def _video_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--resolution", default="1280x480", help="video size WIDTHxHEIGHT in pixels (default 1280x480)")
    parser.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    parser.add_argument("--speed", type=float, default=1.0, help="sim seconds per video second (default 1)")
    parser.add_argument("--camera", default="both", help="chase, overview or both side by side (default both)")


def _resolution(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"expected WIDTHxHEIGHT such as 1280x480, found {text!r}", field="--resolution") from None
    return width, height


def _write_video(args, run_dir: Path, out: Path | None = None) -> dict:
    from .video import render_run

    width, height = _resolution(args.resolution)
    report = render_run(run_dir, out, width=width, height=height, fps=args.fps, speed=args.speed,
                        layout=args.camera, progress=not args.no_progress)
    print(f"uwsim: wrote {report['path']} ({report['frames']} frames, {width}x{height} at {args.fps:g} fps, "
          f"{report['s_per_frame']:.2f} s a frame)", file=sys.stderr)
    return report


class _Terminated(BaseException):
    """SIGTERM outside a run's own handling (before it starts or after it ends)."""


def _terminate(signum, frame):
    raise _Terminated


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns its exit code (see the module docstring).

    The process's entry point: before a run starts, SIGINT and SIGTERM stop it at once (exit
    130, 143); during the run, the runner's own handler turns them into a stop; once the
    command has its outcome, they are ignored until the process exits, so the exit code is
    always the outcome's.
    """
    args = _parser().parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    if main_thread:
        # explicit, also for SIGINT: a process started with SIGINT ignored (a background job of a
        # non-interactive shell) would otherwise never see Ctrl-C or kill -INT
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, _terminate)
    try:
        return {"run": _run, "sweep": _sweep, "validate": _validate, "list": _list, "view": _view,
                "repair": _repair, "render": _render}[args.command](args)
    except ConfigError as exc:
        print(f"uwsim: error: {exc}", file=sys.stderr)
        return 2
    except (UwsimError, OSError) as exc:
        print(f"uwsim: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("uwsim: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    except _Terminated:
        print("uwsim: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    finally:
        if main_thread:
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, signal.SIG_IGN)


def _run(args) -> int:
    from .runner import run_scenario
    from .scenario import load_scenario, resolve_scenario_path

    path = resolve_scenario_path(args.scenario)
    scenario = load_scenario(path).with_changes(duration=args.duration, seed=args.seed)
    if args.no_plots:
        scenario = scenario.with_outputs(plots=False)
    if args.video:
        from .video import check_video_options

        check_video_options(*_resolution(args.resolution), args.fps, args.speed, args.camera)
        if not scenario.outputs.mcap:
            raise ConfigError("--video replays run.mcap, but the scenario's [outputs] mcap is false", field="--video")
    with _claim_out(args, scenario.name) as folder:
        out = folder.path
        print(f"uwsim: running {scenario.name} ({scenario.vehicle}, {scenario.duration:g} s) into {out}",
              file=sys.stderr)
        try:
            summary = run_scenario(scenario, out, source=str(path), progress=not args.no_progress, folder=folder)
        except OSError as exc:
            raise _out_error(exc, out) from None
    m = summary["metrics"]
    rtf = m.get("real_time_factor")
    late = [f"{s['signal']} during {s['during']}" for s in summary["signals"]
            if summary["status"] != "interrupted"]
    print(f"uwsim: {summary['status']}: {m['sim_time_s']:.2f} s simulated"
          + (f", {rtf:.1f}x real time" if rtf else "")
          + (f"; {summary['message']}" if summary["message"] else "")
          + (f"; {', '.join(late)} noted, records finished" if late else ""), file=sys.stderr)
    if args.video and summary["status"] in ("completed", "interrupted"):
        _write_video(args, out)
    print(out)
    return _exit_code(summary)


def _sweep(args) -> int:
    """0: every point completed; 1: some point failed (its row says why); 130: Ctrl-C."""
    from .sweep import load_sweep, run_sweep

    sweep = load_sweep(args.sweep)
    if args.resume and args.out is None:
        raise ConfigError("--resume needs the --out of the sweep to carry on", field="--resume")
    out = args.out or Path("sweeps_out") / f"{args.sweep.stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    print(f"uwsim: sweep {args.sweep} ({len(sweep.points)} runs) into {out}", file=sys.stderr)
    result = run_sweep(sweep, out, workers=args.workers, address=args.address, resume=args.resume,
                       progress=not args.no_progress, records=args.records or None)
    failed = [r for r in result.rows if r["status"] != "completed"]
    print(f"uwsim: {len(result.rows)} of {len(sweep.points)} runs finished, {len(failed)} failed"
          + ("; interrupted (carry on with --resume)" if result.interrupted else ""), file=sys.stderr)
    print(out)
    if result.interrupted:
        return 128 + signal.SIGINT
    return 1 if failed else 0


def _claim_out(args, name: str):
    """The claimed run folder: ``--out``, or ``runs/<name>-<time>`` (with ``-2``, ``-3``... when a
    run started in the same second has it)."""
    from .runfolder import FolderTaken, claim_run_folder

    if args.out is not None:
        return claim_run_folder(args.out, overwrite=args.overwrite, field="--out")
    base = Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    for i in range(1, 100):
        try:
            return claim_run_folder(base if i == 1 else Path(f"{base}-{i}"), overwrite=False, field="--out")
        except FolderTaken as exc:
            taken = exc
    raise taken


def _exit_code(summary: dict) -> int:
    """0 completed, 128 + the signal's number when stopped by a signal, 1 otherwise."""
    if summary["status"] == "completed":
        return 0
    if summary["status"] == "interrupted":
        return 128 + signal.Signals[summary["stopped_by"] or "SIGINT"].value
    return 1


def _out_error(exc: OSError, out: Path) -> Exception:
    """An OSError writing into the run folder as a ConfigError naming --out (others unchanged)."""
    if exc.filename is not None and Path(os.path.abspath(exc.filename)).is_relative_to(os.path.abspath(out)):
        return ConfigError(f"cannot write {exc.filename}: {exc.strerror}", field="--out")
    return exc


def _render(args) -> int:
    _write_video(args, args.run, args.output)
    return 0


def _repair(args) -> int:
    from .repair import repair_run

    report = repair_run(args.run)
    print(f"uwsim: {report['message']}", file=sys.stderr)
    return 0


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
    from ..catalog import data_dir, vehicle_folders
    from ..controllers import controller_names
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
    for option, value in (("--time", args.time), ("--view", args.view)):
        if value is not None and args.screenshot is None:
            raise ConfigError(f"{option} goes with --screenshot", field=option)
    if args.screenshot is not None:
        from .rerun_view import screenshot

        report = screenshot(rrd, args.screenshot, time_s=args.time, view=args.view)
        print(f"uwsim: wrote {report['path']} ({report['width']}x{report['height']}, sim time "
              f"{report['time_s']:.2f} s)", file=sys.stderr)
        return 0
    from .rerun_view import free_port, run_viewer, viewer_command, web_viewer_url

    web_ports = (args.port, free_port()) if args.web else None
    if web_ports:
        print(f"uwsim: serving the web viewer at {web_viewer_url(*web_ports)} (Ctrl-C stops it)", file=sys.stderr,
              flush=True)
    try:
        return run_viewer(viewer_command(rrd, web_ports))
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
