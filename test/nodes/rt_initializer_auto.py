#!/usr/bin/env python3
"""rostest: with ~auto_start the initialiser calls <tracker>/track_objects
once with the requested objects (names, ObjectOri meshes, poses in the
depth frame), and skips a tracker that is not running."""
import unittest

import rospy
import rostest

from tradedctl.srv import RunMultiObjectTracker, RunMultiObjectTrackerResponse


class AutoStartTest(unittest.TestCase):
    def test_track_objects_called(self):
        calls = []

        def handle(req):
            calls.append(req)
            return RunMultiObjectTrackerResponse(success=True, message="ok")
        rospy.Service("/rt_fake_tracker/track_objects", RunMultiObjectTracker, handle)
        deadline = rospy.Time.now() + rospy.Duration(100)
        while not calls and rospy.Time.now() < deadline and not rospy.is_shutdown():
            rospy.sleep(0.2)
        self.assertEqual(len(calls), 1, "track_objects was not called")
        objs = calls[0].objects
        self.assertEqual(sorted(o.name for o in objs), ["cup", "jug"])
        for o in objs:
            self.assertEqual((o.ori.package, o.ori.directory, o.ori.name), ("tradedctl", "meshes", o.name + ".obj"))
            self.assertEqual(o.pose.header.frame_id, "head_camera")
            q = o.pose.pose.orientation
            self.assertAlmostEqual(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, places=4)
            self.assertGreater(o.pose.pose.position.z, 0.3)
        rospy.sleep(2.0)
        self.assertEqual(len(calls), 1, "track_objects called more than once")


if __name__ == "__main__":
    rospy.init_node("rt_initializer_auto")
    rostest.rosrun("tradedctl", "initializer_auto_start", AutoStartTest)
