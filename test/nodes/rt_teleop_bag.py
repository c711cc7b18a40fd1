#!/usr/bin/env python3
"""rostest: teleop.launch driven by a recorded leap_motion/Human bag: one Late
pick is decided when the bag's demonstration ends, and that object ends lifted.

The bag's hand (test/bags/make_intent_bags.py) reaches top-down to (0.64,
-0.32) in base, its cup in the bag's own layout. The sim's seed-0 scene is
another layout: cube (0.65, -0.21), bowl (0.66, -0.49), cup (0.50, -0.16), so
the reach ends 0.11 m from the cube, 0.17 m from the bowl and 0.21 m from the
cup: the pick must be the cube, from the top."""
import json
import unittest

import rospy
import rostest

from rt_teleop import watch_episode     # test/nodes/, beside this file


class TeleopBagTest(unittest.TestCase):
    def test_the_bags_pick_is_decided_and_lifted(self):
        seen = watch_episode(200.0)
        status, lifted = seen["status"], seen["lifted"]
        self.assertEqual(status.get("phase"), "done", f"episode did not finish: {status}")
        self.assertEqual(status.get("picks_total"), 1, f"status: {status}")
        self.assertEqual(status.get("object_name"), "cube", f"status: {status}")
        self.assertEqual(status.get("direction"), "top", f"status: {status}")
        with open(rospy.get_param("~result_file")) as f:
            result = json.load(f, parse_constant=lambda c: self.fail(f"result file holds {c}: not strict JSON"))
        (pick,) = result["picks"]
        self.assertEqual((pick["object_name"], pick["direction"]), ("cube", "top"), f"pick: {pick}")
        # Late: planned only once the demonstration had ended
        self.assertGreaterEqual(pick["plan_start"], pick["demo_end"] - 1e-6, f"pick: {pick}")
        self.assertTrue(pick["success"], f"pick: {pick}")
        self.assertEqual(lifted, ["cube"], f"lifted {lifted}")


if __name__ == "__main__":
    rospy.init_node("rt_teleop_bag")
    rostest.rosrun("tradedctl", "teleop_bag_pick", TeleopBagTest)
