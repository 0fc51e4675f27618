"""A user's own vehicle folder and controller class, from outside the package (issue 10).

The README's "Add your own vehicle" and "Your own controller" blocks are run here word
for word, so the documentation cannot drift from the code.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uwsim import Simulator
from uwsim.catalog import vehicle_dir, vehicle_names
from uwsim.app.cli import main
from uwsim.errors import ConfigError, UnknownVehicleError
from uwsim.app.scenario import load_scenario

from conftest import reference_solution

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_section(title: str) -> str:
    text = README.read_text()
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end]


def readme_files(title: str) -> dict[str, str]:
    """The code blocks of a README section whose first line is ``# file: NAME``."""
    blocks = re.findall(r"```(?:python|toml)\n# file: (\S+)\n(.*?)```", readme_section(title), re.S)
    return {name: body for name, body in blocks}


def bash_block(title: str) -> str:
    return re.search(r"```bash\n(.*?)```", readme_section(title), re.S).group(1)


@pytest.fixture
def heavy_lauv(tmp_path):
    """The README's copy of the LAUV, 2 kg heavier, made by its own shell commands."""
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    out = subprocess.run(["bash", "-euo", "pipefail", "-c", bash_block("Add your own vehicle")], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "20.0"
    return tmp_path / "heavy_lauv"


def test_vehicle_folder_outside_the_repository_matches_the_reference(heavy_lauv, monkeypatch):
    """Its physics agrees with the DOP853 reference as the shipped vehicles do (test_physics):
    RK4 at dt = 2 ms over 2 s has a global error O(dt^4) ~ 1e-9 of a unit-scale state; 1e-7 bounds it."""
    monkeypatch.chdir(heavy_lauv.parent)
    sim = Simulator("./heavy_lauv", dt=0.002, integrator="RK4")
    assert sim.params.mass == pytest.approx(20.0) and Simulator("lauv").params.mass == pytest.approx(18.0)
    eta0, nu0, tau = np.array([0, 0, 5, 0.1, -0.05, 0.3]), np.array([1.2, 0.1, -0.05, 0.02, 0.05, 0.1]), \
        np.array([8.0, 0.5, -1.0, 0.0, 0.3, 0.2])
    sim.reset(eta=eta0, nu=nu0)
    sim.apply_body_wrench(tau)
    sim.step(1000)
    ref = reference_solution(sim.params, eta0, nu0, tau, np.zeros(3), 2.0)
    x_ref = ref.y[:, -1]
    np.testing.assert_allclose(sim.eta[:3], x_ref[:3], atol=1e-7)
    np.testing.assert_allclose(sim.nu, x_ref[-6:], atol=1e-7)


def test_vehicle_catalogue_from_the_environment(heavy_lauv, monkeypatch, capsys):
    monkeypatch.setenv("UWSIM_VEHICLE_PATH", str(heavy_lauv.parent))
    assert "heavy_lauv" in vehicle_names() and vehicle_dir("heavy_lauv") == heavy_lauv.resolve()
    assert Simulator("heavy_lauv").params.mass == pytest.approx(20.0)
    assert main(["list"]) == 0
    assert f"heavy_lauv ({heavy_lauv.resolve()})" in capsys.readouterr().out


def test_scenario_names_a_vehicle_folder_next_to_it(heavy_lauv, tmp_path):
    text = (Path(vehicle_dir("lauv")).parents[1] / "scenarios" / "lauv_open_loop.toml").read_text()
    scenario_file = tmp_path / "mine.toml"
    scenario_file.write_text(text.replace('vehicle = "lauv"', 'vehicle = "./heavy_lauv"'))
    s = load_scenario(scenario_file)
    assert Path(s.vehicle) == heavy_lauv.resolve()
    out = tmp_path / "run"
    assert main(["run", str(scenario_file), "--out", str(out), "--duration", "1", "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"


@pytest.mark.parametrize("make, message", [
    (lambda p: p, "not found"),
    (lambda p: (p.mkdir(), p)[1], "has no hydrodynamics.toml and no scene.xml"),
])
def test_bad_vehicle_folder_is_named(tmp_path, make, message):
    folder = make(tmp_path / "broken")
    with pytest.raises(UnknownVehicleError, match=message):
        Simulator(str(folder))
    scenario_file = tmp_path / "s.toml"
    scenario_file.write_text('name = "s"\nvehicle = "./broken"\nduration = 1.0\n')
    with pytest.raises(ConfigError, match="vehicle") as exc:
        load_scenario(scenario_file)
    assert exc.value.file == str(scenario_file)


def test_user_controller_from_the_readme_runs_through_the_cli(tmp_path):
    files = readme_files("Your own controller")
    assert set(files) == {"hover_pd.py", "hover_pd.toml", "hover.toml"}
    for name, body in files.items():
        (tmp_path / name).write_text(body)
    out = tmp_path / "run"
    assert main(["run", str(tmp_path / "hover.toml"), "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["metrics"]["controller"]["statuses"] == {"ok": 400}
    # Surge of the PD (kp = 150 N/m from the settings file, kd = 200 N s/m) on ODIN's m + m_A =
    # 209.6 kg with D_l = 20 N s/m decays as exp(-(kd + D_l) / (2 (m + m_A)) t) = exp(-0.525 t):
    # 3e-5 of the 1 m step is left at 20 s. What remains is static: the four horizontal thrusters
    # drop commands inside their 1 N dead bands, at most 4 N in all, which kp holds off by
    # 4 / 150 = 0.027 m.
    error = np.linalg.norm(np.array(summary["metrics"]["final_eta"][:3]) - [1.0, 0.0, 5.0])
    assert error < 4 * 1.0 / 150.0 + 1e-3


@pytest.mark.parametrize("type_line, message", [
    ('type = "no_such_module:X"', "cannot import 'no_such_module'"),
    ('type = "hover_pd:Missing"', "has no 'Missing'"),
    ('type = "no_such_entry_point"', "unknown controller type"),
    ('type = "hover_pd:np"', "not a controller class"),
])
def test_bad_user_controller_type_is_named(tmp_path, type_line, message):
    files = readme_files("Your own controller")
    for name, body in files.items():
        (tmp_path / name).write_text(body)
    ctrl = tmp_path / "hover_pd.toml"
    ctrl.write_text(re.sub(r"^type = .*$", type_line, ctrl.read_text(), flags=re.M))
    with pytest.raises(ConfigError, match=re.escape(message)) as exc:
        load_scenario(tmp_path / "hover.toml")
    assert exc.value.field == "type" and exc.value.file == str(ctrl)


def test_user_settings_are_checked_like_shipped_ones(tmp_path):
    for name, body in readme_files("Your own controller").items():
        (tmp_path / name).write_text(body)
    (tmp_path / "hover_pd.toml").write_text((tmp_path / "hover_pd.toml").read_text() + "kpp = 1.0\n")
    with pytest.raises(ConfigError, match="unknown field 'kpp'; did you mean 'kp'"):
        load_scenario(tmp_path / "hover.toml")


def test_bad_predicted_path_is_named_and_the_records_kept(tmp_path):
    """A user controller whose predicted path is not rows of eta (here (5, 3) from t = 0.5 s) ends
    the run as a controller error naming the shape, with every step before it in run.mcap and
    the summary written (the MCAP recorder never sees the bad step)."""
    from uwsim.app.records_read import read_messages

    for name, body in readme_files("Your own controller").items():
        (tmp_path / name).write_text(body)
    with open(tmp_path / "hover_pd.py", "a") as f:
        f.write("\n\nclass BadPath(HoverPD):\n"
                "    def __call__(self, t, eta, nu):\n"
                "        command, info = super().__call__(t, eta, nu)\n"
                "        if t >= 0.5:\n"
                "            info.predicted_eta = np.zeros((5, 3))\n"
                "        return command, info\n")
    ctrl = tmp_path / "hover_pd.toml"
    ctrl.write_text(ctrl.read_text().replace('type = "hover_pd:HoverPD"', 'type = "hover_pd:BadPath"'))
    out = tmp_path / "run"
    main(["run", str(tmp_path / "hover.toml"), "--out", str(out), "--no-progress"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "controller_error"
    assert "predicted path of shape (5, 3) at t = 0.500 s" in summary["message"]
    states = [m for topic, _, m in read_messages(out / "run.mcap", ["/uwsim/state"])]
    assert [round(m["t"], 2) for m in states[:10]] == [round(0.05 * k, 2) for k in range(10)]  # 0 .. 0.45 s
