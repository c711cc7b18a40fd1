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

from tradedctl.ros.planning import trajectory_msg


class PlannerService:
    def __init__(self, core, execute: Callable, gripper: Callable, diag=None,
                 log: Callable[[str], None] = lambda s: None, warn: Callable[[str], None] = lambda s: None):
        """``execute(PlanResult) -> (ok, message)``, ``gripper(closed) -> (ok, message)``."""
        self.core, self.execute, self.gripper, self.diag = core, execute, gripper, diag
        self.log, self.warn = log, warn

    def on_plan(self, req):
        from tradedctl.srv import PlanGraspResponse
        ok, msg, res = self.core.handle(req.object_name, req.direction, req.motion, req.execute,
                                        self.execute, self.gripper)
        what = f"{req.object_name}/{req.direction}/{req.motion}"
        (self.log if ok else self.warn)(f"{what}: {msg}")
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
