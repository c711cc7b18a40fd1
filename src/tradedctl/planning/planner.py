"""The grasp planner: grasp candidates -> IK -> SQP path -> toppra timing.

``GraspPlanner().plan(q_start, object_poses_base, target, direction,
motion)`` returns a ``PlanResult``; bad input (unknown object, direction or
motion, a start state in collision, an unreachable goal, no poses) gives
``success=False`` with the reason, never an exception.

Perceived poses are first stood upright on the table (``grasps.upright_pose``
with ``upright_tolerance``, 90 deg: in the teleoperation task every object
stands, but the particle tracker's orientation of the teapot and the brick
is at times tipped by 20-90 deg while its centre is right within ~2 cm;
a teapot tracked 88 deg tipped was missed with its own tilt and lifted when
stood upright).

* ``grasp``: a free motion to the pre-grasp pose (10 cm back along the
  approach axis, ``grasps.py``), then a straight approach over the last
  ``approach_steps`` waypoints (the TCP pose is constrained on the line at
  each of them). Collisions: every arm body against the table and the other
  objects (``margin``), and against the target too except the fingers
  during the approach (they must go round it).
* ``retrieve``: the target is held (attached to the TCP at the pose it has
  now); a straight lift of ``lift_height`` over the first ``lift_steps``
  waypoints (the hand's, fingers' and held object's margin to the table
  grows from 0 to ``margin`` over them: a low grasp starts inside it), then a free motion to the drop-off pose (``dropoff_position``
  with the grasp orientation, rotated about the vertical if needed, raised
  so that the held object's lowest point stays ``dropoff_min_height`` above
  the table top: a jug held at its rim would otherwise hang at table level
  beside the table), the held object avoiding the table and the others.

The planner is split by idea: ``request.py`` (validation), ``margins.py``
(the margin policy, collision screens, the start-collision escape),
``ranking.py`` (grasp candidates by IK), ``motions.py`` (the grasp and
retrieve builders, result assembly), ``config.py`` (parameters, strict, and
``PlanResult``); this module is the facade.
"""

from __future__ import annotations

import time

import numpy as np

from tradedctl.planning import grasps as grasp_lib
from tradedctl.planning.collision import CollisionModel
from tradedctl.planning.config import PlannerConfig, PlanResult, failed
from tradedctl.planning.kinematics import ArmKinematics
from tradedctl.planning.margins import clearance
from tradedctl.planning.motions import plan_grasp, plan_retrieve
from tradedctl.planning.optimizer import PathOptimizer, SQPOptions
from tradedctl.planning.request import MOTIONS, validate
from tradedctl.planning.timing import time_path
from tradedctl.scene import baxter

__all__ = ["GraspPlanner", "PlannerConfig", "PlanResult", "MOTIONS"]


class GraspPlanner:
    def __init__(self, config: PlannerConfig | dict | None = None):
        self.cfg = config if isinstance(config, PlannerConfig) else PlannerConfig.from_dict(config)
        self.kin = ArmKinematics(self.cfg.arm)
        self.model = CollisionModel(self.kin)
        self.opt = PathOptimizer(self.model, SQPOptions(margin=self.cfg.margin,
                                                        time_limit=self.cfg.time_limit,
                                                        max_iters=self.cfg.max_iters))
        self.joint_names = self.kin.joint_names
        self.rest = baxter.named_pose("neutral", self.cfg.arm)
        time_path(np.linspace(self.rest, self.rest + 0.1, 3), self.cfg.arm)  # warm up toppra

    def validate(self, q_start, poses, target, direction, motion):
        """None when the request can be planned, else why not (``request.validate``)."""
        return validate(self.kin, q_start, poses, target, direction, motion)

    def fail(self, msg, t0, **kw) -> PlanResult:
        return failed(msg, t0, self.joint_names, **kw)

    def clearance(self, positions, exclude=(), skip=None, active: float = 0.1) -> float:
        """Smallest robot-obstacle distance (m) along ``positions`` (``margins.clearance``)."""
        return clearance(self.model, positions, exclude, skip, active)

    def plan(self, q_start, object_poses_base: dict, target: str, direction: str = "top",
             motion: str = "grasp") -> PlanResult:
        t0 = time.perf_counter()
        try:
            err = self.validate(q_start, object_poses_base, target, direction, motion)
            if err:
                return self.fail(err, t0)
            q0 = np.asarray(q_start, dtype=float)
            # objects stand on the table: the tracker's small tilt and height errors removed
            tol = np.deg2rad(self.cfg.upright_tolerance)
            poses = {n: grasp_lib.upright_pose(n, T, tolerance=tol) for n, T in object_poses_base.items()}
            if motion == "grasp":
                return plan_grasp(self, q0, poses, target, direction, t0)
            return plan_retrieve(self, q0, poses, target, t0)
        except Exception as e:  # never let bad data kill the caller
            return self.fail(f"planner error: {type(e).__name__}: {e}", t0)
