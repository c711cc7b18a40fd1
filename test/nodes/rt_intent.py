#!/usr/bin/env python3
"""rostest: a replayed reach (bag, ~bag) or a live simulated user makes intent identify
the expected goal (~object, ~direction; default cup/top) before the episode ends, its
pair held for at least ~min_consecutive frames (80 for the paper's rule)."""
import unittest

import rosbag
import rospy
import rostest
from std_msgs.msg import String
from tradedctl.msg import Intent


class IntentReplayTest(unittest.TestCase):
    def test_goal_before_end(self):
        want = (rospy.get_param("~object", "cup"), rospy.get_param("~direction", "top"))
        ends = []
        if rospy.has_param("~bag"):
            with rosbag.Bag(rospy.get_param("~bag")) as bag:
                stamps = [m.header.stamp.to_sec() for _, m, _ in bag.read_messages()
                          if hasattr(m, "header") and not hasattr(m, "objects_state")]
            last = max(stamps)
        else:            # a live simulated user: the goal must come before its end key press
            last = float("inf")
            rospy.Subscriber("/hand_replay/key", String,
                             lambda m: ends.append(rospy.get_time()) if m.data == "end" else None)
        got = []
        rospy.Subscriber("/intent", Intent, got.append, queue_size=1000)
        deadline = rospy.Time.now() + rospy.Duration(100)
        while not rospy.is_shutdown() and rospy.Time.now() < deadline:
            if any(m.goal_identified for m in got) or (got and got[-1].header.stamp.to_sec() >= last - 1e-6):
                break
            if last == float("inf") and ends and rospy.get_time() > ends[0] + 2.0:
                n = len(got)           # the node may lag behind 180 Hz on a busy machine:
                rospy.sleep(1.5)       # wait until its backlog is processed
                if len(got) == n:
                    break
            rospy.sleep(0.1)
        self.assertTrue(got, "no /intent message")
        goals = [m for m in got if m.goal_identified]
        self.assertTrue(goals, f"no goal identified in {len(got)} intents; last: {got[-1].object_name}/"
                               f"{got[-1].direction} x{got[-1].consecutive}")
        g = goals[0]
        self.assertEqual((g.object_name, g.direction), want)
        self.assertLess(g.header.stamp.to_sec(), last)
        if last == float("inf") and ends:
            self.assertLess(g.header.stamp.to_sec(), ends[0])
        self.assertEqual(sorted(g.object_names), ["bowl", "cube", "cup"])
        self.assertEqual(list(g.directions), ["top", "right"])
        self.assertGreaterEqual(g.consecutive, int(rospy.get_param("~min_consecutive", 1)))
        self.assertAlmostEqual(sum(g.object_probabilities), 1.0, places=3)


if __name__ == "__main__":
    rospy.init_node("rt_intent")
    rostest.rosrun("tradedctl", "intent_replay", IntentReplayTest)
