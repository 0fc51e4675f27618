"""What a SIGKILLed run keeps: a measurement, not a timing.

For each K, ``uwsim run lauv_open_loop --duration 600`` is started in a subprocess with the test
hook ``UWSIM_TEST_HOLD="physics:K"`` (the run pauses after the first physics chunk of control
step K and writes ``OUT/.hold-physics``), then SIGKILLed while it waits there. One markdown row
per K, as in README.md's "A killed run":

- MCAP messages logged: the messages the run had handed to its MCAP recorder by then, counted
  exactly: a second, complete run of the same scenario to sim time (K + 1) * dt (control steps
  0..K, then its final record), read back with ``uwsim.app.records_read.read_messages``,
  counting the messages stamped at most K * dt (the final record's, at (K + 1) * dt, are left out).
- recovered: the messages ``mcap.stream_reader.StreamReader`` yields from the cut ``run.mcap``
  before its cut end.
- last state recovered: the ``t`` of the last recovered ``/uwsim/state`` message (both as ``uwsim repair`` counts them).
- Rerun rows of ``world/vehicle``: the rows of the non-static chunks of entity ``/world/vehicle``
  that ``rerun.chunk.RrdReader(...).stream()`` gets out of the cut ``run.rrd``.

The recorders' settings used are printed first. Both recorders also flush on wall time
(``flush_seconds``), so on a slow enough machine more than the step counts alone imply is kept.

    python benchmarks/bench_kill.py [--steps 300 1500 5000]

(with ``uwsim`` importable, e.g. ``PYTHONPATH=src MUJOCO_GL=egl``).
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from uwsim.app.recording import McapRecorder, RerunRecorder
from uwsim.app.records_read import read_messages
from uwsim.app.repair import _copy_mcap

SCENARIO = "lauv_open_loop"
DT = 0.05  # s, the scenario's control period
TIMEOUT = 300  # s, for any one process
ENV = os.environ | {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}


def uwsim_run(out: Path, duration: float, hold: str = "") -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "uwsim.app.cli", "run", SCENARIO, "--duration", str(duration),
                             "--out", str(out), "--no-progress"], env=ENV | {"UWSIM_TEST_HOLD": hold},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def killed_run(out: Path, k: int) -> None:
    """A run SIGKILLed while it waits after control step k's first physics chunk."""
    proc = uwsim_run(out, 600, hold=f"physics:{k}")
    marker, deadline = out / ".hold-physics", time.monotonic() + TIMEOUT
    while not marker.exists():
        if proc.poll() is not None:
            sys.exit(f"run ended (exit {proc.returncode}) before the hold at step {k}: {proc.stderr.read()}")
        if time.monotonic() > deadline:
            proc.kill()
            sys.exit(f"no hold at step {k} within {TIMEOUT} s")
        time.sleep(0.02)
    proc.kill()
    proc.communicate(timeout=TIMEOUT)


def logged(out: Path, k: int) -> int:
    """Messages logged at control steps 0..k, from a complete run to (k + 1) * DT."""
    proc = uwsim_run(out, (k + 1) * DT)
    _, err = proc.communicate(timeout=TIMEOUT)
    if proc.returncode != 0:
        sys.exit(f"complete run to step {k} failed (exit {proc.returncode}): {err}")
    cut_ns = round((k + 0.5) * DT * 1e9)
    return sum(ns <= cut_ns for _, ns, _ in read_messages(out / "run.mcap", log_time_order=False))


def recovered(path: Path) -> tuple[int, float | None]:
    """(messages, largest /uwsim/state t) the streaming reader gets before the cut end, counted as
    ``uwsim repair`` counts them (its copy into memory)."""
    with open(path, "rb") as f:
        copied = _copy_mcap(f, io.BytesIO())
    return copied["messages"], copied["last_sim_time_s"]


def vehicle_rows(path: Path) -> int:
    """Rows of /world/vehicle (non-static chunks) in a cut run.rrd."""
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():  # "RRD file has no footer/manifest": it was cut, as expected
        warnings.simplefilter("ignore")
        reader = RrdReader(str(path))
    return sum(chunk.num_rows for chunk in reader.stream().to_chunks()
               if chunk.entity_path == "/world/vehicle" and not chunk.is_static)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[300, 1500, 5000], metavar="K")
    args = parser.parse_args()
    print(f"McapRecorder.batch_steps = {McapRecorder.batch_steps}, chunk_size = {McapRecorder.chunk_size} B, "
          f"flush_seconds = {McapRecorder.flush_seconds} s; RerunRecorder.flush_steps = {RerunRecorder.flush_steps}, "
          f"flush_seconds = {RerunRecorder.flush_seconds} s\n")
    print("| K (sim time) | MCAP messages logged | recovered | last state recovered | Rerun rows of `world/vehicle` |")
    print("|---|---|---|---|---|")
    for k in args.steps:
        with tempfile.TemporaryDirectory() as tmp:
            killed_run(Path(tmp) / "killed", k)
            n, last = recovered(Path(tmp) / "killed" / "run.mcap")
            rows = vehicle_rows(Path(tmp) / "killed" / "run.rrd")
            total = logged(Path(tmp) / "complete", k)
        last_text = "none" if last is None else f"{last:g} s"
        print(f"| {k} ({k * DT:g} s) | {total} | {n} | {last_text} | {rows} |", flush=True)


if __name__ == "__main__":
    main()
