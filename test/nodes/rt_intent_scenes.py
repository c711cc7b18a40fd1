#!/usr/bin/env python3
"""rostest: intent on test/bags/intent_scenes_leap.bag (make_intent_scene_bags.py):
a scene of 2 objects, then a new scene of 5 other objects (the tracker output
changes mid-stream). Each demonstration lists exactly its scene's objects,
identifies its goal before its end, and the calibrated rule fires no earlier
than its minimum evidence (min_frames present frames and min_travel of the
palm, from the bag's own hand frames) on the second, late-palm-turn reach."""
import json
import unittest

import numpy as np
import rosbag
import rospkg
import rospy
import rostest
from tradedctl.msg import Intent

from tradedctl.intent.hand import LeapMapping
from tradedctl.intent.setmodel import SMOOTH, REF_FRAMES

SCENES = [({"cup", "bowl"}, ("bowl", "top")),
          ({"cube", "jug", "teapot", "sphere", "lego_toy"}, ("jug", "right"))]


def demonstrations(path):
    """Per demonstration: stamps of its present hand frames and their palms (Leap)."""
    demos, last = [], None
    with rosbag.Bag(path) as bag:
        for _, m, _ in bag.read_messages(topics=["/leap_motion/leap_device"]):
            t = m.header.stamp.to_sec()
            if last is None or t - last > 0.5:
                demos.append(([], []))
            last = t
            h = m.right_hand
            if h.is_present:
                demos[-1][0].append(t)
                demos[-1][1].append([h.palm_center.x, h.palm_center.y, h.palm_center.z])
    return [(np.array(a), np.array(b)) for a, b in demos]


def evidence_stamp(stamps, palm, rule):
    """Stamp of the first frame with the calibrated rule's minimum evidence."""
    pb = LeapMapping().to_base(palm)
    ref = np.array([pb[:min(i + 1, REF_FRAMES)].mean(0) for i in range(len(pb))])
    sm = np.array([pb[max(0, i + 1 - SMOOTH):i + 1].mean(0) for i in range(len(pb))])
    ok = (np.arange(len(pb)) + 1 > rule["min_frames"]) & (np.linalg.norm(sm - ref, axis=1) >= rule["min_travel"])
    return stamps[np.nonzero(ok)[0][0]]


class IntentScenesTest(unittest.TestCase):
    def test_two_then_five_objects(self):
        path = rospy.get_param("~bag")
        demos = demonstrations(path)
        self.assertEqual(len(demos), 2)
        rule = json.loads(open(rospkg.RosPack().get_path("tradedctl") + "/models/intent_set.json").read())["rule"]
        got = []
        rospy.Subscriber("/intent", Intent, got.append, queue_size=5000)
        deadline = rospy.Time.now() + rospy.Duration(110)
        end = demos[-1][0][-1]
        while not rospy.is_shutdown() and rospy.Time.now() < deadline:
            if got and got[-1].header.stamp.to_sec() >= end - 1e-6:
                break
            rospy.sleep(0.1)
        self.assertTrue(got, "no /intent message")
        for k, ((stamps, palm), (names, want)) in enumerate(zip(demos, SCENES)):
            mine = [m for m in got if stamps[0] - 1e-6 <= m.header.stamp.to_sec() <= stamps[-1] + 1e-6]
            self.assertGreater(len(mine), 0.8 * len(stamps), f"demonstration {k}: too few intents")
            # after the first second the node lists exactly this scene's objects
            late = [m for m in mine if m.header.stamp.to_sec() > stamps[0] + 1.0]
            self.assertTrue(all(set(m.object_names) == names for m in late),
                            f"demonstration {k}: objects {set(late[0].object_names)} != {names}")
            goals = [m for m in mine if m.goal_identified]
            self.assertTrue(goals, f"demonstration {k}: no goal; last {mine[-1].object_name}/{mine[-1].direction}")
            g = goals[0]
            self.assertEqual((g.object_name, g.direction), want, f"demonstration {k}")
            self.assertAlmostEqual(sum(g.object_probabilities), 1.0, places=3)
            self.assertEqual(len(g.object_probabilities), len(names))
            t_ev = evidence_stamp(stamps, palm, rule)
            self.assertGreaterEqual(g.header.stamp.to_sec(), t_ev, f"demonstration {k}: fired before the evidence")
            self.assertGreaterEqual(g.consecutive, rule["stable_frames"])
            rospy.loginfo("demonstration %d: goal %s/%s %.2f s after its start (evidence at %.2f s)", k,
                          g.object_name, g.direction, g.header.stamp.to_sec() - stamps[0], t_ev - stamps[0])


if __name__ == "__main__":
    rospy.init_node("rt_intent_scenes")
    rostest.rosrun("tradedctl", "intent_scenes", IntentScenesTest)
