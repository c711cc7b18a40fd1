"""The ``planner`` node's core beyond ``ros.planning.PlannerCore`` (state and
request handling): the ``/planner/plan`` answer (PlanGraspResponse, counted on
/diagnostics) and the robot calls of ``execute: true``, given as callables so
pytest drives it with fakes and no master.

Robot (``execute: true``): the trajectory through the FollowJointTrajectory
action ``execute_action`` (the sim's or a real Baxter's; empty: the service
``execute_service`` instead), the gripper through ``gripper_service``, each
call given up after ``service_timeout`` s (a trajectory: its duration + that).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from tradedctl.ros.planning import trajectory_msg


class PlannerService:
    def __init__(self, core, execute: Callable, gripper: Callable, diag=None,
                 log: Callable[[str], None] = lambda s: None, warn: Callable[[str], None] = lambda s: None,
                 now: Callable[[], float] | None = None):
        """``execute(PlanResult) -> (ok, message)``, ``gripper(closed) -> (ok, message)``;
        ``now()``: the graph's clock (s), for the age of the poses each plan starts from."""
        self.core, self.execute, self.gripper, self.diag = core, execute, gripper, diag
        self.log, self.warn, self.now = log, warn, now
        #: age (s) of the object poses at each plan: now minus the stamp of their objects_state
        self.pose_ages = []

    def pose_age(self):
        """Age of the poses a plan starts from now (None without poses or a clock); kept in
        ``pose_ages`` and shown on /diagnostics (last, median, p95)."""
        stamp = getattr(self.core, "poses_stamp", None)
        if stamp is None or self.now is None:
            return None
        age = float(self.now()) - stamp
        self.pose_ages.append(age)
        if self.diag is not None and hasattr(self.diag, "value"):
            a = np.array(self.pose_ages)
            self.diag.value("pose age at plan (s): last", f"{age:.3f}")
            self.diag.value("pose age at plan (s): median", f"{np.median(a):.3f}")
            self.diag.value("pose age at plan (s): p95", f"{np.percentile(a, 95):.3f}")
        return age

    def on_plan(self, req):
        from tradedctl.srv import PlanGraspResponse
        age = self.pose_age()
        ok, msg, res = self.core.handle(req.object_name, req.direction, req.motion, req.execute,
                                        self.execute, self.gripper)
        what = f"{req.object_name}/{req.direction}/{req.motion}"
        (self.log if ok else self.warn)(f"{what}: {msg}" + ("" if age is None else f" (pose age {age:.3f} s)"))
        if self.diag is not None:
            self.diag.count("plans ok" if ok else "plans failed")
            if not ok:
                self.diag.error(f"{what}: {msg}")
        out = PlanGraspResponse(success=ok, message=msg)
        if res is not None:
            out.planning_time = float(res.planning_time)
            if res.success:
                out.trajectory = trajectory_msg(res.joint_names, res.times, res.positions, res.velocities)
                out.min_clearance = float(res.min_clearance)
        return out


def ros_robot(P: dict, call):
    """(execute, gripper) callables on ROS from the node's parameters: the action
    ``execute_action`` (or the service ``execute_service``) and ``gripper_service``,
    through ``call`` (a ``ros.calls.Caller``)."""
    from std_srvs.srv import SetBool
    from tradedctl.srv import ExecuteTrajectory
    action = None
    if P["execute_action"]:
        from tradedctl.ros.trajectory_client import ActionExecutor
        action = ActionExecutor(P["execute_action"], goal_time_tolerance=float(P["goal_time_tolerance"]))

    def execute(res):
        if action is not None:
            return action(res)
        r, err = call(P["execute_service"], ExecuteTrajectory,
                      trajectory_msg(res.joint_names, res.times, res.positions, res.velocities),
                      timeout=float(res.duration) + call.timeout)
        return not err, err or r.message

    def gripper(closed):
        r, err = call(P["gripper_service"], SetBool, bool(closed))
        return not err, err or r.message
    return execute, gripper
