"""Gymnasium environments (uwsim.envs): Gymnasium's own checker, a vector env, rewards."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uwsim.envs  # noqa: F401  (registers the environments)
from uwsim.errors import ConfigError


@pytest.mark.parametrize("env_id", ["uwsim/LAUV-Waypoints-v0", "uwsim/ODIN-StationKeeping-v0"])
def test_registered_envs_pass_gymnasiums_checker(env_id):
    env = gymnasium.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    obs2, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert np.isfinite(reward) and not (terminated or truncated)
    assert info["t"] == pytest.approx(env.unwrapped.scenario.control.dt)
    env.close()


def test_scenario_env_from_any_file_with_wrench_actions():
    env = gymnasium.make("uwsim/Scenario-v0", scenario="odin_goal_ship_traffic", action="wrench")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (6,)
    assert env.unwrapped.task == "waypoints"
    env.close()


def test_same_seed_same_episode_and_a_forward_push_makes_progress():
    env = uwsim.envs.make_env("lauv_seed003")
    rewards = []
    for _ in range(2):
        env.reset(seed=11)
        full_ahead = np.zeros(env.action_space.shape, dtype=np.float32)
        full_ahead[0] = 1.0  # propeller at its largest rotor speed, fins centred
        rewards.append([env.step(full_ahead)[1] for _ in range(20)])
    assert rewards[0] == rewards[1]
    # the first waypoint is 40 m ahead: two seconds at full thrust bring the LAUV nearer
    assert sum(rewards[0]) > 1.0


def test_vector_env_steps_all_copies():
    envs = gymnasium.make_vec("uwsim/ODIN-StationKeeping-v0", num_envs=2, vectorization_mode="sync")
    obs, info = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 26)
    assert not np.array_equal(obs[0], obs[1])  # different seeds, different starts
    for _ in range(3):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == (2,) and np.all(np.isfinite(reward))
    envs.close()


def test_rgb_array_render_shows_the_vehicle():
    env = uwsim.envs.make_env("odin_station_keeping", render_mode="rgb_array", width=96, height=72)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (72, 96, 3) and image.dtype == np.uint8
    orange = image[..., 0].astype(int) - image[..., 2] > 60  # ODIN's hull; the water is blue-green
    assert orange[28:44, 40:56].mean() > 0.5  # the chase camera looks at the vehicle
    assert not orange[:8].any() and not orange[-8:].any()
    env.close()


def test_bad_arguments_name_the_field():
    with pytest.raises(ConfigError, match="action"):
        uwsim.envs.make_env("lauv_seed003", action="thrust")
    with pytest.raises(ConfigError, match="task"):
        uwsim.envs.make_env("odin_jet_drift", task="waypoints")
