#!/usr/bin/env python3
"""rostest: /planner/plan grasp (execute) + retrieve of the cup with the sim; bad requests."""
import unittest

import numpy as np
import rospy
import rostest

from tradedctl.msg import ObjectsState
from tradedctl.ros.convert import msg_to_pose
from tradedctl.srv import PlanGrasp


class PlannerTest(unittest.TestCase):
    def truth(self):
        msg = rospy.wait_for_message("/sim/objects_state_base", ObjectsState, timeout=60)
        return {s.name: msg_to_pose(s.pose.pose) for s in msg.objects_state}

    def test_grasp_retrieve(self):
        rospy.wait_for_service("/planner/plan", timeout=120)
        rospy.wait_for_service("/sim/execute_trajectory", timeout=120)
        plan = rospy.ServiceProxy("/planner/plan", PlanGrasp)
        # wait until the planner has object poses and joint states
        for _ in range(120):
            r = plan("nothing", "top", "grasp", False)
            if "unknown object" in r.message:
                break
            rospy.sleep(0.5)
        before = self.truth()
        # bad requests: answered, nothing executed, the node keeps serving
        for args, why in ((("teacup", "top", "grasp", True), "unknown object"),
                          (("cup", "left", "grasp", True), "unknown direction"),
                          (("cup", "top", "juggle", True), "unknown motion"),
                          (("sphere", "top", "grasp", True), "not among")):
            r = plan(*args)
            self.assertFalse(r.success)
            self.assertIn(why, r.message)
            self.assertEqual(len(r.trajectory.points), 0)
        r = None
        for _ in range(60):   # poses and joint states may still be arriving
            r = plan("cup", "top", "grasp", True)
            if r.success or "no joint state" not in r.message and "no object poses" not in r.message:
                break
            rospy.sleep(0.5)
        self.assertTrue(r.success, r.message)
        self.assertGreater(len(r.trajectory.points), 2)
        self.assertGreaterEqual(r.min_clearance, 0.01)
        self.assertIn("holding cup", r.message)
        r = plan("cup", "top", "retrieve", True)
        self.assertTrue(r.success, r.message)
        rospy.sleep(0.5)
        after = self.truth()
        self.assertGreaterEqual(after["cup"][2, 3] - before["cup"][2, 3], 0.10)
        for n in ("cube", "bowl"):
            self.assertLess(np.linalg.norm(after[n][:3, 3] - before[n][:3, 3]), 0.01, n)


if __name__ == "__main__":
    rospy.init_node("rt_planner")
    rostest.rosrun("tradedctl", "rt_planner", PlannerTest)
