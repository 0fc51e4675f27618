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
    with pytest.raises(ConfigError, match="'pointmass' is the point-mass model") as error:
        uwsim.envs.make_env("pointmass_aguiar_goal")
    assert error.value.field == "vehicle"


class _Recording:
    """A controller that passes another's commands through and keeps each (the runner's commands)."""

    def __init__(self, controller):
        self.controller, self.commands = controller, []

    def reset(self, context):
        self.controller.reset(context)

    def __call__(self, t, eta, nu):
        command, info = self.controller(t, eta, nu)
        self.commands.append(command)
        return command, info


WRENCH_SCALE = 2.0 ** 14  # a power of two: wrench -> action -> wrench is exact


@pytest.mark.parametrize("name, duration", [("lauv_open_loop", 6.0), ("odin_station_keeping", 3.0)])
def test_env_and_runner_give_the_same_trajectory(tmp_path, name, duration):
    """The scenario through ``uwsim run``'s loop and through the env fed the runner's own commands:
    the same states. lauv_open_loop: actuator commands (propeller, the 5 s rudder step) and a
    ship moving on its lane; odin_station_keeping: PID wrenches through the QP allocator. The env's
    actuator action is a fraction of the command limit, u -> a = u / u_max -> a u_max, at most one
    ulp off per command; carried over 120 control steps of RK4 (states and wrenches of order 1-10)
    that stays near 1e-14, so they agree to 1e-12 (the wrench actions round-trip exactly;
    measured: identical)."""
    import dataclasses

    from uwsim.app.runner import Run
    from uwsim.app.scenario import load_scenario

    sc = load_scenario(name)
    sc = dataclasses.replace(sc, duration=duration).with_outputs(mcap=False, rrd=False, plots=False)
    run = Run(sc, tmp_path / "run", progress=False)
    run.controller = _Recording(run.controller)
    assert run.execute()["status"] == "completed"
    commands = run.controller.commands
    action = "actuators" if commands[0].actuators is not None else "wrench"

    env = uwsim.envs.make_env(sc, action=action, initial_noise=(0.0, 0.0), wrench_scale=np.full(6, WRENCH_SCALE))
    env.reset(seed=0)
    hi, lo = env.unwrapped._cmd_hi, env.unwrapped._cmd_lo
    for command in commands:
        if action == "actuators":
            u = command.actuators
            env.step(np.where(u >= 0, u / hi, -u / lo))
        else:
            env.step(command.wrench_b / WRENCH_SCALE)
    sim, ref = env.unwrapped.sim, run.sim
    assert sim.time == pytest.approx(ref.time, abs=1e-12) and len(commands) == round(duration / sc.control.dt)
    np.testing.assert_allclose(sim.data.qpos, ref.data.qpos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.data.qvel, ref.data.qvel, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.actuators.wrench_b, ref.actuators.wrench_b, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sim.data.mocap_pos, ref.data.mocap_pos)  # the ships at the same places
