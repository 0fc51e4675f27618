"""Bad input is caught before the run with one clear line: scenario files, Python arguments, names.

``tests/bad_scenarios/*.toml`` holds hand-made bad scenarios; each starts with
``# expect: FIELD`` (the field the error must name) and ``# class: CLASS. why``.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from uwsim import ConfigError, ConstantCurrent, Simulator, load_params
from uwsim.plant.actuators import actuator_set_for
from uwsim.app.cli import main
from uwsim.controllers import ControlContext, LinearMPCController, NMPCController, load_controller_config
from uwsim.app.scenario import load_scenario, mpc_input_count, resolve_scenario_path, scenario_names

BAD = Path(__file__).parent / "bad_scenarios"
BAD_FILES = sorted(BAD.glob("*.toml"))
CLASSES = {"traceback", "run_failure", "meaningless", "names"}
"""Tracebacks before; accepted, then failing in the run; accepted and meaningless; paths and names."""


def header(path: Path) -> tuple[str, str]:
    """(expected field, class) from a bad file's first two comment lines."""
    lines = path.read_text().splitlines()
    field = re.fullmatch(r"# expect: (\S+)", lines[0])
    cls = re.fullmatch(r"# class: (\w+)\..*", lines[1])
    assert field and cls, f"{path.name} must start with '# expect: FIELD' and '# class: CLASS. why'"
    return field[1], cls[1]


def test_the_bad_files_cover_every_class():
    classes = [header(f)[1] for f in BAD_FILES]
    assert len(BAD_FILES) >= 60
    assert set(classes) == CLASSES
    assert min(classes.count(c) for c in CLASSES) >= 10


@pytest.mark.parametrize("path", BAD_FILES, ids=[f.stem for f in BAD_FILES])
def test_bad_scenario_gets_one_line_naming_file_and_field(path, capsys):
    field, _ = header(path)
    code = main(["validate", str(path)])
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, out
    assert out == ""
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith(f"uwsim: error: {path}: {field}: "), lines[0]


@pytest.mark.parametrize("name", scenario_names())
def test_every_shipped_scenario_still_validates(name, capsys):
    assert main(["validate", name]) == 0, capsys.readouterr().err


def test_a_good_scenario_still_runs(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "odin_station_keeping", "--out", str(out), "--duration", "0.3", "--no-progress"]) == 0
    assert (out / "summary.json").is_file()
    assert "completed" in capsys.readouterr().err


# ------------------------------------------------------------ name lookup
def test_a_folder_is_not_a_scenario_file(tmp_path, monkeypatch, capsys):
    """A folder ./lauv_seed003 (left by --out lauv_seed003) does not hide the shipped scenario."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "lauv_seed003").mkdir()
    assert resolve_scenario_path("lauv_seed003").is_file()
    assert load_scenario("lauv_seed003").name == "lauv_seed003"
    assert main(["validate", "lauv_seed003"]) == 0
    (tmp_path / "my_runs").mkdir()
    assert main(["validate", "my_runs"]) == 2
    err = capsys.readouterr().err
    assert "uwsim: error: my_runs: is a folder, not a scenario file, and names no shipped scenario" in err


def test_an_unknown_name_lists_the_shipped_scenarios(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match="no scenario file and no shipped scenario; shipped: .*lauv_seed003"):
        resolve_scenario_path("lauv_seed004")


# ------------------------------------------------ MPC sizes, as the controllers see them
@pytest.mark.parametrize("vehicle, inputs, dynamics", [
    ("lauv", "wrench", "states"), ("lauv", "actuators", "states"), ("lauv", "actuators", "none"),
    ("odin", "wrench", "states"), ("odin", "actuators", "states"), ("odin", "actuators", "none"),
])
def test_input_count_is_the_controllers_own(vehicle, inputs, dynamics):
    """The validated input count equals the one the linear MPC builds at reset, and the 12 state
    weights suffice even with the actuators' lagged outputs as extra states."""
    n_act = len(actuator_set_for(vehicle).names)
    n_u = 6 if inputs == "wrench" else n_act
    overrides = {"inputs": inputs, "actuator_dynamics": dynamics, "r_diag": [0.01] * n_u,
                 "input_min": [], "input_max": [], "input_rate_max": []}
    _, settings = load_controller_config(f"{vehicle}_linear_mpc", overrides)
    assert mpc_input_count(settings, vehicle) == n_u
    ctrl = LinearMPCController(settings)
    act = actuator_set_for(vehicle)
    ctrl.reset(ControlContext(params=load_params(vehicle), dt=0.1, actuators=act, actuator_names=act.names))
    lagged = n_act if inputs == "actuators" and dynamics == "states" else 0
    assert ctrl.input_map.n_u == n_u and ctrl.R.shape == (n_u, n_u)
    assert ctrl.model.nx == 12 + lagged and ctrl.Q.shape == (12 + lagged,) * 2


def test_nmpc_on_actuators_sizes_as_validated():
    """The LAUV NMPC on its 5 actuators: 5 inputs and 12 + 5 states, with 12 state weights."""
    _, settings = load_controller_config("lauv_nmpc_fins")
    act = actuator_set_for("lauv")
    ctrl = NMPCController(settings)
    ctrl.reset(ControlContext(params=load_params("lauv"), dt=0.1, actuators=act, actuator_names=act.names))
    assert mpc_input_count(settings, "lauv") == ctrl.input_map.n_u == 5
    assert ctrl.model.nx == 17 and len(settings.q_diag) == 12


def test_a_wrong_input_count_fails_in_the_controller_too(tmp_path):
    """What validation refuses (5 weights for 6 wrench inputs) is what the controller's reset refuses."""
    _, settings = load_controller_config("odin_linear_mpc", {"r_diag": [1e-3] * 5})
    with pytest.raises(ConfigError, match="r_diag"):
        LinearMPCController(settings).reset(ControlContext(params=load_params("odin"), dt=0.1))
    path = tmp_path / "s.toml"
    path.write_text('name = "s"\nvehicle = "odin"\nduration = 1.0\n[control]\ncontroller = "odin_linear_mpc"\n'
                    'dt = 0.1\n[control.settings]\nr_diag = [1e-3, 1e-3, 1e-3, 1e-3, 1e-3]\n')
    with pytest.raises(ConfigError, match="r_diag: expected 6 weights"):
        load_scenario(path)


# ------------------------------------------------------------ Python API
@pytest.fixture(scope="module")
def odin():
    return Simulator("odin")


API_MISUSE = [
    (lambda s: Simulator("odin", max_speed="abc"), "max_speed"),
    (lambda s: Simulator("odin", max_speed=True), "max_speed"),
    (lambda s: Simulator("odin", current="abc"), "current"),
    (lambda s: Simulator("odin", current=[0.1, "x", 0.0]), "current"),
    (lambda s: Simulator("odin", current=[True, False, True]), "current"),
    (lambda s: Simulator("odin", overrides={"D_l": "x"}), "D_l"),
    (lambda s: Simulator("odin", overrides={"mass": "heavy"}), "mass"),
    (lambda s: Simulator("odin", overrides={"mass": None}), "mass"),
    (lambda s: Simulator("odin", overrides="D_l"), "overrides"),
    (lambda s: Simulator("odin", dt=True), "dt"),
    (lambda s: Simulator("odin", dt="0.01"), "dt"),
    (lambda s: Simulator("odin", dt=None), "dt"),
    (lambda s: Simulator("odin", dt=np.array([0.01])), "dt"),
    (lambda s: Simulator("odin", dt=-np.float32(0.01)), "dt"),
    (lambda s: Simulator("odin", seed=True), "seed"),
    (lambda s: Simulator("odin", seed=1.5), "seed"),
    (lambda s: Simulator("odin", integrator=["RK4"]), "integrator"),
    (lambda s: Simulator(None), "vehicle"),
    (lambda s: Simulator("odin", native="yes"), "native"),
    (lambda s: Simulator("odin", xml=b"<mujoco/>"), "xml"),
    (lambda s: s.set_fault("thruster_h1", value="abc"), "value"),
    (lambda s: s.set_fault("thruster_h1", value=True), "value"),
    (lambda s: s.set_fault("thruster_h1", time="soon"), "time"),
    (lambda s: s.set_fault("thruster_h1", time=-1), "time"),
    (lambda s: s.set_fault(1), "name"),
    (lambda s: s.set_fault("thruster_h1", value=1e9), "fault.thruster_h1"),
    (lambda s: s.apply_body_wrench(["a"] * 6), "tau"),
    (lambda s: s.apply_body_wrench([True] * 6), "tau"),
    (lambda s: s.apply_body_wrench([[1, 2], [3]]), "tau"),
    (lambda s: s.reset(eta="abc"), "eta"),
    (lambda s: s.reset(nu=[0, 0, 0, 0, 0, None]), "nu"),
    (lambda s: s.step(True), "n"),
    (lambda s: s.step("3"), "n"),
    (lambda s: s.set_desired_wrench("x"), "tau"),
    (lambda s: s.allocator(["qp"]), "allocator"),
    (lambda s: s.set_mocap_pose(1, [0, 0, 0]), "body"),
    (lambda s: ConstantCurrent("abc"), "current"),
]


@pytest.mark.parametrize("call, field", API_MISUSE, ids=[f"{i}-{f}" for i, (_, f) in enumerate(API_MISUSE)])
def test_api_misuse_names_the_argument(odin, call, field):
    with pytest.raises(ConfigError) as exc:
        call(odin)
    assert exc.value.field == field, str(exc.value)


def test_numpy_scalars_are_numbers():
    sim = Simulator("odin", dt=np.float32(0.01), max_speed=np.float64(50.0), seed=np.int64(3))
    assert sim.dt == pytest.approx(0.01, rel=1e-7) and sim.seed == 3
    sim.set_fault("thruster_h1", value=np.float32(10.0), time=np.int32(0))
    sim.apply_body_wrench(np.arange(6, dtype=np.int32))
    sim.step(np.int64(2))
    assert sim.time == pytest.approx(2 * sim.dt)
    assert sim.actuators.faults["thruster_h1"].value == 10.0


def test_command_line_duration_is_checked_like_the_file(tmp_path, capsys):
    """--duration 1e308 (an overflow in the runner before) is refused, naming --duration; no folder."""
    out = tmp_path / "run"
    assert main(["run", "odin_station_keeping", "--duration", "1e308", "--out", str(out), "--no-progress"]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("uwsim: error: --duration: duration: ")
    assert not out.exists()
