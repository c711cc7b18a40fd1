#!/usr/bin/env python3
"""rostest (sim_trajectory_action.test): the sim's /robot/limb/right/follow_joint_trajectory.

A trajectory through the action succeeds and the arm ends at its goal; a
preempted goal stops the arm where it is; a goal outside its tolerances is
aborted with the error code (PATH_TOLERANCE_VIOLATED, INVALID_JOINTS).
"""
import unittest

import actionlib
import numpy as np
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from tradedctl.msg import FollowJointTrajectoryAction, FollowJointTrajectoryGoal, FollowJointTrajectoryResult, JointTolerance

LIMB = [f"right_{s}" for s in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]
ACTION = "/robot/limb/right/follow_joint_trajectory"


def arm():
    m = rospy.wait_for_message("/joint_states", JointState, timeout=30)
    q = dict(zip(m.name, m.position))
    return np.array([q[n] for n in LIMB])


def goal(q_end, duration, **tol):
    g = FollowJointTrajectoryGoal()
    g.trajectory.joint_names = LIMB
    g.trajectory.points.append(JointTrajectoryPoint(positions=list(q_end),
                                                    time_from_start=rospy.Duration.from_sec(duration)))
    for n in LIMB:
        if "path" in tol:
            g.path_tolerance.append(JointTolerance(name=n, position=tol["path"]))
        if "goal" in tol:
            g.goal_tolerance.append(JointTolerance(name=n, position=tol["goal"]))
    g.goal_time_tolerance = rospy.Duration.from_sec(tol.get("goal_time", 0.5))
    return g


class TrajectoryActionTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.client = actionlib.SimpleActionClient(ACTION, FollowJointTrajectoryAction)
        assert cls.client.wait_for_server(rospy.Duration(90)), "no action server"

    def test_1_success(self):
        q0 = arm()
        q1 = q0 + np.array([0.2, 0.15, 0.0, -0.2, 0.0, 0.2, 0.3])
        fb = []
        self.client.send_goal(goal(q1, 2.0, goal=0.05), feedback_cb=fb.append)
        self.assertTrue(self.client.wait_for_result(rospy.Duration(30)))
        self.assertEqual(self.client.get_state(), GoalStatus.SUCCEEDED, self.client.get_goal_status_text())
        r = self.client.get_result()
        self.assertEqual(r.error_code, FollowJointTrajectoryResult.SUCCESSFUL)
        self.assertLess(np.abs(arm() - q1).max(), 0.05)
        self.assertGreater(len(fb), 10)                  # feedback while it ran
        self.assertEqual(list(fb[-1].joint_names), LIMB)

    def test_2_preempt_stops_the_arm(self):
        q0 = arm()
        q1 = q0 + np.array([-0.4, 0.0, 0.0, 0.4, 0.0, -0.4, 0.0])
        self.client.send_goal(goal(q1, 4.0))
        rospy.sleep(1.5)
        self.client.cancel_goal()
        self.assertTrue(self.client.wait_for_result(rospy.Duration(10)))
        self.assertEqual(self.client.get_state(), GoalStatus.PREEMPTED)
        rospy.sleep(0.3)
        q_stop = arm()
        rospy.sleep(1.5)
        q_later = arm()
        self.assertLess(np.abs(q_later - q_stop).max(), 0.02)   # it stays where it stopped
        self.assertGreater(np.abs(q_later - q1).max(), 0.1)     # short of the goal
        self.assertGreater(np.abs(q_later - q0).max(), 0.05)    # but it had moved

    def test_3_outside_tolerances_aborted(self):
        q0 = arm()
        q1 = q0 + np.array([0.3, 0.0, 0.0, -0.3, 0.0, 0.0, 0.0])
        self.client.send_goal(goal(q1, 1.5, path=0.0005))       # the motors lag more than 0.5 mrad
        self.assertTrue(self.client.wait_for_result(rospy.Duration(30)))
        self.assertEqual(self.client.get_state(), GoalStatus.ABORTED)
        self.assertEqual(self.client.get_result().error_code, FollowJointTrajectoryResult.PATH_TOLERANCE_VIOLATED,
                         self.client.get_result().error_string)
        rospy.sleep(0.5)
        g = goal(q1[:1], 1.0)
        g.trajectory.joint_names = ["left_s0"]
        self.client.send_goal(g)
        self.assertTrue(self.client.wait_for_result(rospy.Duration(30)))
        self.assertEqual(self.client.get_state(), GoalStatus.ABORTED)
        self.assertEqual(self.client.get_result().error_code, FollowJointTrajectoryResult.INVALID_JOINTS)


if __name__ == "__main__":
    rospy.init_node("rt_trajectory_action")
    rostest.rosrun("tradedctl", "sim_trajectory_action", TrajectoryActionTest)
