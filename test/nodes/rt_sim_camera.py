#!/usr/bin/env python3
"""rostest (sim_camera.test): the published camera model is right.

The ground-truth centre of every visible object (/sim/objects_state_base),
moved into the camera frame with the tf base -> head_camera and projected
with the published camera_info, lands on that object's pixels in the
segmentation, and the depth there matches the object's mesh surface (ray
cast along that pixel's ray) within 1 cm.
"""
import unittest

import numpy as np
import open3d as o3d
import rospy
import rostest
import tf2_ros
from sensor_msgs.msg import CameraInfo, Image

from tradedctl.geometry import pose_from_pq, transform_points
from tradedctl.msg import ObjectsState
from tradedctl.ros.convert import depth_image_to_array, msg_to_pose, rgb_image_to_array
from tradedctl.ros.sim import segmentation_from_msg
from tradedctl.scene.catalogue import load_mesh, spec


def latest(topic, cls, after, timeout=60.0):
    """First message on ``topic`` stamped at or after ``after`` (sim time)."""
    end = rospy.get_rostime() + rospy.Duration(timeout)
    while not rospy.is_shutdown():
        m = rospy.wait_for_message(topic, cls, timeout=timeout)
        if m.header.stamp >= after or rospy.get_rostime() > end:
            return m


class SimCameraTest(unittest.TestCase):
    def test_camera_model(self):
        buf = tf2_ros.Buffer()
        tf2_ros.TransformListener(buf)
        rgb = rospy.wait_for_message("/camera/rgb/image_raw", Image, timeout=90)
        depth = latest("/camera/depth/image", Image, rgb.header.stamp)
        info = rospy.wait_for_message("/camera/depth/camera_info", CameraInfo, timeout=30)
        rgb_info = rospy.wait_for_message("/camera/rgb/camera_info", CameraInfo, timeout=30)
        seg_msg = latest("/sim/segmentation", Image, depth.header.stamp)
        objs = rospy.wait_for_message("/sim/objects_state_base", ObjectsState, timeout=30)
        self.assertEqual(depth.encoding, "32FC1")
        self.assertEqual(rgb.encoding, "rgb8")
        self.assertEqual((depth.width, depth.height), (640, 480))
        self.assertEqual(depth.header.frame_id, "head_camera")
        self.assertEqual(list(info.K), list(rgb_info.K))
        D = depth_image_to_array(depth)
        self.assertTrue(np.isnan(D).any() and np.isfinite(D).mean() > 0.5)
        self.assertEqual(rgb_image_to_array(rgb).shape, (480, 640, 3))
        seg = segmentation_from_msg(seg_msg)
        tr = buf.lookup_transform("head_camera", "base", rospy.Time(0), rospy.Duration(10)).transform
        T_cam_base = pose_from_pq([tr.translation.x, tr.translation.y, tr.translation.z],
                                  [tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w])
        K = np.array(info.K).reshape(3, 3)
        checked = []
        for o in objs.objects_state:
            self.assertEqual(o.pose.header.frame_id, "base")
            cid = spec(o.name).class_id
            if (seg == cid).sum() < 100:
                continue                      # not visible
            T_cam_obj = T_cam_base @ msg_to_pose(o.pose.pose)
            mesh = load_mesh(o.name)
            centre = transform_points(T_cam_obj, mesh.bounds.mean(axis=0)[None])[0]
            uvw = K @ centre
            u, v = int(round(uvw[0] / uvw[2])), int(round(uvw[1] / uvw[2]))
            self.assertTrue(0 <= u < 640 and 0 <= v < 480, o.name)
            # the mesh surface along this pixel's ray
            scene = o3d.t.geometry.RaycastingScene()
            V = transform_points(T_cam_obj, np.asarray(mesh.vertices)).astype(np.float32)
            scene.add_triangles(V, np.asarray(mesh.faces, dtype=np.uint32))
            ray = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
            t = scene.cast_rays(o3d.core.Tensor(np.r_[0, 0, 0, ray / np.linalg.norm(ray)][None].astype(np.float32)))
            z_mesh = float(t["t_hit"].numpy()[0]) / np.linalg.norm(ray)
            z = float(D[v, u])
            if np.isfinite(z) and z < z_mesh - 0.01:
                rospy.loginfo("%s: centre occluded by something in front, skipped", o.name)
                continue
            self.assertEqual(seg[v, u], cid, f"{o.name}: centre pixel ({u}, {v}) has class {seg[v, u]}")
            self.assertLess(abs(z - z_mesh), 0.01, f"{o.name}: depth {z:.4f} vs mesh {z_mesh:.4f}")
            checked.append(o.name)
        rospy.loginfo("checked objects: %s", checked)
        self.assertGreaterEqual(len(checked), 5, checked)

    def test_depth_rate_and_rgb_request(self):
        """Depth comes at ~depth_rate (30 Hz sim time, ray cast), far faster than RGB (2 Hz), and
        /camera/rgb/request answers once an RGB frame of the request's time is out."""
        stamps = []
        sub = rospy.Subscriber("/camera/depth/image", Image, lambda m: stamps.append(m.header.stamp.to_sec()),
                               queue_size=50)
        rospy.wait_for_message("/camera/depth/image", Image, timeout=90)
        t0 = rospy.get_rostime()
        while rospy.get_rostime() - t0 < rospy.Duration(2.0):
            rospy.sleep(0.05)
        sub.unregister()
        s = np.unique(stamps)
        s = s[s >= t0.to_sec()]
        rate = len(s) / 2.0
        rospy.loginfo("depth: %d frames in 2 s of sim time (%.1f Hz)", len(s), rate)
        self.assertGreater(rate, 10.0)   # 30 Hz asked; a loaded CI machine drops frames, never to RGB's 2 Hz
        rospy.wait_for_service("/camera/rgb/request", timeout=30)
        got = []
        sub = rospy.Subscriber("/camera/rgb/image_raw", Image, lambda m: got.append(m.header.stamp), queue_size=5)
        t_req = rospy.get_rostime()
        from std_srvs.srv import Trigger
        r = rospy.ServiceProxy("/camera/rgb/request", Trigger)()
        self.assertTrue(r.success, r.message)
        end = rospy.get_rostime() + rospy.Duration(5.0)
        while not any(st >= t_req - rospy.Duration(0.01) for st in got) and rospy.get_rostime() < end:
            rospy.sleep(0.02)
        sub.unregister()
        self.assertTrue(any(st >= t_req - rospy.Duration(0.01) for st in got), (r.message, got))


if __name__ == "__main__":
    rospy.init_node("rt_sim_camera")
    rostest.rosrun("tradedctl", "sim_camera", SimCameraTest)
