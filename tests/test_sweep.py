"""uwsim sweep: a small sweep through the Python API and the CLI (Ray), a failing point,
Ctrl-C and --resume, a sweep file with a bad field."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from uwsim.app.cli import main
from uwsim.errors import ConfigError
from uwsim.app.sweep import load_sweep, run_sweep

NP, RBAR = "control.settings.prediction_horizon", "control.settings.r_bar"
METRICS = ("yaw_total_deviation_rad", "fin_total_deviation_rad", "energy_proxy_J", "path_length_m")


def _small(tmp_path: Path, duration: float = 1.0, name: str = "small.toml") -> Path:
    f = tmp_path / name
    f.write_text(textwrap.dedent(f"""
        scenario = "lauv_seed003"
        duration = {duration}
        [grid]
        "{NP}" = [10, 37]
        "{RBAR}" = [1.0, 10.0]
    """))
    return f


@pytest.fixture(scope="module")
def sequential(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("seq")
    return run_sweep(_small(tmp), tmp / "out", workers=1, progress=False)


def test_sequential_sweep_table_folders_and_plots(sequential):
    out = sequential.out_dir
    rows = sequential.rows
    assert [(r[NP], r[RBAR]) for r in rows] == [(10, 1.0), (10, 10.0), (37, 1.0), (37, 10.0)]
    assert all(r["status"] == "completed" and r["seed"] == 0 for r in rows)
    table = pq.read_table(out / "results.parquet").to_pylist()
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert len(table) == 4 and len(csv_lines) == 5
    for r, t in zip(rows, table):
        summary = json.loads((out / "runs" / r["id"] / "summary.json").read_text())
        assert summary["scenario"]["control"]["settings"]["prediction_horizon"] == r[NP]
        assert summary["scenario"]["duration"] == 1.0
        assert not (out / "runs" / r["id"] / "run.mcap").exists()  # records off by default
        for m in METRICS:
            assert t[m] == summary["metrics"][m] == r[m]
    assert {p.name for p in sequential.plots} == {"plot_prediction_horizon.png", "plot_r_bar.png"}
    assert all(p.stat().st_size > 0 for p in sequential.plots)


def test_cli_sweep_on_ray_gives_the_sequential_rows(sequential, tmp_path, capsys):
    out = tmp_path / "ray"
    assert main(["sweep", str(_small(tmp_path)), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    rows = json.loads((out / "results.json").read_text())
    # the same deterministic runs in other processes: the same numbers
    for r, s in zip(rows, sequential.rows):
        assert r["id"] == s["id"] and r["status"] == "completed"
        for m in METRICS:
            assert r[m] == pytest.approx(s[m], rel=1e-12, abs=1e-12)
    assert str(out) in capsys.readouterr().out


def test_a_failing_point_is_a_row(tmp_path, capsys):
    (tmp_path / "boom.py").write_text(textwrap.dedent("""
        import numpy as np
        from uwsim.controllers import Command, ControllerInfo

        class Boom:
            def __init__(self, settings):
                self.fail = settings.get("fail", False)
            def reset(self, context):
                pass
            def __call__(self, t, eta, nu):
                if self.fail and t > 0.2:
                    raise RuntimeError("boom on purpose")
                return Command(wrench_b=np.zeros(6)), ControllerInfo(status="ok")
    """))
    (tmp_path / "boom.toml").write_text('name = "boom"\ntype = "boom:Boom"\nvehicle = "lauv"\n')
    (tmp_path / "scen.toml").write_text(textwrap.dedent("""
        name = "boom_scenario"
        vehicle = "lauv"
        duration = 0.5
        [control]
        controller = "./boom.toml"
        dt = 0.1
        [initial]
        position = [0.0, 0.0, 5.0]
    """))
    (tmp_path / "sweep.toml").write_text(textwrap.dedent("""
        scenario = "scen.toml"
        [[points]]
        "control.settings.fail" = true
        [[points]]
        "control.settings.fail" = false
    """))
    out = tmp_path / "out"
    assert main(["sweep", str(tmp_path / "sweep.toml"), "--out", str(out), "--workers", "1", "--no-progress"]) == 1
    rows = json.loads((out / "results.json").read_text())
    assert [r["status"] for r in rows] == ["controller_error", "completed"]
    assert "boom on purpose" in rows[0]["message"]
    assert "1 failed" in capsys.readouterr().err


def test_bad_field_names_file_point_and_field(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(f'scenario = "lauv_seed003"\n[grid]\n"{NP}" = [10, 0]\n')
    with pytest.raises(ConfigError) as err:
        load_sweep(f)
    text = str(err.value)
    assert str(f) in text and "point 1" in text and "prediction_horizon" in text
    f.write_text('scenario = "lauv_seed003"\n[grid]\n"control.settings.no_such_setting" = [1]\n')
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err_text = capsys.readouterr().err
    assert str(f) in err_text and "point 0" in err_text and "no_such_setting" in err_text
    assert not (tmp_path / "o").exists()  # nothing ran


def test_ctrl_c_keeps_finished_rows_and_resume_runs_the_rest(tmp_path):
    sweep = _small(tmp_path, duration=15.0)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    cmd = [sys.executable, "-c", "import sys; from uwsim.app.cli import main; sys.exit(main(sys.argv[1:]))",
           "sweep", str(sweep), "--out", str(out), "--workers", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "results.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(60) == 130, proc.stderr.read()
    first = json.loads((out / "results.json").read_text())
    assert 1 <= len(first) < 4 and all(r["status"] == "completed" for r in first)
    kept = {r["id"]: (out / "runs" / r["id"] / "summary.json").stat().st_mtime_ns for r in first}
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--resume", "--no-progress"]) == 0
    rows = json.loads((out / "results.json").read_text())
    assert [r["id"] for r in rows] == ["p000_s0", "p001_s0", "p002_s0", "p003_s0"]
    assert all(r["status"] == "completed" for r in rows)
    for rid, mtime in kept.items():  # finished points were not run again
        assert (out / "runs" / rid / "summary.json").stat().st_mtime_ns == mtime
