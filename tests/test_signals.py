"""Signals and stops, through `uwsim run` in a subprocess: a signal at each chosen moment still
leaves complete, readable records, and says so with one exit code per outcome.

The moments are made exact with the runner's test hook ``UWSIM_TEST_HOLD``: the run pauses
at the named moment and writes ``<run folder>/.hold-<moment>``; the test sends its signals
while the run waits there, then removes the file. Time limits below are timeouts only.
"""

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

ENV = os.environ | {"MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}
TIMEOUT = 180  # s, for any one process: a hang fails the test, it measures nothing
PLOTS = ("path.png", "states.png", "actuators.png", "commands.png", "errors.png")
LAUV_MESSAGES_PER_STEP = 7  # /tf (the whole tree), /vehicle/pose and the five /uwsim topics
SCENE_PERIOD = 1.0  # s of sim time between /scene messages (and the trail's, whole or its recent part)


def start(out: Path, *args, hold: str = "") -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "uwsim.app.cli", "run", *map(str, args), "--out", str(out),
                             "--no-progress"], env=ENV | {"UWSIM_TEST_HOLD": hold},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def poll(find):
    """find() every 20 ms until it returns something other than None, which is returned; None
    after TIMEOUT s."""
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() <= deadline:
        found = find()
        if found is not None:
            return found
        time.sleep(0.02)
    return None


def wait_for_hold(proc: subprocess.Popen, out: Path, moment: str) -> Path:
    """The hold marker, once the run waits at ``moment``."""
    marker = out / f".hold-{moment}"

    def hold():
        if marker.exists():
            return marker
        if proc.poll() is not None:
            pytest.fail(f"run ended (exit {proc.returncode}) before the hold at {moment}: {proc.stderr.read()}")
        return None

    if poll(hold) is None:
        proc.kill()
        pytest.fail(f"no hold at {moment} within {TIMEOUT} s")
    return marker


def signal_at(proc, out, moment, *signals):
    """Send ``signals`` while the run waits at ``moment``, then let it go on."""
    marker = wait_for_hold(proc, out, moment)
    for sig in signals:
        proc.send_signal(sig)
    marker.unlink()


def finish(proc) -> tuple[int, str]:
    _, err = proc.communicate(timeout=TIMEOUT)
    assert "Traceback" not in err, err
    return proc.returncode, err


def mcap_topics(path: Path) -> Counter:
    """Messages per topic through make_reader (which needs a complete, indexed file)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, f"{path} has no summary section"
        counts = Counter(channel.topic for _, channel, _ in reader.iter_messages())
    assert sum(counts.values()) == summary.statistics.message_count
    return counts


def streamed_message_count(path: Path) -> int:
    """Messages the streaming reader gets out of a (possibly cut) MCAP file."""
    n = 0
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                n += isinstance(record, Message)
        except Exception:  # the cut end
            pass
    return n


def assert_records(out: Path, status: str, plots: bool = True) -> tuple[dict, Counter]:
    """summary.json is whole with ``status``, run.mcap and run.rrd are complete and hold data."""
    from rerun.chunk import RrdReader

    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == status, summary["message"]
    counts = mcap_topics(out / "run.mcap")
    assert counts["/uwsim/state"] > 0
    assert 1 <= counts["/scene"] <= 2 + summary["metrics"]["sim_time_s"] / SCENE_PERIOD  # the first and one a second
    assert "/world/vehicle" in RrdReader(str(out / "run.rrd")).store().schema().entity_paths()
    if plots:
        for name in PLOTS:
            assert (out / name).stat().st_size > 0, name
        assert summary["plots"] == {"written": list(PLOTS), "error": None}
    assert not (out / ".uwsim.lock").exists()
    return summary, counts


def test_sigint_mid_run_stops_at_the_next_control_step(tmp_path):
    out = tmp_path / "run"
    proc = start(out, "lauv_open_loop", "--duration", 600, hold="physics:20")
    signal_at(proc, out, "physics", signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 130, err
    summary, counts = assert_records(out, "interrupted")
    assert summary["stopped_by"] == "SIGINT"
    assert summary["signals"] == [{"signal": "SIGINT", "during": "run"}]
    assert summary["metrics"]["sim_time_s"] == pytest.approx(21 * 0.05)  # steps 0..20 ran
    assert counts["/uwsim/state"] == 21 + 1  # each step, and the state it stopped in


def test_double_sigint_during_close_finishes_every_record(tmp_path):
    """The issue's case: Ctrl-C, then two more while the records close (they only get noted)."""
    out = tmp_path / "run"
    proc = start(out, "odin_jet_drift", "--duration", 600, hold="physics:5,close")
    signal_at(proc, out, "physics", signal.SIGINT)
    signal_at(proc, out, "close", signal.SIGINT, signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 130, err
    summary, counts = assert_records(out, "interrupted")
    during = [s["during"] for s in summary["signals"]]  # two signals sent at once may arrive as one
    assert during in (["run", "close"], ["run", "close", "close"])
    assert counts["/uwsim/state"] == 6 + 1


def test_sigterm_is_a_stop_like_ctrl_c(tmp_path):
    out = tmp_path / "run"
    proc = start(out, "lauv_open_loop", "--duration", 600, hold="physics:10,close")
    signal_at(proc, out, "physics", signal.SIGTERM)
    signal_at(proc, out, "close", signal.SIGTERM, signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 143, err
    summary, counts = assert_records(out, "interrupted")
    assert summary["stopped_by"] == "SIGTERM" and "SIGTERM" in summary["message"]
    assert summary["signals"][0] == {"signal": "SIGTERM", "during": "run"}
    # two different pending signals are handled in the order of their numbers, not of sending
    assert sorted((s["signal"], s["during"]) for s in summary["signals"][1:]) == [("SIGINT", "close"),
                                                                                  ("SIGTERM", "close")]
    assert counts["/uwsim/state"] == 11 + 1


def test_sigint_while_plots_are_drawn_still_draws_them_all(tmp_path):
    """The simulation had ended: the run stays completed, every plot is drawn, the signal noted."""
    out = tmp_path / "run"
    proc = start(out, "lauv_open_loop", "--duration", 0.5, hold="plots")
    signal_at(proc, out, "plots", signal.SIGINT, signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 0, err
    assert "SIGINT during plots noted" in err
    summary, _ = assert_records(out, "completed")
    assert summary["stopped_by"] is None
    assert summary["signals"] in ([{"signal": "SIGINT", "during": "plots"}] * n for n in (1, 2))


def test_sigint_is_seen_within_a_long_control_period(tmp_path):
    """10 000 physics steps per control step: the stop comes after the first 1000 of them."""
    text = (Path(__file__).parents[1] / "scenarios" / "lauv_open_loop.toml").read_text()
    text = text.replace("dt = 0.01\n", "dt = 0.0005\n").replace("dt = 0.05\n", "dt = 5.0\n")
    path = tmp_path / "long_period.toml"
    path.write_text(text)
    out = tmp_path / "run"
    proc = start(out, path, "--duration", 600, hold="physics:0")
    signal_at(proc, out, "physics", signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 130, err
    summary, _ = assert_records(out, "interrupted")
    assert summary["metrics"]["sim_time_s"] == pytest.approx(1000 * 0.0005)  # within the first 5 s period


def test_two_runs_into_one_folder_one_wins(tmp_path):
    """Started together into one folder: one runs, the other (and an --overwrite) exit 2 at once."""
    out = tmp_path / "run"
    procs = [start(out, "lauv_open_loop", "--duration", 0.5, hold="close") for _ in range(2)]
    loser = first_to_exit(procs)
    rc, err = finish(loser)
    assert rc == 2, err
    assert "--out" in err and "in use by another uwsim run" in err and len(err.strip().splitlines()) == 1
    winner = next(p for p in procs if p is not loser)
    marker = wait_for_hold(winner, out, "close")
    rc, err = finish(start(out, "lauv_open_loop", "--duration", 0.5, "--overwrite"))
    assert rc == 2 and "in use by another uwsim run" in err, err
    marker.unlink()
    rc, err = finish(winner)
    assert rc == 0, err
    assert_records(out, "completed")


def first_to_exit(procs: list) -> subprocess.Popen:
    exited = poll(lambda: next((p for p in procs if p.poll() is not None), None))
    if exited is None:
        pytest.fail(f"no run exited within {TIMEOUT} s")
    return exited


def test_killed_run_is_repaired(tmp_path):
    """SIGKILL mid-run (300 control steps past Rerun's first chunk): uwsim repair rewrites run.mcap
    complete with every message the streaming reader recovers, run.rrd with its footer, and a summary
    saying killed."""
    from uwsim.app.recording import RerunRecorder

    steps = RerunRecorder.flush_steps + 300
    out = tmp_path / "run"
    proc = start(out, "lauv_open_loop", "--duration", 600, hold=f"physics:{steps}")
    wait_for_hold(proc, out, "physics")
    proc.kill()
    proc.communicate(timeout=TIMEOUT)
    assert json.loads((out / "summary.json").read_text())["status"] == "running"
    with open(out / "run.mcap", "rb") as f, pytest.raises(Exception):
        make_reader(f).get_summary()
    recoverable = streamed_message_count(out / "run.mcap")
    scenes = 1 + steps * 0.05 / SCENE_PERIOD  # scene and trail at most this often each
    logged = (steps + 1) * LAUV_MESSAGES_PER_STEP + 2 * scenes  # steps 0..steps
    assert 0 < recoverable <= logged

    rc, err = finish(start(out, "lauv_open_loop", "--duration", 0.5, "--overwrite"))
    assert rc == 2 and "uwsim repair" in err, err
    repair = subprocess.run([sys.executable, "-m", "uwsim.app.cli", "repair", str(out)], capture_output=True,
                            text=True, timeout=TIMEOUT, env=ENV)
    assert repair.returncode == 0, repair.stderr
    summary, counts = assert_records(out, "killed", plots=False)
    assert sum(counts.values()) == recoverable == summary["repair"]["mcap"]["messages"]
    assert summary["metrics"]["sim_time_s"] == pytest.approx(0.05 * (counts["/uwsim/state"] - 1))
    assert streamed_message_count(out / "run.mcap.partial") == recoverable  # the original is kept
    again = subprocess.run([sys.executable, "-m", "uwsim.app.cli", "repair", str(out)], capture_output=True,
                           text=True, timeout=TIMEOUT, env=ENV)
    assert again.returncode == 0 and "nothing to repair" in again.stderr


@pytest.mark.parametrize("where", ["read-only", "not a folder"])
def test_unwritable_out_is_one_line_naming_out(tmp_path, where):
    if where == "not a folder":
        out = Path(os.devnull) / "run"
    elif os.geteuid() == 0:  # root writes through file modes: sysfs refuses everyone
        out = Path("/sys/uwsim-test/run")
    else:
        parent = tmp_path / "ro"
        parent.mkdir(mode=0o555)
        out = parent / "run"
    rc, err = finish(start(out, "lauv_open_loop", "--duration", 0.5))
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and str(out.parent) in lines[0], err


STUCK_CONTROLLER = '''
import time
from pathlib import Path

import numpy as np

from uwsim.controllers import Command, ControllerInfo


class Stuck:
    """Zero wrench until t = settings["t"], then a call that never returns (marking when it starts);
    with t < 0, ``reset`` never returns."""

    def __init__(self, settings):
        self.marker, self.t = Path(settings["marker"]), settings["t"]

    def reset(self, context):
        if self.t < 0:
            self.hang()

    def __call__(self, t, eta, nu):
        if t >= self.t:
            self.hang()
        return Command(wrench_b=np.zeros(6)), ControllerInfo(status="ok")

    def hang(self):
        self.marker.write_text("stuck")
        while True:
            try:
                time.sleep(0.05)
            except Exception:  # a controller that swallows its errors still gets stopped
                pass
'''


@pytest.mark.parametrize("sig, stuck_at", [(signal.SIGINT, 0.5), (signal.SIGTERM, 0.5), (signal.SIGINT, -1.0)])
def test_second_signal_stops_a_controller_call_that_never_returns(tmp_path, sig, stuck_at):
    """A user controller loops for ever at t = 0.5 s (or in its reset): the first signal is only noted
    (the loop never gets to look), the second raises inside the call; the records hold every step
    before it."""
    marker = tmp_path / "stuck-marker"
    (tmp_path / "stuck.py").write_text(STUCK_CONTROLLER)
    (tmp_path / "stuck.toml").write_text(f'name = "stuck"\ntype = "stuck:Stuck"\nvehicle = "odin"\n'
                                         f'[settings]\nmarker = "{marker}"\nt = {stuck_at}\n')
    (tmp_path / "s.toml").write_text('name = "s"\nvehicle = "odin"\nduration = 600.0\n[control]\n'
                                     'controller = "./stuck.toml"\ndt = 0.05\nallocator = "qp"\n')
    out = tmp_path / "run"
    proc = start(out, tmp_path / "s.toml")
    if poll(lambda: marker.exists() or proc.poll() is not None or None) is None or proc.poll() is not None:
        proc.kill()
        pytest.fail(f"the controller never got stuck: {proc.communicate()}")
    proc.send_signal(sig)
    # resend until it exits: two signals sent at once may arrive as one
    if poll(lambda: proc.poll() if proc.poll() is not None else proc.send_signal(sig)) is None:
        proc.kill()
        pytest.fail(f"still running {TIMEOUT} s after the signals")
    rc, err = finish(proc)
    assert rc == 128 + sig, err
    summary, counts = assert_records(out, "interrupted")
    assert summary["stopped_by"] == sig.name
    t = max(stuck_at, 0.0)
    assert summary["message"] == f"interrupted by {sig.name} inside the controller call at t = {t:.3f} s"
    assert summary["signals"][:2] == [{"signal": sig.name, "during": "run"}] * 2
    assert counts["/uwsim/state"] == round(t / 0.05) + 1  # steps 0.00..0.45 s, and the state it stopped in
    assert summary["metrics"]["sim_time_s"] == pytest.approx(t)


def test_full_disk_while_run_mcap_is_written(tmp_path, monkeypatch, capsys):
    """The MCAP writer fails with ENOSPC after 200 kB: the run ends at the step whose batch met it
    (the recorder encodes and writes ``batch_steps`` steps at a time) with one line naming run.mcap
    and the disk, exit 1; run.rrd is complete, and run.mcap holds every message written before."""
    import errno

    from uwsim.app.cli import main
    from uwsim.app.recording import _STEP_TOPICS, McapRecorder

    emit, emit_step, written, accepted = McapRecorder._emit, McapRecorder._emit_step, {"bytes": 0}, Counter()

    def full_after(data) -> None:
        written["bytes"] += len(data)
        if written["bytes"] > 200_000:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def emit_until_full(self, topic, ns, data):
        full_after(data)
        emit(self, topic, ns, data)
        accepted[topic] += 1

    def emit_step_until_full(self, ns, messages):  # a step's messages are written together
        full_after(b"".join(messages))
        emit_step(self, ns, messages)
        accepted.update(_STEP_TOPICS)

    monkeypatch.setattr(McapRecorder, "_emit", emit_until_full)
    monkeypatch.setattr(McapRecorder, "_emit_step", emit_step_until_full)
    out = tmp_path / "run"
    assert main(["run", "lauv_open_loop", "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "run.mcap" in line]
    assert len(lines) == 1 and "No space left on device" in lines[0], err
    monkeypatch.setattr(McapRecorder, "_emit", emit)  # (the readers below do not write)
    monkeypatch.setattr(McapRecorder, "_emit_step", emit_step)
    summary = json.loads((out / "summary.json").read_text())
    t = summary["metrics"]["sim_time_s"]
    assert 0 < t < summary["scenario"]["duration"]
    assert summary["status"] == "error"
    assert summary["message"] == f"cannot write {out / 'run.mcap'}: No space left on device at t = {t:.3f} s"
    assert mcap_topics(out / "run.mcap") == accepted  # (the writer under the test's never failed: it closes)
    # every step before the batch that met the full disk, and that batch up to the failing write
    assert accepted["/uwsim/state"] >= round(t / 0.05) + 1 - McapRecorder.batch_steps
    from rerun.chunk import RrdReader

    store = RrdReader(str(out / "run.rrd")).store()
    assert "/world/vehicle" in store.schema().entity_paths()
    assert summary["plots"]["error"] is None and not (out / ".uwsim.lock").exists()


def test_full_disk_for_summary_json_is_one_line_and_exit_1(tmp_path, monkeypatch, capsys):
    """The records close, then summary.json cannot be written: one line naming it, exit 1, the
    "running" summary from the start still there and the records whole."""
    import errno

    from uwsim.app import runner
    from uwsim.app.cli import main

    write = runner.write_json_atomic

    def full_at_the_end(path, obj, **kwargs):
        if obj["status"] != "running":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        write(path, obj, **kwargs)

    monkeypatch.setattr(runner, "write_json_atomic", full_at_the_end)
    out = tmp_path / "run"
    assert main(["run", "lauv_open_loop", "--out", str(out), "--duration", "1", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[1:] == [f"uwsim: error: RecordWriteFailed: cannot write {out / 'summary.json'}: "
                       "No space left on device"], err
    assert json.loads((out / "summary.json").read_text())["status"] == "running"
    assert mcap_topics(out / "run.mcap")["/uwsim/state"] == 21
    assert not (out / ".uwsim.lock").exists()


def test_write_failure_reasons():
    """The reason a run gives for a record it could not write: the system's words for an OSError;
    the writer's own message otherwise, naming the full disk when no bytes are left."""
    import errno

    from uwsim.app.runner import _write_reason

    assert _write_reason(OSError(errno.ENOSPC, "x"), 10) == "No space left on device"
    assert _write_reason(RuntimeError("write failed"), 0) == "write failed; no space left on device"
    assert _write_reason(RuntimeError("write failed"), 4096) == "write failed"
    assert _write_reason(RuntimeError("write failed"), None) == "write failed"


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs Linux's /dev/full")
def test_real_mcap_writer_on_a_full_device_stops_the_run(tmp_path):
    """foxglove's own MCAP writer onto /dev/full (every write fails with ENOSPC; no root, no small file
    system): it only logs the failure, the recorder turns that into the run's end, naming run.mcap."""
    from rerun.chunk import RrdReader

    from uwsim.app.runfolder import RunFolder
    from uwsim.app.runner import run_scenario
    from uwsim.app.scenario import load_scenario

    out = tmp_path / "run"
    out.mkdir()
    (out / "run.mcap").symlink_to("/dev/full")
    s = load_scenario("lauv_open_loop").with_changes(duration=60.0)
    summary = run_scenario(s, out, progress=False, folder=RunFolder(out, created=False))
    t = summary["metrics"]["sim_time_s"]
    assert summary["status"] == "error" and t < 60.0
    assert summary["message"] == f"cannot write {out / 'run.mcap'}: No space left on device at t = {t:.3f} s"
    assert "/world/vehicle" in RrdReader(str(out / "run.rrd")).store().schema().entity_paths()
    assert json.loads((out / "summary.json").read_text())["status"] == "error"


def test_records_close_in_order_and_each_failure_is_kept(tmp_path):
    """Closing the records: those that finish in the background begin first, then the others close,
    then the background ones end; one that fails (a writer's OSError becomes RecordWriteFailed
    naming its file, a bug stays itself) does not keep the others from closing."""
    import errno

    from uwsim.app.runner import RecordWriteFailed, _close_records

    calls = []

    class Background:
        def __init__(self, name, fail_begin=False):
            self.path, self.fail_begin = tmp_path / name, fail_begin

        def begin_close(self):
            calls.append((self.path.name, "begin"))
            if self.fail_begin:
                raise ValueError("a bug")

        def end_close(self):
            calls.append((self.path.name, "end"))

    class Plain:
        def __init__(self, name, error=None):
            self.path, self.error = tmp_path / name, error

        def close(self):
            calls.append((self.path.name, "close"))
            if self.error is not None:
                raise self.error

    recorders = [Plain("a.mcap", OSError(errno.ENOSPC, "full")), Background("b.rrd", fail_begin=True),
                 Plain("c.mcap"), Background("d.rrd")]
    failures = _close_records(recorders)
    assert calls == [("b.rrd", "begin"), ("d.rrd", "begin"), ("a.mcap", "close"), ("c.mcap", "close"),
                     ("b.rrd", "end"), ("d.rrd", "end")]
    assert [(rec.path.name, type(exc)) for rec, exc in failures] == [("b.rrd", ValueError),
                                                                      ("a.mcap", RecordWriteFailed)]
    assert str(failures[1][1]) == f"cannot write {tmp_path / 'a.mcap'}: No space left on device"


def test_every_recorder_gets_a_batch_even_when_one_fails():
    """The runner's hand-over (_log_steps): a recorder that raises does not keep the batch from the
    others; the first failure comes out after, a writer's as RecordWriteFailed, a bug as itself."""
    import errno

    from uwsim.app.runner import RecordWriteFailed, _log_steps

    class Recorder:
        def __init__(self, name, error=None):
            self.path, self.error, self.got = Path(name), error, []

        def log_steps(self, steps):
            self.got.append(steps)
            if self.error is not None:
                raise self.error

    for first, exception in ((KeyError("a bug"), KeyError), (OSError(errno.EIO, "io"), RecordWriteFailed)):
        recorders = [Recorder("a.mcap", first), Recorder("b.rrd", ValueError("later")), Recorder("c.rrd")]
        with pytest.raises(exception):
            _log_steps(recorders, "batch")
        assert [r.got for r in recorders] == [["batch"]] * 3


def test_the_last_steps_go_first_to_the_records_that_close_in_the_background():
    """The run's last steps (_log_steps with last=True): a recorder that finishes in the background
    takes them and begins its close before the others take theirs, so that its file sink writes
    while they encode; a later _close_records begins it again (RerunRecorder.begin_close does
    nothing the second time), closes the others, then ends it. A plain hand-over keeps the
    recorders' order and begins nothing."""
    from uwsim.app.runner import _close_records, _log_steps

    calls = []

    class Plain:
        path = Path("a.mcap")

        def log_steps(self, steps):
            calls.append(("a", "steps"))

        def close(self):
            calls.append(("a", "close"))

    class Background(Plain):
        path = Path("b.rrd")

        def log_steps(self, steps):
            calls.append(("b", "steps"))

        def begin_close(self):
            calls.append(("b", "begin"))

        def end_close(self):
            calls.append(("b", "end"))

    recorders = [Plain(), Background()]
    _log_steps(recorders, "batch")
    assert calls == [("a", "steps"), ("b", "steps")]
    calls.clear()
    _log_steps(recorders, "batch", last=True)
    assert calls == [("b", "steps"), ("b", "begin"), ("a", "steps")]
    calls.clear()
    assert _close_records(recorders) == []
    assert calls == [("b", "begin"), ("a", "close"), ("b", "end")]

    class FailsToBegin(Background):  # (as RerunRecorder.begin_close: its send's failure again at each call)
        def begin_close(self):
            calls.append(("b", "begin"))
            raise ValueError("send failed")

    recorders = [Plain(), FailsToBegin()]
    calls.clear()
    _log_steps(recorders, "batch", last=True)  # not a failure of the last steps
    assert calls == [("b", "steps"), ("b", "begin"), ("a", "steps")]
    failures = _close_records(recorders)
    assert [(rec.path.name, str(exc)) for rec, exc in failures] == [("b.rrd", "send failed")]


def test_rerun_begin_close_twice_finishes_the_file_once(tmp_path):
    """RerunRecorder.begin_close is begun at the run's last steps and again by the close of every
    record: the second call neither sends again nor starts a second finish; the file is whole."""
    import uuid

    import numpy as np
    from rerun.chunk import RrdReader

    from uwsim.app.recording import RecordLayout, RerunRecorder, SceneDescription

    recorder = RerunRecorder(tmp_path / "run.rrd", SceneDescription("v", [], np.zeros((0, 3)), [], []),
                             recording_id=str(uuid.uuid4()))
    recorder.start(RecordLayout(("a",), 0, 0, ()))
    recorder.begin_close()
    first = recorder._closing
    sends = []
    recorder._send = lambda: sends.append(1)
    recorder.begin_close()
    recorder.end_close()
    assert sends == [] and recorder._closing is first and not first.is_alive()
    assert "/world" in RrdReader(str(tmp_path / "run.rrd")).store().schema().entity_paths()

    failing = RerunRecorder(tmp_path / "failing.rrd", SceneDescription("v", [], np.zeros((0, 3)), [], []),
                            recording_id=str(uuid.uuid4()))
    failing.start(RecordLayout(("a",), 0, 0, ()))

    def fail():
        raise RuntimeError("send failed")

    failing._send = fail
    for _ in range(2):  # the send's failure again, not a second send
        with pytest.raises(RuntimeError, match="send failed"):
            failing.begin_close()
    failing.end_close()
    assert "/world" in RrdReader(str(tmp_path / "failing.rrd")).store().schema().entity_paths()
