#!/usr/bin/env python3
"""rostest: object_initializer finds every object of a replayed frame with
ADD-S < 2 cm against the bag's ground truth; bad requests answer
success: false and the node keeps serving."""
import subprocess
import unittest

import rospy
import rostest

from tradedctl.msg import ObjectsState
from tradedctl.perception import metrics, registration
from tradedctl.ros.convert import msg_to_pose
from tradedctl.srv import FindObjects

SERVICE = "/object_initializer/find_objects"


class InitializerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.gt = None

        def on_gt(msg):
            cls.gt = msg
        rospy.Subscriber("/initializer_test/ground_truth", ObjectsState, on_gt)
        rospy.wait_for_service(SERVICE, timeout=90)
        cls.find = rospy.ServiceProxy(SERVICE, FindObjects)
        deadline = rospy.Time.now() + rospy.Duration(30)
        while cls.gt is None and rospy.Time.now() < deadline:
            rospy.sleep(0.1)

    def call_until_frame(self, names):
        deadline = rospy.Time.now() + rospy.Duration(30)
        while True:
            r = self.find(names)
            if "received yet" not in r.message or rospy.Time.now() > deadline:
                return r
            rospy.sleep(0.3)

    def test_1_finds_all_with_adds_below_2cm(self):
        self.assertIsNotNone(self.gt, "no ground truth from the bag")
        r = self.call_until_frame([])
        self.assertTrue(r.success, r.message)
        found = {s.name: s for s in r.found_objects}
        self.assertEqual(len(r.scores), len(r.found_objects))
        for g in self.gt.objects_state:
            self.assertIn(g.name, found, f"{g.name} not found: {r.message}")
            s = found[g.name]
            self.assertEqual(s.pose.header.frame_id, "head_camera")
            self.assertEqual(s.ori.package, "tradedctl")
            self.assertEqual(s.ori.name, g.name + ".obj")
            e = metrics.add_s(registration.model_points(g.name), msg_to_pose(s.pose.pose), msg_to_pose(g.pose.pose))
            rospy.loginfo("rt_initializer: %s ADD-S %.4f m", g.name, e)
            self.assertLess(e, 0.02, f"{g.name}: ADD-S {e:.4f} m")

    def test_2_named_request_and_rosservice(self):
        r = self.call_until_frame(["cup", "jug"])
        self.assertTrue(r.success, r.message)
        self.assertEqual(sorted(s.name for s in r.found_objects), ["cup", "jug"])
        out = subprocess.run(["rosservice", "call", SERVICE, "names: ['bowl']"], capture_output=True,
                             text=True, timeout=60)
        self.assertEqual(out.returncode, 0, out.stderr)
        self.assertIn("success: True", out.stdout)
        self.assertIn("bowl", out.stdout)

    def test_3_bad_requests_keep_serving(self):
        r = self.find(["unicorn"])
        self.assertFalse(r.success)
        self.assertIn("unknown", r.message)
        r = self.call_until_frame(["sphere"])   # not in the scene
        self.assertFalse(r.success)
        self.assertIn("sphere", r.message)
        r = self.call_until_frame(["cube"])
        self.assertTrue(r.success, r.message)


if __name__ == "__main__":
    rospy.init_node("rt_initializer")
    rostest.rosrun("tradedctl", "initializer_find_objects", InitializerTest)
