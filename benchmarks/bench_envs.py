"""Steps per second of the Gymnasium environments (uwsim.envs), random actions, no rendering.

One env step is one control period of the scenario (LAUV waypoints: 0.1 s = 10 physics steps
of RK4 with the propeller and four fins; ODIN station keeping: 0.1 s = 10 physics steps with
eight thrusters), so a step per second is 0.1 s of simulated time. Also a synchronous vector
env of 4 copies (total steps of all copies per second).

    python benchmarks/bench_envs.py [--steps N]
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

import uwsim.envs  # noqa: F401


def steps_per_second(env, steps: int, seed: int = 0) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if np.any(terminated) or np.any(truncated):
            env.reset()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    for env_id in ("uwsim/LAUV-Waypoints-v0", "uwsim/ODIN-StationKeeping-v0"):
        env = gymnasium.make(env_id)
        rate = steps_per_second(env, args.steps)
        sim_s = rate * env.unwrapped.scenario.control.dt
        print(f"{env_id}: {rate:.0f} steps/s ({sim_s:.0f}x real time)")
        env.close()
        envs = gymnasium.make_vec(env_id, num_envs=4, vectorization_mode="sync")
        rate = 4 * steps_per_second(envs, args.steps // 4)
        print(f"{env_id}, 4 copies (sync vector env): {rate:.0f} steps/s in all")
        envs.close()


if __name__ == "__main__":
    main()
