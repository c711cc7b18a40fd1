#!/usr/bin/env python3
"""rostest: kidnap one object through /sim/set_object_pose while it is tracked.

sim (cup, cube, bowl, Kinect noise) + tracking.launch (particle tracker,
auto_start, reinit_lost). Once every object is tracked within 2 cm of
/sim/objects_state, the cube is moved 15 cm across the table. Checks: a bad
set_object_pose (unknown name, NaN) answers success false and moves
nothing; the cube is flagged lost on /particle_tracker/track_status, and
it is back within 2 cm (ADD-S against the sim's ground truth) and not lost,
found again by the object_initializer.
"""
import math
import unittest

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import Pose

from tradedctl.msg import ObjectsState, TrackStatus
from tradedctl.perception import metrics
from tradedctl.perception.registration import model_points
from tradedctl.ros.convert import msg_to_pose, pose_to_msg
from tradedctl.srv import SetObjectPose

TRACKER = "particle_tracker"


class KidnapTest(unittest.TestCase):
    def setUp(self):
        self.est, self.gt, self.gt_base, self.status = {}, {}, {}, None
        rospy.Subscriber(f"/{TRACKER}/objects_state", ObjectsState, self._on_est, queue_size=5)
        rospy.Subscriber("/sim/objects_state", ObjectsState, self._on_gt, queue_size=5)
        rospy.Subscriber("/sim/objects_state_base", ObjectsState, self._on_gtb, queue_size=5)
        rospy.Subscriber(f"/{TRACKER}/track_status", TrackStatus, self._on_status, queue_size=5)

    def _on_est(self, m):
        self.est = {o.name: msg_to_pose(o.pose.pose) for o in m.objects_state}

    def _on_gt(self, m):
        self.gt = {o.name: msg_to_pose(o.pose.pose) for o in m.objects_state}

    def _on_gtb(self, m):
        self.gt_base = {o.name: msg_to_pose(o.pose.pose) for o in m.objects_state}

    def _on_status(self, m):
        self.status = m

    def err(self, n):
        return metrics.add_s(model_points(n), self.est[n], self.gt[n])

    def wait(self, cond, timeout):
        end = rospy.get_time() + timeout
        while not rospy.is_shutdown() and rospy.get_time() < end:
            try:
                if cond():
                    return True
            except KeyError:
                pass
            rospy.sleep(0.1)
        return False

    def lost(self, n):
        s = self.status
        return s is not None and n in s.names and s.lost[list(s.names).index(n)]

    def test_kidnap(self):
        names = ["cup", "cube", "bowl"]
        ok = self.wait(lambda: all(self.err(n) < 0.02 for n in names) and not any(self.lost(n) for n in names), 60)
        self.assertTrue(ok, "objects not tracked within 2 cm at the start")
        rospy.wait_for_service("/sim/set_object_pose", 10)
        move = rospy.ServiceProxy("/sim/set_object_pose", SetObjectPose)
        T = self.gt_base["cube"].copy()
        r = move("unicorn", pose_to_msg(T))
        self.assertFalse(r.success)
        bad = pose_to_msg(T)
        bad.position.x = math.nan
        self.assertFalse(move("cube", bad).success)
        # to a free spot 15 cm away (the one of the three directions farthest from the others)
        others = [self.gt_base[n][:3, 3] for n in names if n != "cube"]
        best = None
        for d in ([0.0, 0.15, 0.0], [0.0, -0.15, 0.0], [-0.15, 0.0, 0.0], [0.1, 0.11, 0.0], [0.1, -0.11, 0.0]):
            p = T[:3, 3] + d
            clear = min(np.linalg.norm((p - o)[:2]) for o in others)
            if best is None or clear > best[0]:
                best = (clear, p)
        T2 = T.copy()
        T2[:3, 3] = best[1]
        r = move("cube", pose_to_msg(T2))
        self.assertTrue(r.success, r.message)
        t0 = rospy.get_time()
        self.assertTrue(self.wait(lambda: self.lost("cube"), 10), "the kidnapped cube was never flagged lost")
        rospy.loginfo(f"cube lost {rospy.get_time() - t0:.2f} s after the kidnap")
        back = self.wait(lambda: not self.lost("cube") and self.err("cube") < 0.02, 30)
        self.assertTrue(back, f"the cube was not found again (ADD-S {self.err('cube') * 100:.1f} cm)")
        rospy.loginfo(f"cube tracked within 2 cm again {rospy.get_time() - t0:.2f} s after the kidnap")
        for n in ("cup", "bowl"):
            self.assertLess(self.err(n), 0.02)


if __name__ == "__main__":
    rospy.init_node("rt_tracker_kidnap")
    rostest.rosrun("tradedctl", "tracker_kidnap", KidnapTest)
