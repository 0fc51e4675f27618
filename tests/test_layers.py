"""The layout is the architecture: lower layers never import higher ones, and the controllers
never load MuJoCo."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import uwsim

PACKAGE = Path(uwsim.__file__).parent
LAYER = {"dynamics": 1, "plant": 2, "controllers": 2, "planning": 2, "navigation": 2, "app": 3, "envs": 4}
"""Rank of each subpackage; the modules at the package root (errors, config, catalog,
solver_output) are the foundation, rank 0. The plant and the controllers are side by side:
neither imports the other at module level; the planner (seed 002) and navigation (sensors
and the filter) sit beside them; the Gymnasium environments wrap the application."""


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _layer(module: str) -> tuple[str, int]:
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in LAYER:
        return parts[1], LAYER[parts[1]]
    return "foundation", 0


def _module_level_imports(path: Path) -> list[str]:
    """The uwsim modules a file imports in its top-level statements (not inside functions)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "uwsim":
                # "from . import frames" imports the module uwsim.<...>.frames
                out += [f"{target}.{a.name}" if (PACKAGE.parent / f"{target}.{a.name}".replace(".", "/")).with_suffix(".py").exists()
                        else target for a in node.names]
        elif isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.split(".")[0] == "uwsim"]
    return out


SOURCES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_imports_a_higher_layer(path):
    """Module-level imports go down or sideways within a layer, never up; plant and controllers
    never import each other at module level (the controllers' one use of the plant, building an
    actuator model outside a run, imports it inside that function)."""
    own, rank = _layer(_module_name(path))
    for target in _module_level_imports(path):
        layer, target_rank = _layer(target)
        assert target_rank <= rank, f"{path.name} ({own}) imports {target} ({layer})"
        assert {own, layer} != {"plant", "controllers"}, f"{path.name} ({own}) imports {target} ({layer})"


CONTROLLER_MODULES = sorted(p.stem for p in (PACKAGE / "controllers").glob("*.py") if p.stem != "__init__")


def test_importing_a_controller_does_not_load_mujoco():
    """Each controller module and the controllers package, each in a fresh interpreter."""
    for module in ["uwsim.controllers", *(f"uwsim.controllers.{m}" for m in CONTROLLER_MODULES)]:
        code = f"import sys, {module}; print('mujoco' in sys.modules)"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        assert out.stdout.strip() == "False", module


def test_a_run_imports_only_its_own_controller():
    """Start-up: building a PID scenario's run (fresh interpreter) imports neither the MPCs'
    modules nor the plan's, and a shipped controller class is still importable by name."""
    code = ("import sys, tempfile, pathlib\n"
            "from uwsim.app.runner import Run\n"
            "from uwsim.app.scenario import load_scenario\n"
            "Run(load_scenario('odin_station_keeping'), pathlib.Path(tempfile.mkdtemp()), progress=False)\n"
            "heavy = ['uwsim.controllers.' + m for m in ('linear_mpc', 'nmpc', 'plan_playback', 'pointmass_mpc')]\n"
            "print([m for m in heavy if m in sys.modules])\n"
            "from uwsim.controllers import LinearMPCController, CONTROLLER_TYPES\n"
            "print(CONTROLLER_TYPES['linear_mpc'][1] is LinearMPCController)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["[]", "True"], out.stdout


def test_actuator_model_from_the_plants_actuators_compiles_nothing(monkeypatch):
    """With the plant's ActuatorSet the MPC's actuator model copies its specifications."""
    from uwsim import Simulator, load_params
    from uwsim.controllers.mpc_common import actuator_input_map
    from uwsim.plant import mjutil

    plant_actuators = Simulator("lauv").actuators

    def refuse(**kwargs):
        raise AssertionError("compiled a model")

    monkeypatch.setattr(mjutil, "compile_model", refuse)
    input_map = actuator_input_map(load_params("lauv"), plant_actuators)
    assert input_map.names == plant_actuators.names
    assert input_map.actuators is not plant_actuators  # its own state, never the plant's

