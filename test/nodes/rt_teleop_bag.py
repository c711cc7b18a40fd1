#!/usr/bin/env python3
"""rostest: teleop.launch driven by a recorded leap_motion/Human bag: one Late
pick is decided when the bag's demonstration ends, and that object ends lifted."""
import unittest

import rospy
import rostest

from rt_teleop import watch_episode     # test/nodes/, beside this file


class TeleopBagTest(unittest.TestCase):
    def test_the_bags_pick_is_decided_and_lifted(self):
        seen = watch_episode(200.0)
        status, current, lifted = seen["status"], seen["current"], seen["lifted"]
        self.assertEqual(status.get("phase"), "done", f"episode did not finish: {status}")
        self.assertEqual(status.get("picks"), 1, f"status: {status}")
        self.assertIn(current.get("object_name"), ("cup", "cube", "bowl"), f"pick: {current}")
        self.assertEqual(current.get("direction"), "top", f"pick: {current}")
        # Late: planned only once the demonstration had ended
        self.assertGreaterEqual(current["plan_start"], current["demo_end"] - 1e-6, f"pick: {current}")
        self.assertTrue(current.get("success"), f"pick: {current}")
        self.assertEqual(lifted, [current["object_name"]], f"lifted {lifted}")


if __name__ == "__main__":
    rospy.init_node("rt_teleop_bag")
    rostest.rosrun("tradedctl", "teleop_bag_pick", TeleopBagTest)
