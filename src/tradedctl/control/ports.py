"""The four ports of a pick (perception, intent, planner, robot) and the records
that cross them.

The pick state machine (``control/pick.py``) talks only to these. Two sets of
adapters implement them: library objects in one process
(``control/adapters.py``: World, ObjectInitializer, MultiObjectTracker,
IntentPredictor, GraspPlanner) and ROS topics and services
(``ros/traded_control.py``). Poses are ``T_base_obj`` (4x4, Baxter's base
frame) on every port; times are seconds on the driver's clock.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Protocol, Sequence, Tuple

import numpy as np


@dataclass(frozen=True)
class IntentEstimate:
    """One intent estimate (the ``Intent`` message's fields): the lists in the same
    order, the predicted goal and whether the goal rule (the intent side's one,
    ``intent.goal``) has identified it."""
    object_names: Tuple[str, ...]
    object_probabilities: Tuple[float, ...]
    directions: Tuple[str, ...]
    direction_probabilities: Tuple[float, ...]
    object_name: str
    direction: str
    goal_identified: bool

    @classmethod
    def of(cls, r) -> "IntentEstimate":
        """From an ``Intent`` message or an ``IntentResult`` (same field names)."""
        return cls(tuple(r.object_names), tuple(float(p) for p in r.object_probabilities), tuple(r.directions),
                   tuple(float(p) for p in r.direction_probabilities), str(r.object_name), str(r.direction),
                   bool(r.goal_identified))


@dataclass
class Plan:
    """A planned motion. ``trajectory`` is the adapter's own (the robot port that
    belongs with the planner port executes it); ``duration`` its length in s."""
    success: bool
    message: str = ""
    planning_time: float = 0.0
    trajectory: Any = None
    duration: float = 0.0


@dataclass
class Found:
    """What a find answered: poses of the objects it found, why the rest were not."""
    poses: Dict[str, np.ndarray] = field(default_factory=dict)
    message: str = ""


@dataclass
class Gripper:
    """A gripper command's answer; ``holding`` None when the robot cannot tell."""
    ok: bool
    message: str = ""
    holding: Optional[bool] = None


class Perception(Protocol):
    def objects(self) -> Dict[str, np.ndarray]:
        """The tracker's current estimates, {name: T_base_obj}."""

    def find(self, names: Sequence[str]) -> Found:
        """Detect ``names`` again in the current frame (never raises)."""

    def track(self, names: Sequence[str]) -> str:
        """Restart tracking on ``names``: from the last find where it found them,
        else from the current estimate. '' or why it failed."""


class Intent(Protocol):
    def reset(self) -> None:
        """A new demonstration."""


class Planner(Protocol):
    def plan(self, object_name: str, direction: str, motion: str) -> Plan:
        """Plan ``motion`` (grasp | retrieve) from the robot's current state (never raises)."""


class Robot(Protocol):
    def execute(self, plan: Plan) -> Tuple[bool, str]:
        """Run a planned trajectory to its end: (ok, message)."""

    def gripper(self, closed: bool) -> Gripper:
        """Close (grasp) or open (release) the gripper."""

    def back_out(self, plan: Plan) -> Tuple[bool, str]:
        """Run an executed plan's trajectory backwards, from its end to its start (optional:
        the pick machine backs out of a grasp that carried nothing away when there is one)."""


class Clock(Protocol):
    def now(self) -> float:
        """The driver's time, s."""
