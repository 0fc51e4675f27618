"""The composed-scene cache (uwsim.app.world): the cached MJCF text is dm_control's composition
of the same files and obstacles, and any change to them composes anew."""

import dataclasses
import shutil
from pathlib import Path

import pytest

from uwsim.app import world
from uwsim.app.scenario import Obstacle, load_scenario
from uwsim.catalog import vehicle_dir


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    """A fresh cache folder and no composed scene in memory."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(world, "_COMPOSED", {})
    return tmp_path / "cache" / "uwsim" / "scenes"


def _static_and_ship(scenario):
    """The scenario with a sphere, a box and a cylinder added to its ship(s)."""
    extra = (Obstacle("rock", "sphere", position=(40.0, -30.0, 20.0), size=(2.5,)),
             Obstacle("wreck", "box", position=(-40.0, 30.0, 30.0), size=(3.0, 1.5, 1.0)),
             Obstacle("pile", "cylinder", position=(60.0, 60.0, 10.0), size=(0.5, 4.0)))
    return dataclasses.replace(scenario, obstacles=scenario.obstacles + extra)


@pytest.mark.parametrize("name", ["odin_goal_ship_traffic", "lauv_open_loop"])
def test_cached_scene_is_the_composed_one(name, empty_cache, monkeypatch):
    s = _static_and_ship(load_scenario(name))
    hulls = [world.ship_from_obstacle(o) for o in s.obstacles if o.type == "ship"]
    composed = world._compose_mjcf(vehicle_dir(s.vehicle) / "scene.xml", s.obstacles, hulls)
    first, ships = world.compose_scene(s)  # a miss: composed and stored
    assert first == composed and [sh.name for sh in ships] == [o.name for o in s.obstacles if o.type == "ship"]
    assert len(list(empty_cache.glob("*.xml"))) == 1
    monkeypatch.setattr(world, "_COMPOSED", {})  # as a new process: from the disk, without dm_control

    def no_composing(*args):
        raise AssertionError("composed again")

    monkeypatch.setattr(world, "_compose_mjcf", no_composing)
    assert world.compose_scene(s)[0] == composed
    for stored in empty_cache.glob("*.xml"):
        stored.unlink()
    assert world.compose_scene(s)[0] == composed  # still from memory


def test_any_change_composes_anew(tmp_path, empty_cache):
    folder = tmp_path / "lauv"
    shutil.copytree(vehicle_dir("lauv"), folder)
    scene = folder / "scene.xml"
    rock = Obstacle("rock", "sphere", position=(40.0, -30.0, 20.0), size=(2.5,))
    key = world.scene_key(scene, (rock,))
    assert world.scene_key(scene, (rock,)) == key
    assert world.scene_key(scene, ()) != key
    assert world.scene_key(scene, (dataclasses.replace(rock, position=(40.0, -30.0, 20.5)),)) != key
    assert world.scene_key(scene, (dataclasses.replace(rock, size=(2.6,)),)) != key
    included = folder / "lauv.xml"
    included.write_text(included.read_text().replace("<mujoco", "<mujoco ", 1))  # an included file's bytes
    assert world.scene_key(scene, (rock,)) != key


@pytest.mark.parametrize("quote", ['"', "'"])
def test_a_scene_naming_files_outside_its_folder_is_not_cached(tmp_path, empty_cache, quote):
    folder = tmp_path / "vehicles" / "lauv"
    shutil.copytree(vehicle_dir("lauv"), folder)
    shutil.move(folder / "lauv.xml", tmp_path / "vehicles" / "lauv.xml")
    scene = folder / "scene.xml"
    scene.write_text(scene.read_text().replace('file="lauv.xml"', f"file={quote}../lauv.xml{quote}"))
    assert world.scene_key(scene, ()) is None


def test_a_folder_that_cannot_be_read_has_no_cache_key(tmp_path, empty_cache, monkeypatch):
    """A file of the vehicle's folder that fails to read (here every read raises, as for a file
    removed between the listing and the read): no key (compose_scene then composes without the cache)."""
    folder = tmp_path / "lauv"
    shutil.copytree(vehicle_dir("lauv"), folder)

    def unreadable(self):
        raise FileNotFoundError(self)

    monkeypatch.setattr(Path, "read_bytes", unreadable)
    assert world.scene_key(folder / "scene.xml", ()) is None
