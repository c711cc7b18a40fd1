#!/usr/bin/env python3
"""rostest of a tracker node (``~tracker``: particle_tracker | gaussian_tracker).

Replays test/bags/tracking_static.bag (made by test/bags/make_tracking_bag.py:
16UC1 depth of a sim scene, ground truth inside) into the node after asking
it, with bad requests first, to track the bag's objects from perturbed
initial poses; a wrong-size frame and an all-zero frame are slipped in.
Checks: bad requests answer success=false and change nothing, every object
is within 2 cm (ADD-S) of ground truth 1 s of bag time after the first
frame, one ObjectState per object per frame with the image's stamp and
frame, and that ``stop`` stops the output.
"""
import copy
import math
import threading
import unittest
from pathlib import Path

import numpy as np
import rosbag
import rospy
import rostest
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from tradedctl.msg import ObjectState, ObjectsState
from tradedctl.perception import metrics
from tradedctl.perception.registration import model_points
from tradedctl.ros.convert import msg_to_pose
from tradedctl.srv import RunMultiObjectTracker, RunObjectTracker

BAG = Path(__file__).resolve().parents[1] / "bags" / "tracking_static.bag"


def read_bag():
    init, gt, frames = None, {}, []
    with rosbag.Bag(str(BAG)) as bag:
        for topic, msg, _t in bag.read_messages():
            if topic == "/test/initial_objects_state":
                init = msg
            elif topic == "/ground_truth/objects_state":
                gt[msg.objects_state[0].pose.header.stamp.to_sec()] = {
                    o.name: msg_to_pose(o.pose.pose) for o in msg.objects_state}
            elif topic == "/camera/depth/image":
                frames.append(["image", msg])
            elif topic == "/camera/depth/camera_info":
                frames.append(["info", msg])
    return init, gt, frames


def as_state(o):
    s = ObjectState()
    s.name, s.ori, s.pose = o.name, copy.deepcopy(o.ori), copy.deepcopy(o.pose)
    return s


class TrackerReplayTest(unittest.TestCase):
    def test_track_bag(self):
        tracker = rospy.get_param("~tracker")
        init, gt, frames = read_bag()
        objs = [as_state(o) for o in init.objects_state]
        names = sorted(o.name for o in objs)
        rospy.wait_for_service(f"/{tracker}/track_objects", timeout=90)
        track = rospy.ServiceProxy(f"/{tracker}/track_objects", RunMultiObjectTracker)
        add = rospy.ServiceProxy(f"/{tracker}/run_object_tracker", RunObjectTracker)
        stop = rospy.ServiceProxy(f"/{tracker}/stop", Trigger)

        # bad requests
        self.assertFalse(track([]).success)
        bad = as_state(init.objects_state[0])
        bad.ori.name = "no_such_mesh.obj"
        r = track([bad] + objs[1:])
        self.assertFalse(r.success)
        self.assertIn("mesh", r.message)
        self.assertFalse(track(objs + [as_state(init.objects_state[0])]).success)   # duplicate
        nan = as_state(init.objects_state[1])
        nan.pose.pose.orientation.x = math.nan
        self.assertFalse(track([nan]).success)
        nonunit = as_state(init.objects_state[1])
        nonunit.pose.pose.orientation.w = 3.0
        self.assertFalse(add(nonunit).success)
        empty = as_state(init.objects_state[2])
        empty.name = ""
        self.assertFalse(add(empty).success)
        # the real request
        r = track(objs)
        self.assertTrue(r.success, r.message)

        got_all, got_one = [], []
        rospy.Subscriber(f"/{tracker}/objects_state", ObjectsState, got_all.append, queue_size=100)
        rospy.Subscriber(f"/{tracker}/object_state", ObjectState, got_one.append, queue_size=500)
        pub_img = rospy.Publisher("/camera/depth/image", Image, queue_size=2)
        pub_info = rospy.Publisher("/camera/depth/camera_info", CameraInfo, queue_size=2, latch=True)
        rospy.sleep(1.0)
        t_first = next(m.header.stamp.to_sec() for kind, m in frames if kind == "image")
        t_last_bag = None
        rate = rospy.Rate(30)
        for i, (kind, msg) in enumerate(frames):
            if kind == "info":
                pub_info.publish(msg)
                continue
            pub_img.publish(msg)
            t_last_bag = msg.header.stamp.to_sec()
            # one frame at a time, whatever the machine's load (the node keeps only the latest
            # waiting frame; the first frames of an annealed start are slower)
            end = rospy.get_time() + 3.0
            while rospy.get_time() < end and not any(
                    abs(m.objects_state[0].pose.header.stamp.to_sec() - t_last_bag) < 1e-6 for m in got_all[-3:]):
                rospy.sleep(0.005)
            if i == 20:          # a wrong-size frame and an all-zero frame: skipped, tracking goes on
                wrong = Image(height=10, width=10, encoding="32FC1", step=40, data=bytes(400))
                wrong.header = msg.header
                pub_img.publish(wrong)
                rate.sleep()
                zeros = Image(height=msg.height, width=msg.width, encoding="16UC1", step=msg.step,
                              data=bytes(len(msg.data)))
                zeros.header = msg.header
                pub_img.publish(zeros)
            rate.sleep()
        rospy.sleep(2.0)

        self.assertGreater(len(got_all), 5, "too few frames processed")
        for m in got_all:
            self.assertEqual(sorted(o.name for o in m.objects_state), names)
            for o in m.objects_state:
                self.assertEqual(o.pose.header.frame_id, "head_camera")
                self.assertEqual(o.velocity.header.stamp, o.pose.header.stamp)
        self.assertEqual(len(got_one), len(names) * len(got_all))
        # every object within 2 cm after 1 s of bag time
        after = [m for m in got_all if m.objects_state[0].pose.header.stamp.to_sec() >= t_first + 1.0 - 1e-6]
        self.assertTrue(after, "no output 1 s after the first frame")
        m = after[0]
        t = m.objects_state[0].pose.header.stamp.to_sec()
        truth = gt[min(gt, key=lambda s: abs(s - t))]
        for o in m.objects_state:
            e = metrics.add_s(model_points(o.name), msg_to_pose(o.pose.pose), truth[o.name])
            rospy.loginfo(f"{tracker}: {o.name} ADD-S {e * 1000:.1f} mm at t = {t - t_first:.2f} s")
            self.assertLess(e, 0.02, f"{o.name} is {e * 100:.1f} cm off after 1 s")
        # the last output is the last good frame (the bad ones were skipped, not published)
        self.assertAlmostEqual(got_all[-1].objects_state[0].pose.header.stamp.to_sec(), t_last_bag, delta=0.2)
        # stop: no more output
        self.assertTrue(stop().success)
        n = len(got_all)
        pub_img.publish(frames[-1][1])
        rospy.sleep(1.0)
        self.assertEqual(len(got_all), n)


if __name__ == "__main__":
    rospy.init_node("rt_tracker")
    rostest.rosrun("tradedctl", "tracker_replay", TrackerReplayTest)
