#!/usr/bin/env python3
"""rostest: teleop.launch driven by a recorded leap_motion/Human bag: one Late
pick is decided when the bag's demonstration ends, and that object ends lifted."""
import json
import unittest

import rospy
import rostest
from std_msgs.msg import String
from tradedctl.msg import ObjectsState

TABLE_TOP_Z = -0.15     # base frame (scene/workspace.py)
LIFT = 0.10


class TeleopBagTest(unittest.TestCase):
    def test_the_bags_pick_is_decided_and_lifted(self):
        lifted, status, current = [], {}, {}

        def on_scene(m):
            for o in m.objects_state:
                if o.pose.pose.position.z > TABLE_TOP_Z + LIFT and o.name not in lifted:
                    lifted.append(o.name)

        def on_status(m):
            s = json.loads(m.data)
            status.update(s)
            if s.get("current"):
                current.update(s["current"])

        rospy.Subscriber("/sim/objects_state_base", ObjectsState, on_scene)
        rospy.Subscriber("/traded_control/status", String, on_status)
        deadline = rospy.get_time() + 200.0        # sim seconds
        while not rospy.is_shutdown() and status.get("phase") != "done" and rospy.get_time() < deadline:
            rospy.sleep(0.2)
        rospy.sleep(0.5)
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
