"""A scenario's plant as a run (:mod:`uwsim.app.runner`) and a Gymnasium environment
(:mod:`uwsim.envs`) both drive it: built from the scenario file (vehicle, physics step,
integrator, current, seed, vehicle overrides, obstacles and ships), restarted with the
scenario's faults, its ships placed where their paths have them at each control step, and a
controller's :class:`uwsim.controllers.Command` applied to it.
"""

from __future__ import annotations

import math

import numpy as np

from ..controllers.base import Command
from ..dynamics.currents import (ConstantCurrent, CurrentModel, FieldCurrent, GaussMarkovChannel,
                                 GaussMarkovCurrent)
from ..plant.allocation import AllocationResult
from ..plant.geoms import mocap_index, put_mocap
from ..plant.pointmass import make_plant
from .scenario import CurrentSpec, Scenario
from .world import compose_scene


def current_from_spec(spec: CurrentSpec) -> CurrentModel:
    """The current model a scenario's [current] table describes."""
    if spec.type == "none":
        return ConstantCurrent()
    if spec.type == "constant":
        return ConstantCurrent(spec.velocity)
    if spec.type == "gauss_markov":
        d = spec.direction_deg
        return GaussMarkovCurrent(  # a speed is never negative: its lower bound is at least 0
            speed=GaussMarkovChannel(spec.speed.mean, spec.speed.sigma, spec.speed.tau, max(spec.speed.lo, 0.0),
                                     spec.speed.hi),
            direction=GaussMarkovChannel(math.radians(d.mean), math.radians(d.sigma), d.tau,
                                         math.radians(d.lo), math.radians(d.hi)),
            sample_period=spec.sample_period)
    base, amp, w = np.array(spec.velocity), np.array(spec.amplitude), 2 * math.pi / spec.period
    if spec.type == "tidal":
        return FieldCurrent(lambda t, p: base + amp * math.sin(w * t),
                            lambda t, p: amp * w * math.cos(w * t))
    # jet (seed 001): u_c = A exp(-((y - y0)/width)^2) cos(2 pi t / period), northward
    y0, width = spec.center_east, spec.width

    def jet(t, p):
        return base + amp * math.exp(-(((p[1] - y0) / width) ** 2)) * math.cos(w * t)

    return FieldCurrent(jet)


class ScenarioPlant:
    """The plant of a scenario (:attr:`sim`: a :class:`uwsim.Simulator`, or the point mass its
    vehicle folder declares) and its ships (:attr:`ships`, mocap bodies of the scene)."""

    def __init__(self, scenario: Scenario):
        s = scenario
        xml, self.ships = compose_scene(s)
        self.sim = make_plant(s.vehicle, dt=s.physics.dt, integrator=s.physics.integrator,
                              current=current_from_spec(s.current), seed=s.seed, xml=xml,
                              overrides=dict(s.vehicle_overrides) or None)
        self.faults = s.faults
        self._ship_mocaps = [(ship, mocap_index(self.sim.model, ship.name)) for ship in self.ships]

    def reset(self, eta, nu) -> None:
        """Restart at pose eta (NED, rad) and body velocity nu (FRD) with the scenario's faults scheduled."""
        self.sim.reset(eta, nu)
        for fault in self.faults:
            self.sim.set_fault(fault.actuator, fault.value, fault.time)

    def place_ships(self, t: float) -> dict:
        """Put each ship's mocap body where its path has it at time t (s); {name: (NED position m,
        heading rad)}."""
        poses = {}
        for ship, mocap in self._ship_mocaps:
            p_n, psi = ship.pose_at(t)
            put_mocap(self.sim.data, mocap, p_n, psi)  # (Simulator.set_mocap_pose, its lookup and checks done once)
            poses[ship.name] = (p_n, psi)
        return poses

    def actuate(self, command: Command, allocator: str) -> AllocationResult | None:
        """Apply a checked command (``wrench_b`` a 6-vector): actuator commands go to the actuators
        and its wrench to the body; a wrench alone goes to the body (``allocator`` "none") or,
        through the allocator ("qp", "pinv"), to the actuators (its report returned)."""
        sim = self.sim
        if command.actuators is not None:
            sim.apply_body_wrench(command.wrench_b)
            sim.set_actuator_commands(command.actuators)
        elif allocator == "none":
            sim.apply_body_wrench(command.wrench_b)
        else:
            sim.apply_body_wrench(np.zeros(6))
            return sim.set_desired_wrench(command.wrench_b, allocator)
        return None
