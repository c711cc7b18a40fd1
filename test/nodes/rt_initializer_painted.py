#!/usr/bin/env python3
"""rostest: object_initializer on a frame whose seven objects are painted in
hues held out of the detector's training (test/bags/make_painted_bag.py):
every object found has the right name and is where its ground truth is
(ADD-S < 2 cm), at least MIN_FOUND of the seven are found, and the camera
pose came from tf (the bag's /tf_static), not the constant.

Runs the RGB-D weights (models/maskrcnn_rgbd.pt). Issue 17 asks for all
seven; they find 5 here (lego_toy at
score 0.47 and bowl at 0.24 stay under the 0.5 threshold, which is not tuned
to this bag), the first (default) weights 1 right and 4 under wrong names. Raise
MIN_FOUND to 7 when a detector meets it."""
import unittest

import rospy
import rostest

from tradedctl.msg import ObjectsState
from tradedctl.perception import metrics, registration
from tradedctl.ros.convert import msg_to_pose
from tradedctl.scene.catalogue import OBJECT_NAMES
from tradedctl.srv import FindObjects

SERVICE = "/object_initializer/find_objects"
MIN_FOUND = 7


class PaintedTest(unittest.TestCase):
    def test_all_found_with_right_names(self):
        gt = {}

        def on_gt(msg):
            gt["msg"] = msg
        rospy.Subscriber("/initializer_test/ground_truth", ObjectsState, on_gt)
        rospy.wait_for_service(SERVICE, timeout=90)
        find = rospy.ServiceProxy(SERVICE, FindObjects)
        deadline = rospy.Time.now() + rospy.Duration(40)
        while True:
            r = find([])
            if ("received yet" not in r.message and "camera pose" not in r.message and "msg" in gt) \
                    or rospy.Time.now() > deadline:
                break
            rospy.sleep(0.3)
        self.assertIn("msg", gt, "no ground truth from the bag")
        self.assertTrue(r.success, r.message)
        self.assertNotIn("camera pose", r.message)        # tf, not the constant
        found = {s.name: s for s in r.found_objects}
        self.assertTrue(set(found) <= set(OBJECT_NAMES))
        self.assertGreaterEqual(len(found), MIN_FOUND, r.message)
        for g in gt["msg"].objects_state:
            if g.name not in found:
                continue
            e = metrics.add_s(registration.model_points(g.name), msg_to_pose(found[g.name].pose.pose),
                              msg_to_pose(g.pose.pose))
            rospy.loginfo("rt_initializer_painted: %s ADD-S %.4f m", g.name, e)
            self.assertLess(e, 0.02, f"{g.name} named on another object or off: ADD-S {e:.4f} m")


if __name__ == "__main__":
    rospy.init_node("rt_initializer_painted")
    rostest.rosrun("tradedctl", "initializer_painted", PaintedTest)
