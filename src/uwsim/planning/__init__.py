"""Motion planning for ODIN-like vehicles (seed 002): decoupling vector fields, their
concatenation timed under the thrusters' limits, and time-efficient open-loop thrust
strategies (STPP). Plans are executed by the ``plan`` controller
(:mod:`uwsim.controllers.plan_playback`)."""

from .dynamics import Actuation, required_wrench
from .motions import plan_motion
from .segments import DecouplingPlan, Limits, PlanInfeasible, Segment
from .vector_fields import decoupling_check

__all__ = ["Actuation", "DecouplingPlan", "Limits", "PlanInfeasible", "Segment", "decoupling_check",
           "plan_motion", "required_wrench"]
