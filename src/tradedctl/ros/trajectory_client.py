"""Run a planned trajectory through a FollowJointTrajectory action (Baxter's, or the sim's).

``ActionExecutor(name)`` is the ``execute_fn`` of ``PlannerCore.handle``: it sends the
trajectory as a ``FollowJointTrajectoryGoal`` (tradedctl's copy of control_msgs'
definition: same md5 sums, so a real Baxter's server at
``/robot/limb/right/follow_joint_trajectory`` accepts it) and waits for the result.
"""
from __future__ import annotations

import actionlib
import rospy
from actionlib_msgs.msg import GoalStatus

from tradedctl.msg import FollowJointTrajectoryAction, FollowJointTrajectoryGoal, JointTolerance
from tradedctl.ros.planning import trajectory_msg

_STATES = {v: k for k, v in vars(GoalStatus).items() if k.isupper() and isinstance(v, int)}


class ActionExecutor:
    """(ok, message) = executor(plan_result). ``goal_time_tolerance`` (s) and optional per-joint
    ``path_tolerance`` / ``goal_tolerance`` (rad, one value for every joint; 0 = the server's
    defaults) go into each goal."""

    def __init__(self, name: str, server_timeout: float = 5.0, goal_time_tolerance: float = 0.2,
                 path_tolerance: float = 0.0, goal_tolerance: float = 0.0, result_margin: float = 30.0):
        self.name = name
        self.server_timeout = float(server_timeout)
        self.goal_time_tolerance = float(goal_time_tolerance)
        self.path_tolerance = float(path_tolerance)
        self.goal_tolerance = float(goal_tolerance)
        self.result_margin = float(result_margin)
        self.client = actionlib.SimpleActionClient(name, FollowJointTrajectoryAction)

    def goal(self, joint_names, times, positions, velocities=None) -> FollowJointTrajectoryGoal:
        return self._goal(trajectory_msg(joint_names, times, positions, velocities))

    def _goal(self, trajectory) -> FollowJointTrajectoryGoal:
        g = FollowJointTrajectoryGoal(trajectory=trajectory)
        g.goal_time_tolerance = rospy.Duration.from_sec(self.goal_time_tolerance)
        for n in trajectory.joint_names:
            if self.path_tolerance:
                g.path_tolerance.append(JointTolerance(name=n, position=self.path_tolerance))
            if self.goal_tolerance:
                g.goal_tolerance.append(JointTolerance(name=n, position=self.goal_tolerance))
        return g

    def __call__(self, res):
        """Run a planner result (joint_names, times, positions, velocities)."""
        g = self.goal(res.joint_names, res.times, res.positions, res.velocities)
        return self._send(g, float(res.times[-1]) if len(res.times) else 0.0)

    def run(self, trajectory):
        """Run a ``trajectory_msgs/JointTrajectory`` as it is."""
        g = self._goal(trajectory)
        pts = trajectory.points
        return self._send(g, pts[-1].time_from_start.to_sec() if pts else 0.0)

    def _send(self, g, duration: float):
        if not self.client.wait_for_server(rospy.Duration(self.server_timeout)):
            return False, f"{self.name}: no action server within {self.server_timeout:.0f} s"
        self.client.send_goal(g)
        if not self.client.wait_for_result(rospy.Duration(duration + self.goal_time_tolerance + self.result_margin)):
            self.client.cancel_goal()
            return False, f"{self.name}: no result within {duration + self.result_margin:.0f} s (goal cancelled)"
        state = self.client.get_state()
        r = self.client.get_result()
        text = (r.error_string if r is not None else "") or self.client.get_goal_status_text()
        if state == GoalStatus.SUCCEEDED and (r is None or r.error_code == 0):
            return True, f"{self.name}: {text or 'succeeded'}"
        code = f" error_code {r.error_code}" if r is not None else ""
        return False, f"{self.name}: {_STATES.get(state, state)}{code}: {text}"
