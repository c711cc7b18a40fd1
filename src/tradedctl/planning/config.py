"""The planner's parameters and its answer (``PlanResult``).

``PlannerConfig.from_dict`` is strict: a key that is not a parameter is an
error naming it (config/planner.yaml's ``planner:`` block, the planner node's
``~planner`` parameters).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import numpy as np

from tradedctl.params import check_params


@dataclass
class PlannerConfig:
    arm: str = "right"
    steps: int = 24
    approach_steps: int = 5
    lift_steps: int = 6
    lift_height: float = 0.12
    margin: float = 0.02
    finger_table_margin: float = 0.013
    body_margin: float = 0.01          # arm vs Baxter's own torso / pedestal
    dropoff_position: tuple = (0.45, -0.55, 0.12)
    dropoff_min_height: float = 0.10   # held object's lowest point above the table top at the drop-off
    upright_tolerance: float = 90.0    # deg: perceived poses tilted less are stood upright on the table
    max_candidates: int = 4
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    time_limit: float = 5.0
    max_iters: int = 25

    @classmethod
    def from_dict(cls, d: dict | None):
        """ValueError naming any key that is not a parameter."""
        known = check_params(d, [f.name for f in fields(cls)], "planner")
        if "dropoff_position" in known:
            known["dropoff_position"] = tuple(float(v) for v in known["dropoff_position"])
        return cls(**known)


@dataclass
class PlanResult:
    success: bool
    message: str
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    joint_names: list = field(default_factory=list)
    planning_time: float = 0.0
    min_clearance: float = float("nan")
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    duration: float = 0.0
    grasp_label: str = ""
    T_grasp: np.ndarray | None = None
    approach_start: int = -1          # waypoint index where the approach begins (grasp)
    iterations: int = 0
    timing: dict = field(default_factory=dict)


def failed(message: str, t0: float, joint_names, **kw) -> PlanResult:
    """A failed plan, its planning time counted from ``t0`` (perf_counter)."""
    return PlanResult(False, message, joint_names=list(joint_names), planning_time=time.perf_counter() - t0, **kw)
