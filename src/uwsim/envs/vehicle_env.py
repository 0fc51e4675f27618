"""A Gymnasium environment of one scenario: the vehicle, its water, ships and faults.

The plant is the same :class:`uwsim.Simulator` a ``uwsim run`` drives, built, restarted,
its ships moved and its commands applied by the same code
(:class:`uwsim.app.scenario_plant.ScenarioPlant`: vehicle, vehicle overrides, physics step,
integrator, current, obstacles, ships, faults); the agent takes the place of the scenario's
controller, one action per control period (``[control] dt``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..dynamics import frames
from ..errors import ConfigError, SimulationDiverged
from ..app.scenario import Scenario, load_scenario
from ..app.scenario_plant import ScenarioPlant
from ..controllers.base import Command
from ..plant.simulator import Simulator

TASKS = ("waypoints", "station_keeping")
ACTIONS = ("actuators", "wrench")
REFERENCE_FIN_SPEED_M_S = 2.0
"""Surge speed through the water (m/s) at which a fin's lift sets the default wrench scale."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (per control step).

    waypoints: ``progress * (d_before - d_after) [m] + reached * (1 on reaching a waypoint)
    - effort * mean(action^2) - diverged * (1 if the run diverged)``;
    station keeping: ``-(position * |p - p_ref| [m] + heading * |psi - psi_ref| [rad])
    - effort * mean(action^2) - diverged * (...)``.
    """

    progress: float = 1.0
    reached: float = 10.0
    position: float = 1.0
    heading: float = 0.5
    effort: float = 0.01
    diverged: float = 100.0


class UnderwaterEnv(gym.Env):
    """One uwsim scenario as a Gymnasium environment.

    Args:
        scenario: a :class:`uwsim.app.scenario.Scenario`, a scenario file path or a shipped name.
        task: "waypoints" (reach the scenario's waypoints in turn), "station_keeping" (hold
            the first waypoint, or the start when there is none, and its heading) or None:
            waypoints when the first waypoint is farther from the start than its tolerance.
        action: "actuators" (one command per actuator) or "wrench" (a body wrench, shared out
            by the scenario's allocator, "qp" when the scenario says "none").
        wrench_scale: the wrench of action +1 per component [X, Y, Z (N), K, M, N (N m)];
            default: what the actuators give at their limits (fins at 2 m/s).
        initial_noise: (position m, angle deg) half-widths of the uniform noise added to the
            scenario's start at each reset.
        reward: :class:`RewardWeights`.
        max_position_error_m: station keeping ends (terminated) beyond this distance.
        render_mode: None or "rgb_array" (MuJoCo's renderer, chase camera, width x height).

    Action: ``Box(-1, 1, (n,), float32)``. With ``action="actuators"`` component i is
    actuator i (``env.unwrapped.actuator_names``: thrusters, then fins) as a fraction of
    its limit: +1 its largest command, -1 its most negative one (0 is always a zero
    command): thrust (N) or rotor speed (rad/s), fin angle (rad). With ``action="wrench"``
    it is the body wrench (FRD, about the body origin) divided by ``wrench_scale``.

    Observation: ``Box(-inf, inf, (18 + n_actuators,), float32)``:

    - [0:3] the target's position relative to the vehicle, in the body frame FRD (m);
    - [3] depth, NED z (m);
    - [4:7] sin and [7:10] cos of roll, pitch, yaw (ZYX Euler);
    - [10:13] body velocity u, v, w (m/s); [13:16] p, q, r (rad/s), FRD;
    - [16:18] sin and cos of the heading error (rad): the target's heading, or the bearing
      to the target when it has none;
    - [18:] actuator outputs (what they produce now) as a fraction of their limits.

    Episodes end (``terminated``) when the last waypoint is reached, the station is lost
    or the simulation diverges, and are cut (``truncated``) at the scenario's duration.
    ``info``: ``t`` (s), ``eta`` (NED m, rad), ``nu``, ``target_index``, ``distance_m``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, scenario: Scenario | str | Path, *, task: str | None = None, action: str = "actuators",
                 wrench_scale=None, initial_noise: tuple[float, float] = (0.5, 5.0),
                 reward: RewardWeights = RewardWeights(), max_position_error_m: float = 20.0,
                 render_mode: str | None = None, width: int = 320, height: int = 240):
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        s = self.scenario
        if action not in ACTIONS:
            raise ConfigError(f"unknown action {action!r}; expected one of {list(ACTIONS)}", field="action")
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode {render_mode!r}; expected None or 'rgb_array'",
                              field="render_mode")
        self.plant = ScenarioPlant(s)
        if not isinstance(self.plant.sim, Simulator):
            raise ConfigError(f"the environments drive a MuJoCo vehicle; {s.vehicle!r} is the point-mass model",
                              field="vehicle")
        self.sim, self.ships = self.plant.sim, self.plant.ships
        self.task = _choose_task(s, task)
        self.action_kind = action
        self.allocator = s.control.allocator if s.control.allocator != "none" else "qp"
        self.reward_weights = reward
        self.max_position_error_m = float(max_position_error_m)
        self.initial_noise = (float(initial_noise[0]), math.radians(float(initial_noise[1])))
        self.render_mode, self._size = render_mode, (int(width), int(height))
        self._renderer = None

        acts = self.sim.actuators
        self.actuator_names = acts.names
        self._cmd_hi = np.array([t.command_max for t in acts.thrusters] + [f.angle_limit for f in acts.fins])
        self._cmd_lo = np.array([t.command_min for t in acts.thrusters] + [-f.angle_limit for f in acts.fins])
        self._out_hi = np.array([t.thrust_max for t in acts.thrusters] + [f.angle_limit for f in acts.fins])
        self._out_lo = np.array([t.thrust_min for t in acts.thrusters] + [-f.angle_limit for f in acts.fins])
        self.wrench_scale = (self._default_wrench_scale() if wrench_scale is None
                             else np.asarray(wrench_scale, dtype=float).reshape(6))
        n_act = acts.n if action == "actuators" else 6
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (18 + acts.n,), np.float32)
        self._targets = _targets_of(s, self.task)
        self._target_index = 0
        self._distance = 0.0

    # ------------------------------------------------------------------ set-up
    def _default_wrench_scale(self) -> np.ndarray:
        """|wrench| per component at the actuators' limits (fins at REFERENCE_FIN_SPEED_M_S)."""
        acts = self.sim.actuators
        thrust = np.maximum(np.abs(self._out_lo[:acts.n_thrusters]), np.abs(self._out_hi[:acts.n_thrusters]))
        scale = np.abs(acts.B_thrusters) @ thrust
        allocator = self.sim.allocator(self.allocator)
        nu_r = np.array([REFERENCE_FIN_SPEED_M_S, 0, 0, 0, 0, 0])
        lift = allocator.fin_gain(nu_r) * np.array([min(f.angle_limit, f.stall_angle) for f in acts.fins])
        scale = scale + np.abs(allocator.B[:, acts.n_thrusters:]) @ lift
        return np.where(scale > 0, scale, 1.0)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Restart at the scenario's start plus uniform noise; returns (observation, info)."""
        super().reset(seed=seed)
        s = self.scenario
        eta = np.array(s.initial.eta, dtype=float)
        dp, da = self.initial_noise
        eta[:3] += self.np_random.uniform(-dp, dp, 3)
        eta[5] += self.np_random.uniform(-da, da)
        self.sim.seed = int(self.np_random.integers(2**31 - 1))  # the current's random processes
        self.plant.reset(eta, s.initial.nu)
        self.plant.place_ships(self.sim.time)
        self._target_index = 0
        self._distance = self._target_distance()
        return self._observation(), self._info()

    def step(self, action):
        """Hold ``action`` for one control period; returns (obs, reward, terminated, truncated, info)."""
        a = np.clip(np.asarray(action, dtype=float).reshape(self.action_space.shape), -1.0, 1.0)
        self._actuate(a)
        w = self.reward_weights
        effort = w.effort * float(np.mean(a * a))
        try:
            self.sim.step(self.scenario.substeps)
        except SimulationDiverged as exc:
            info = self._info() | {"diverged": str(exc)}
            return self._observation(), -w.diverged - effort, True, False, info
        self.plant.place_ships(self.sim.time)
        reward, terminated = self._task_reward()
        truncated = (not terminated) and self.sim.time >= self.scenario.duration - 1e-9
        return self._observation(), reward - effort, terminated, truncated, self._info()

    def render(self):
        """An RGB image (height, width, 3) of the vehicle from the chase camera."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from ..app.render import FrameRenderer

            self._renderer = FrameRenderer(self.sim, self.scenario, width=self._size[0], height=self._size[1])
        remaining = self._targets[self._target_index:]
        return self._renderer.render(camera="chase", waypoints_n=np.array([t[0] for t in remaining]),
                                     waypoint_radius_m=max(remaining[0][1], 0.05))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ parts
    def _actuate(self, a: np.ndarray) -> None:
        """The action as a command (actuator fractions of their limits, or a scaled wrench) to the plant."""
        if self.action_kind == "actuators":
            command = Command(wrench_b=np.zeros(6), actuators=np.where(a >= 0, a * self._cmd_hi, -a * self._cmd_lo))
        else:
            command = Command(wrench_b=a * self.wrench_scale)
        self.plant.actuate(command, self.allocator)

    def _target_distance(self) -> float:
        return float(np.linalg.norm(self._targets[self._target_index][0] - self.sim.eta[:3]))

    def _task_reward(self) -> tuple[float, bool]:
        """(reward before the effort term, terminated) after a step."""
        w, eta = self.reward_weights, self.sim.eta
        if self.task == "station_keeping":
            p_ref, _, psi_ref = self._targets[0]
            error = float(np.linalg.norm(eta[:3] - p_ref))
            heading = abs(frames.wrap_angle(eta[5] - psi_ref)) if psi_ref is not None else 0.0
            return -(w.position * error + w.heading * heading), error > self.max_position_error_m
        distance = self._target_distance()
        reward = w.progress * (self._distance - distance)
        self._distance = distance
        if distance <= self._targets[self._target_index][1]:
            reward += w.reached
            if self._target_index == len(self._targets) - 1:
                return reward, True
            self._target_index += 1
            self._distance = self._target_distance()
        return reward, False

    def _observation(self) -> np.ndarray:
        eta, nu = self.sim.eta, self.sim.nu
        p_ref, _, psi_ref = self._targets[self._target_index]
        d_n = p_ref - eta[:3]
        d_b = frames.rotation_from_euler(*eta[3:]).T @ d_n
        if psi_ref is None:
            psi_ref = math.atan2(d_n[1], d_n[0])
        heading_error = frames.wrap_angle(psi_ref - eta[5])
        outputs = np.concatenate([self.sim.thrusts, self.sim.fin_angles])
        scale = np.where(outputs >= 0, self._out_hi, -self._out_lo)
        fraction = outputs / np.where(scale > 0, scale, 1.0)
        obs = np.concatenate([d_b, [eta[2]], np.sin(eta[3:]), np.cos(eta[3:]), nu,
                              [math.sin(heading_error), math.cos(heading_error)], fraction])
        return obs.astype(np.float32)

    def _info(self) -> dict:
        return {"t": self.sim.time, "eta": self.sim.eta, "nu": self.sim.nu,
                "target_index": self._target_index, "distance_m": self._target_distance()}


def _choose_task(s: Scenario, task: str | None) -> str:
    if task is not None:
        if task not in TASKS:
            raise ConfigError(f"unknown task {task!r}; expected one of {list(TASKS)}", field="task")
        return task
    if s.waypoints:
        first = s.waypoints[0]
        if np.linalg.norm(np.array(first.position) - np.array(s.initial.position)) > first.tolerance:
            return "waypoints"
    return "station_keeping"


def _targets_of(s: Scenario, task: str) -> list[tuple[np.ndarray, float, float | None]]:
    """(position NED m, tolerance m, heading rad or None) of each target of the task."""
    def heading(w):
        return None if w.heading_deg is None else math.radians(w.heading_deg)

    if task == "waypoints":
        if not s.waypoints:
            raise ConfigError(f"task 'waypoints' needs waypoints; scenario {s.name!r} has none", field="task")
        return [(np.array(w.position, dtype=float), w.tolerance, heading(w)) for w in s.waypoints]
    if s.waypoints:
        w = s.waypoints[0]
        return [(np.array(w.position, dtype=float), w.tolerance, heading(w) if w.heading_deg is not None
                 else math.radians(s.initial.euler_deg[2]))]
    return [(np.array(s.initial.position, dtype=float), 0.0, math.radians(s.initial.euler_deg[2]))]
