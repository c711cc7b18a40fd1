"""ROS side of the object initialiser: the latest RGB-D pair, FindObjects
requests and answers, and the ``track_objects`` call that starts trackers.

The node (``scripts/object_initializer``) only wires topics and services to
:class:`InitializerCore`; everything that can fail on bad input answers
``success: false`` with a message here and never raises into rospy.

The depth frame goes through the trackers' checks first
(``perception.frame_check``: fields against data and byte order, range):
garbage answers ``success: false``. A found pose that the camera cannot
see (outside the image or ``[near, far]``) is not returned but reported
missing, with the reason.
"""
from __future__ import annotations

import collections
import threading
import time

import numpy as np
from geometry_msgs.msg import TwistStamped

from tradedctl.perception.frame_check import FrameCheckParams, check_depth, pose_in_view
from tradedctl.perception.initializer import ObjectInitializer, check_names, yaw_note
from tradedctl.ros.convert import (camera_from_info, pose_stamped,
                                   rgb_image_to_array)
from tradedctl.scene.camera import CameraModel
from tradedctl.scene.catalogue import MESH_DIRECTORY, MESH_PACKAGE, spec
from tradedctl.msg import ObjectOri, ObjectState
from tradedctl.srv import FindObjectsResponse


def object_state(name: str, T_cam_obj, frame_id: str, stamp, package: str = MESH_PACKAGE,
                 directory: str = MESH_DIRECTORY) -> ObjectState:
    """ObjectState of one found object: mesh by ObjectOri, pose in the depth
    frame with the depth image's stamp, zero velocity (as DBOT's)."""
    s = ObjectState()
    s.name = name
    s.ori = ObjectOri(package=package, directory=directory, name=spec(name).mesh_file)
    s.pose = pose_stamped(T_cam_obj, frame_id, stamp)
    s.velocity = TwistStamped()
    s.velocity.header = s.pose.header
    return s


class InitializerCore:
    """Keeps the latest rgb / depth / camera_info and answers FindObjects."""

    def __init__(self, initializer: ObjectInitializer, max_pair_dt: float = 0.5,
                 package: str = MESH_PACKAGE, directory: str = MESH_DIRECTORY, T_base_camera=None,
                 frame_check: FrameCheckParams | None = None, camera_pose=None):
        """``camera_pose``: optional ``f(frame_id, stamp) -> 4x4 T_base_camera`` (the node's tf
        lookup ``base`` -> the depth frame); it may raise or return None, and then
        ``T_base_camera`` (default: the camera model's constant head pose) is used instead, and
        ``camera_pose_source`` says why (the up prior of ``mesh_pose`` comes from this pose).
        ``frame_check``: the depth-frame validation (range, byte order) applied before any use."""
        self.init = initializer
        self.frame_check = frame_check or FrameCheckParams()
        self.max_pair_dt = float(max_pair_dt)
        self.package, self.directory = package, directory
        self.T_base_camera = (np.asarray(T_base_camera, float) if T_base_camera is not None
                              else CameraModel().T_base_camera)
        self.camera_pose = camera_pose
        self.camera_pose_source = "constant"
        self.lock = threading.Lock()
        self.rgb = self.depth = self.info = None
        self.busy = threading.Lock()
        #: recent depth messages: depth may come at 30 Hz and RGB at 2 Hz and later (the sim renders
        #: it longer), so the RGB is paired with the depth nearest its stamp, not with the latest
        self.depths = collections.deque(maxlen=90)
        #: optional callable asking the camera for a fresh RGB frame (the sim's /camera/rgb/request)
        self.request_rgb = None
        #: optional camera subscriptions held only while a find needs a frame
        #: (``ros.initializer_node.CameraTopics``: ``open()``, ``close()``, ``connected()``,
        #: ``wait(predicate)``); None: the node is subscribed all along
        self.source = None

    # topic callbacks: keep the messages, decode on request
    def on_rgb(self, msg):
        with self.lock:
            self.rgb = msg

    def on_depth(self, msg):
        with self.lock:
            self.depth = msg
            self.depths.append(msg)

    def on_info(self, msg):
        with self.lock:
            self.info = msg

    def have_frame(self) -> bool:
        with self.lock:
            return self.rgb is not None and self.depth is not None and self.info is not None

    def have_camera(self) -> bool:
        """Depth and camera_info received (RGB may come only on request)."""
        with self.lock:
            return self.depth is not None and self.info is not None

    def forget_frames(self):
        """Drop the kept messages (the subscriptions were closed: they are old now)."""
        with self.lock:
            self.rgb = self.depth = self.info = None
            self.depths.clear()

    def _fresh_frame(self):
        """With on-demand subscriptions (``source``): once they are connected and depth
        flows, ask for the RGB frame of now, then wait for it; else just ask for it."""
        src = self.source
        if src is not None:
            src.wait(lambda: src.connected() and self.have_camera())
        if self.request_rgb is not None:
            self.request_rgb()   # a fresh RGB frame of now (answered once that frame is out)
        if src is not None:
            src.wait(self.have_frame)

    def _frame(self):
        """(rgb array, depth array, CameraModel, frame_id, stamp); ValueError says why not."""
        with self.lock:
            rgb_m, depth_m, info_m = self.rgb, self.depth, self.info
            if rgb_m is not None and self.depths:
                # the latest of the nearest (a tie, e.g. equal stamps, goes to the newest frame)
                depth_m = min(reversed(self.depths),
                              key=lambda m: abs((m.header.stamp - rgb_m.header.stamp).to_sec()))
        missing = [n for n, m in (("rgb image", rgb_m), ("depth image", depth_m), ("camera_info", info_m))
                   if m is None]
        if missing:
            raise ValueError(f"no {', '.join(missing)} received yet")
        dt = abs((rgb_m.header.stamp - depth_m.header.stamp).to_sec())
        if dt > self.max_pair_dt:
            raise ValueError(f"latest rgb and depth images are {dt:.3f} s apart (> {self.max_pair_dt} s)")
        from tradedctl.ros.tracker import depth_from_msg
        depth = check_depth(depth_from_msg(depth_m, self.frame_check), self.frame_check)
        rgb = rgb_image_to_array(rgb_m)
        cam = camera_from_info(info_m, self.T_base_pose(depth_m.header.frame_id or info_m.header.frame_id,
                                                        depth_m.header.stamp))
        if depth.shape != (cam.height, cam.width):
            raise ValueError(f"depth image is {depth.shape[1]}x{depth.shape[0]} but camera_info says "
                             f"{cam.width}x{cam.height}")
        if rgb.shape[:2] != depth.shape:
            raise ValueError(f"rgb image is {rgb.shape[1]}x{rgb.shape[0]}, depth {depth.shape[1]}x"
                             f"{depth.shape[0]}: they must be registered and the same size")
        frame_id = depth_m.header.frame_id or cam.frame_id
        return rgb, depth, cam, frame_id, depth_m.header.stamp

    def T_base_pose(self, frame_id, stamp):
        """The camera pose in ``base`` for this frame: from ``camera_pose`` (tf) when it gives a
        valid rigid transform, else the constant (``camera_pose_source`` says which and why)."""
        if self.camera_pose is not None:
            try:
                T = self.camera_pose(frame_id, stamp)
                if T is None:
                    raise ValueError("no transform")
                T = np.asarray(T, float)
                R = T[:3, :3]
                if T.shape != (4, 4) or not np.all(np.isfinite(T)) or \
                        not np.allclose(R @ R.T, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
                    raise ValueError("not a rigid transform")
                self.camera_pose_source = "tf"
                return T
            except Exception as e:   # tf absent or broken: the constant, said in the answer
                self.camera_pose_source = f"constant (tf base->{frame_id or '?'}: {e})"
        return self.T_base_camera

    def find(self, names):
        """FindObjectsResponse for the request's names (empty = all)."""
        resp = FindObjectsResponse()
        try:
            names = list(names)
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"names {dup} asked more than once: each object is in the scene once")
            wanted = check_names(names)
            t0 = time.monotonic()
            if self.source is not None:
                self.source.open()
            try:
                self._fresh_frame()
                t1 = time.monotonic()
                rgb, depth, cam, frame_id, stamp = self._frame()
            finally:
                if self.source is not None:
                    self.source.close()
            with self.busy:          # a re-find of a lost object may be running
                t2 = time.monotonic()
                res = self.init.find(rgb, depth, wanted, camera=cam)
        except Exception as e:  # bad input of any kind: answer, never die
            resp.success = False
            resp.message = str(e)
            return resp, None
        found = []
        for f in res.found:
            why = pose_in_view(cam, f.T_mesh, 0.0, self.frame_check.near, self.frame_check.far)
            if why:
                res.missing[f.name] = f"found, but its {why}"
            else:
                found.append(f)
        res.found = found
        for f in res.found:
            resp.found_objects.append(object_state(f.name, f.T_mesh, frame_id, stamp,
                                                   self.package, self.directory))
            resp.scores.append(f.score)
        why = "; ".join(f"{n}: {r}" for n, r in res.missing.items())
        loose = yaw_note(res.found)
        if names:
            resp.success = not res.missing
        else:
            resp.success = bool(res.found)
        resp.message = (f"found {len(res.found)} object(s) in {res.seconds:.2f} s"
                        + (f" (after {t1 - t0:.2f} s for the RGB frame, {t2 - t1:.2f} s for the detector)"
                           if t2 - t0 >= 0.05 else "")
                        + (f"; missing {why}" if why else "")
                        + (f"; handle not seen: {loose}" if loose else "")
                        + ("" if self.camera_pose_source == "tf" or self.camera_pose is None
                           else f"; camera pose: {self.camera_pose_source}"))
        return resp, res
