"""The ``particle_tracker`` / ``gaussian_tracker`` nodes (shared/INTERFACES.md).

Wiring only: params from the private namespace (``config/<kind>_tracker.yaml``),
``~depth_image_topic`` and ``~camera_info_topic`` in, ``~object_state`` (one
ObjectState per object per frame, as DBOT) and ``~objects_state`` out,
services ``~track_objects``, ``~run_object_tracker`` and ``~stop``, and
``~track_status`` (TrackStatus) with every ``objects_state``.

Every depth frame is validated (``perception.frame_check``, ``~frame_check/*``:
the image's fields against its data and byte order, the range, implausible
jumps) before the filter sees it. A rejected frame changes nothing and
publishes no ``objects_state``; it does publish a ``track_status`` with its
stamp (confidence 0 for every object: that frame supports nothing, the
unsupported time counting on), so the skips are visible.

Frames go through a one-slot buffer: a frame that arrives while one is being
processed replaces the waiting one (latest wins) and the skip is logged, as
DBOT's "An Image has been skipped because update was too slow!". A bad frame
(wrong size or encoding, no valid pixel, no camera_info yet) is logged
(throttled) and skipped; a bad request answers ``success: false`` and leaves
the tracked objects as they were; a ``track_objects`` of more than
``~max_objects`` (7) objects is refused. ``/diagnostics``: the depth and
camera_info rates and ages, poses out, frames rejected and skipped, the last
error and the objects lost.
"""
from __future__ import annotations

import threading

import rospy
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger, TriggerResponse

from tradedctl.msg import ObjectState, ObjectsState, TrackStatus
from tradedctl.perception.tracking import MultiObjectTracker
from tradedctl.ros.convert import camera_from_info
from tradedctl.ros.tracker import depth_from_msg, request_from_msg, state_to_msg, states_to_msg, track_status_msg
from tradedctl.ros.health import NodeDiagnostics
from tradedctl.srv import (RunMultiObjectTracker, RunMultiObjectTrackerResponse, RunObjectTracker,
                           RunObjectTrackerResponse)


class TrackerNode:
    def __init__(self, kind: str):
        self.kind = kind
        cfg = rospy.get_param("~", {})
        self.tracker = MultiObjectTracker(kind, params=cfg, nthreads=int(cfg.get("threads", 1)),
                                          seed=int(cfg.get("seed", 0)))
        objects = cfg.get("objects", {}) or {}
        self.mesh_package = objects.get("package", "tradedctl")
        self.mesh_directory = objects.get("directory", "meshes")
        self.camera_frame = None
        self.info_timeout = float(cfg.get("camera_info_timeout", 60.0))
        self.pub_one = rospy.Publisher("~object_state", ObjectState, queue_size=100)
        self.pub_all = rospy.Publisher("~objects_state", ObjectsState, queue_size=10)
        self.pub_status = rospy.Publisher("~track_status", TrackStatus, queue_size=10)
        self.max_objects = int(cfg.get("max_objects", 7))
        self.diag = NodeDiagnostics()   # /diagnostics: depth in / poses out, frames rejected and skipped, lost
        self.diag.expect_input("depth", max_age=5.0)
        self.diag.expect_input("camera_info", required=False)
        self.diag.expect_input("poses out", required=False)
        self.rejected = 0
        self._slot = None
        self._cv = threading.Condition()
        self.skipped = 0
        self.processed = 0
        depth_topic = cfg.get("depth_image_topic", "/camera/depth/image")
        info_topic = cfg.get("camera_info_topic", "/camera/depth/camera_info")
        rospy.Subscriber(info_topic, CameraInfo, self._on_info, queue_size=1)
        rospy.Subscriber(depth_topic, Image, self._on_depth, queue_size=1, buff_size=2 ** 24)
        rospy.Service("~track_objects", RunMultiObjectTracker, self._srv_track)
        rospy.Service("~run_object_tracker", RunObjectTracker, self._srv_add)
        rospy.Service("~stop", Trigger, self._srv_stop)
        self._started = rospy.get_time()
        threading.Thread(target=self._worker, daemon=True).start()
        rospy.loginfo("%s_tracker: depth %s, camera_info %s, downsampling %d", kind, depth_topic, info_topic,
                      self.tracker.factor)

    # -- inputs ------------------------------------------------------------
    def _on_info(self, msg):
        self.diag.tick("camera_info")
        try:
            cam = camera_from_info(msg)
            self.tracker.set_camera(cam)
            self.camera_frame = cam.frame_id
        except ValueError as e:
            rospy.logwarn_throttle(5.0, f"{self.kind}_tracker: bad camera_info skipped: {e}")

    def _on_depth(self, msg):
        self.diag.tick("depth")
        self.diag.count("depth frames in")
        with self._cv:
            if self._slot is not None:
                self.skipped += 1
                self.diag.count("frames skipped (latest wins)")
                rospy.logwarn_throttle(5.0, "An Image has been skipped because update was too slow! "
                                            f"({self.skipped} so far; consider fewer particles)")
            self._slot = msg
            self._cv.notify()

    def _worker(self):
        while not rospy.is_shutdown():
            with self._cv:
                while self._slot is None and not rospy.is_shutdown():
                    self._cv.wait(0.5)
                msg, self._slot = self._slot, None
            if msg is not None:
                self._process(msg)

    def _process(self, msg):
        if not self.tracker.has_camera:
            if rospy.get_time() - self._started > self.info_timeout:
                rospy.logwarn_throttle(10.0, f"{self.kind}_tracker: no camera_info yet; depth frames skipped")
            return
        frame = msg.header.frame_id or self.camera_frame or ""
        try:
            depth = depth_from_msg(msg, self.tracker.frame_check)
            states = self.tracker.update(depth, msg.header.stamp.to_sec())
        except ValueError as e:       # FrameRejected included: nothing changed
            self.rejected += 1
            self.diag.count("frames rejected")
            self.diag.error(f"depth frame rejected: {e}")
            rospy.logwarn_throttle(5.0, f"{self.kind}_tracker: depth frame rejected ({self.rejected} so far): {e}")
            skipped = self.tracker.rejected_states(msg.header.stamp.to_sec())
            if skipped:
                self.pub_status.publish(track_status_msg(skipped, frame, msg.header.stamp))
            return
        except Exception as e:  # never let one frame kill the node
            rospy.logerr_throttle(5.0, f"{self.kind}_tracker: frame failed: {type(e).__name__}: {e}")
            self.diag.error(f"frame failed: {type(e).__name__}: {e}")
            return
        self.processed += 1
        if not states:
            return
        for s in states:
            self.pub_one.publish(state_to_msg(s, frame, msg.header.stamp))
        self.pub_all.publish(states_to_msg(states, frame, msg.header.stamp))
        status = track_status_msg(states, frame, msg.header.stamp)
        self.pub_status.publish(status)
        self.diag.count("frames tracked")
        self.diag.tick("poses out")
        lost = [n for n, l in zip(status.names, status.lost) if l]
        if lost and self.processed % 30 == 0:
            self.diag.error(f"lost: {', '.join(lost)}")

    # -- services ----------------------------------------------------------
    def _requests(self, objects):
        return [request_from_msg(o, self.camera_frame, self.mesh_package, self.mesh_directory) for o in objects]

    def _srv_track(self, req):
        if len(req.objects) > self.max_objects:
            return RunMultiObjectTrackerResponse(
                False, f"{len(req.objects)} objects asked, at most ~max_objects = {self.max_objects}; "
                       f"tracking unchanged")
        try:
            reqs = self._requests(req.objects)
            self.tracker.track(reqs)
        except ValueError as e:
            return RunMultiObjectTrackerResponse(False, str(e))
        names = ", ".join(r.name for r in reqs)
        wait = "" if self.tracker.has_camera else " (waiting for camera_info)"
        rospy.loginfo(f"{self.kind}_tracker: tracking {names}{wait}")
        return RunMultiObjectTrackerResponse(True, f"tracking {len(reqs)} objects: {names}{wait}")

    def _srv_add(self, req):
        try:
            (r,) = self._requests([req.object_state])
            if r.name not in self.tracker.names and len(self.tracker.names) >= self.max_objects:
                raise ValueError(f"already tracking {len(self.tracker.names)} objects (~max_objects = "
                                 f"{self.max_objects}); {r.name} not added")
            self.tracker.add(r)
        except ValueError as e:
            return RunObjectTrackerResponse(False, str(e))
        return RunObjectTrackerResponse(True, f"tracking {r.name} ({len(self.tracker.names)} objects)")

    def _srv_stop(self, _req):
        n = len(self.tracker.names)
        self.tracker.stop()
        return TriggerResponse(True, f"stopped tracking {n} objects")


def main(kind: str):
    rospy.init_node(f"{kind}_tracker")
    TrackerNode(kind)
    rospy.spin()
