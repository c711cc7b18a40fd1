#!/usr/bin/env python3
"""rostest: the frames of smoke_hand.bag with a hand present come out of smoke_relay."""
import unittest

import rospy
import rostest
from tradedctl.msg import Hand


class SmokeRelayTest(unittest.TestCase):
    def test_relays_present_frames(self):
        got = []
        rospy.Subscriber("/smoke_relay/output", Hand, got.append)
        deadline = rospy.Time.now() + rospy.Duration(30)
        while not rospy.is_shutdown() and len(got) < 6 and rospy.Time.now() < deadline:
            rospy.sleep(0.1)
        rospy.sleep(0.5)
        self.assertEqual(len(got), 6)
        self.assertTrue(all(m.is_present for m in got))
        self.assertAlmostEqual(got[0].grab_strength, 0.4, places=5)
        self.assertAlmostEqual(got[-1].palm_center.y, 0.29, places=5)


if __name__ == "__main__":
    rospy.init_node("rt_smoke_relay")
    rostest.rosrun("tradedctl", "smoke_relay_replay", SmokeRelayTest)
