#!/usr/bin/env python3
"""rostest: a replayed top reach for the cup makes intent identify cup/top before the bag ends."""
import unittest

import rosbag
import rospy
import rostest
from tradedctl.msg import Intent


class IntentReplayTest(unittest.TestCase):
    def test_goal_cup_top_before_end(self):
        with rosbag.Bag(rospy.get_param("~bag")) as bag:
            stamps = [m.header.stamp.to_sec() for _, m, _ in bag.read_messages()
                      if hasattr(m, "header") and not hasattr(m, "objects_state")]
        last = max(stamps)
        got = []
        rospy.Subscriber("/intent", Intent, got.append, queue_size=1000)
        deadline = rospy.Time.now() + rospy.Duration(60)
        while not rospy.is_shutdown() and rospy.Time.now() < deadline:
            if any(m.goal_identified for m in got) or (got and got[-1].header.stamp.to_sec() >= last - 1e-6):
                break
            rospy.sleep(0.1)
        self.assertTrue(got, "no /intent message")
        goals = [m for m in got if m.goal_identified]
        self.assertTrue(goals, f"no goal identified in {len(got)} intents; last: {got[-1].object_name}/"
                               f"{got[-1].direction} x{got[-1].consecutive}")
        g = goals[0]
        self.assertEqual((g.object_name, g.direction), ("cup", "top"))
        self.assertLess(g.header.stamp.to_sec(), last)
        self.assertEqual(sorted(g.object_names), ["bowl", "cube", "cup"])
        self.assertEqual(list(g.directions), ["top", "right"])
        self.assertGreaterEqual(g.consecutive, 80)
        self.assertAlmostEqual(sum(g.object_probabilities), 1.0, places=3)


if __name__ == "__main__":
    rospy.init_node("rt_intent")
    rostest.rosrun("tradedctl", "intent_replay", IntentReplayTest)
