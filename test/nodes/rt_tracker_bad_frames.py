#!/usr/bin/env python3
"""rostest: bad depth frames between good ones (``~tracker``: particle_tracker | gaussian_tracker).

Replays test/bags/tracking_static.bag (16UC1, 160x120) into the node, which
tracks the bag's objects from ground truth, and slips garbage in between the
good frames: metres written as millimetres (x1000, 32FC1), 1e30 everywhere,
16UC1 and 32FC1 data whose ``is_bigendian`` flag is wrong, and a frame with
NaN over every object. Checks: every published pose stays within 1 cm
(ADD-S) of the truth, no bad frame is published as objects_state, every
garbage frame shows on ``track_status`` (a status with its stamp and
confidence 0), the NaN frame is reported unsupported, and at the end every
object is confident and not lost.
"""
import copy
import unittest
from pathlib import Path

import numpy as np
import rosbag
import rospy
import rostest
from sensor_msgs.msg import CameraInfo, Image

from tradedctl.msg import ObjectsState, TrackStatus
from tradedctl.perception import metrics
from tradedctl.perception.registration import model_points
from tradedctl.perception.render import DepthRenderer, PixelGrid
from tradedctl.perception.tracking import load_model
from tradedctl.ros.convert import camera_from_info, depth_image_to_array, msg_to_pose
from tradedctl.scene.catalogue import spec
from tradedctl.srv import RunMultiObjectTracker

BAG = Path(__file__).resolve().parents[1] / "bags" / "tracking_static.bag"


def read_bag():
    gt, frames = {}, []
    with rosbag.Bag(str(BAG)) as bag:
        for topic, msg, _t in bag.read_messages():
            if topic == "/ground_truth/objects_state":
                gt[msg.objects_state[0].pose.header.stamp.to_sec()] = msg
            elif topic in ("/camera/depth/image", "/camera/depth/camera_info"):
                frames.append((topic, msg))
    return gt, frames


def f32(header, a, big=False):
    a = np.ascontiguousarray(a, dtype=">f4" if big else "<f4")
    m = Image(height=a.shape[0], width=a.shape[1], encoding="32FC1", is_bigendian=int(big), step=a.shape[1] * 4,
              data=a.tobytes())
    m.header = copy.deepcopy(header)
    return m


class BadFramesTest(unittest.TestCase):
    @staticmethod
    def wait_for(cond, timeout=3.0):
        end = rospy.get_time() + timeout
        while not cond() and rospy.get_time() < end and not rospy.is_shutdown():
            rospy.sleep(0.01)

    def test_bad_frames(self):
        tracker = rospy.get_param("~tracker")
        gt, frames = read_bag()
        first = gt[min(gt)]
        rospy.wait_for_service(f"/{tracker}/track_objects", timeout=90)
        track = rospy.ServiceProxy(f"/{tracker}/track_objects", RunMultiObjectTracker)
        got, status = [], []
        rospy.Subscriber(f"/{tracker}/objects_state", ObjectsState, got.append, queue_size=200)
        rospy.Subscriber(f"/{tracker}/track_status", TrackStatus, status.append, queue_size=200)
        pub_img = rospy.Publisher("/camera/depth/image", Image, queue_size=2)
        pub_info = rospy.Publisher("/camera/depth/camera_info", CameraInfo, queue_size=2, latch=True)
        info = next(m for t, m in frames if t.endswith("camera_info"))
        pub_info.publish(info)
        rospy.sleep(1.0)
        objs = copy.deepcopy(first.objects_state)
        r = track(objs)
        self.assertTrue(r.success, r.message)
        cam = camera_from_info(info)
        grid = PixelGrid(cam, 1)
        ren = DepthRenderer(grid)
        bad_stamps, nan_stamp = [], None
        k = 0
        for topic, msg in frames:
            if topic.endswith("camera_info"):
                pub_info.publish(msg)
                continue
            pub_img.publish(msg)
            # one frame at a time (the node keeps only the latest waiting frame)
            self.wait_for(lambda: any(round(m.objects_state[0].pose.header.stamp.to_sec(), 6) ==
                                      round(msg.header.stamp.to_sec(), 6) for m in got[-5:]))
            k += 1
            if k in (8, 12, 16, 20, 24):
                d = depth_image_to_array(msg)
                hdr = copy.deepcopy(msg.header)
                hdr.stamp = rospy.Time.from_sec(msg.header.stamp.to_sec() + 0.01)
                if k == 8:
                    bad = f32(hdr, d * 1000.0)                       # millimetres written as metres
                elif k == 12:
                    bad = f32(hdr, np.where(np.isfinite(d), 1e30, np.nan))
                elif k == 16:                                        # little-endian 16UC1 flagged big
                    bad = copy.deepcopy(msg)
                    bad.header, bad.is_bigendian = hdr, 1
                elif k == 20:                                        # little-endian 32FC1 flagged big
                    bad = f32(hdr, d)
                    bad.is_bigendian = 1
                else:                                                # NaN over every object
                    truth = gt[min(gt, key=lambda s: abs(s - msg.header.stamp.to_sec()))]
                    mask = np.zeros(grid.size, bool)
                    for o in truth.objects_state:
                        m = load_model(spec(o.name).mesh_path)
                        T = msg_to_pose(o.pose.pose) @ m.T_obj_center()
                        pix = grid.roi(T[:3, 3], m.radius)
                        dd = ren.render(m, T[None, :3, :3], T[None, :3, 3], pix)[0]
                        mask[pix[np.isfinite(dd)]] = True
                    dn = d.copy().reshape(-1)
                    dn[mask] = np.nan
                    bad = f32(hdr, dn.reshape(d.shape))
                    nan_stamp = hdr.stamp.to_sec()
                if k != 24:
                    bad_stamps.append(hdr.stamp.to_sec())
                pub_img.publish(bad)
                st = hdr.stamp.to_sec()
                self.wait_for(lambda: any(round(x.header.stamp.to_sec(), 6) == round(st, 6) for x in status[-5:]))
        rospy.sleep(2.0)

        self.assertGreater(len(got), 20, "too few frames processed")
        published = {m.objects_state[0].pose.header.stamp.to_sec() for m in got}
        for s in bad_stamps:
            self.assertNotIn(s, {round(p, 6) for p in published}, "a bad frame was published")
        for m in got:
            t = m.objects_state[0].pose.header.stamp.to_sec()
            truth = gt[min(gt, key=lambda s: abs(s - t))]
            tp = {o.name: msg_to_pose(o.pose.pose) for o in truth.objects_state}
            for o in m.objects_state:
                e = metrics.add_s(model_points(o.name), msg_to_pose(o.pose.pose), tp[o.name])
                self.assertLess(e, 0.01, f"{o.name} {e * 100:.2f} cm off at {t:.2f}")
        by_stamp = {round(s.header.stamp.to_sec(), 6): s for s in status}
        for s in bad_stamps:
            st = by_stamp.get(round(s, 6))
            self.assertIsNotNone(st, f"no track_status for the bad frame at {s:.2f}")
            self.assertTrue(all(c == 0.0 for c in st.confidence))
        st = by_stamp.get(round(nan_stamp, 6))
        self.assertIsNotNone(st, "no track_status for the NaN frame")
        self.assertTrue(all(c == 0.0 for c in st.confidence) and all(u > 0 for u in st.seconds_unsupported))
        last = status[-1]
        rospy.loginfo(f"{tracker}: final confidences {dict(zip(last.names, last.confidence))}")
        self.assertFalse(any(last.lost))
        self.assertTrue(all(c > 0.5 for c in last.confidence), last.confidence)
        self.assertGreaterEqual(len(status), len(got) + len(bad_stamps))


if __name__ == "__main__":
    rospy.init_node("rt_tracker_bad_frames")
    rostest.rosrun("tradedctl", "tracker_bad_frames", BadFramesTest)
