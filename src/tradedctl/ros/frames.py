"""Frames from tf: the one conversion of poses into ``base`` (INTERFACES.md,
second release: "Camera extrinsics come from tf, never from constants in a
consumer").

:class:`TfFrames` is a read-only mapping ``{frame_id: T_base_frame}`` whose
values are looked up in a tf2 buffer (``/tf`` and ``/tf_static``, the latest
transform: the head camera is static on Baxter's head, and a moved one is
picked up at the next lookup). In a node (rospy initialised) the buffer and
its listener are made at construction, so that tf has filled them by the first
message; elsewhere at the first lookup. A lookup never blocks a callback unless
``timeout`` is set. Only when tf has no path from ``base`` to a frame is a
constant used, the one of :func:`constant_frames` (the camera
model's head pose, ``world``), and that is logged once per frame and shown by
``source``. The planner, the intent node and traded_control all convert
ObjectsState through it; the object initializer takes its camera pose from
:meth:`TfFrames.lookup` too.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import rospy

from tradedctl.geometry import invert, pose_from_pq
from tradedctl.scene import workspace
from tradedctl.scene.camera import CameraModel


def constant_frames(camera: CameraModel | None = None) -> dict:
    """{frame_id: T_base_frame} of the built-in frames: the fallback when tf has none
    (and what library tests without tf use)."""
    cam = camera or CameraModel()
    return {cam.frame_id: cam.T_base_camera, "base": np.eye(4), "torso": np.eye(4),
            "world": invert(workspace.WORLD_T_BASE)}


class TfFrames(Mapping):
    """``frames[frame_id]`` -> 4x4 ``T_base_frame`` from tf; KeyError for a frame that
    neither tf nor the fallback knows."""

    def __init__(self, base: str = "base", fallback: dict | None = None, buffer=None,
                 timeout: float = 0.0, node: str = ""):
        self.base = base
        self.fallback = dict(constant_frames() if fallback is None else fallback)
        self.timeout = float(timeout)
        self.node = node or "tf"
        self._buffer = buffer           # else made (with its listener) now in a node, or at the first lookup
        self.source: dict = {}          # frame_id -> "tf" | "constant (why)"
        self._warned = set()
        if self._buffer is None and rospy.core.is_initialized():
            self.buffer                 # listen from now on

    @property
    def buffer(self):
        if self._buffer is None:
            import tf2_ros
            self._buffer = tf2_ros.Buffer()
            self._listener = tf2_ros.TransformListener(self._buffer)
        return self._buffer

    def lookup(self, frame_id: str, stamp=None):
        """T_base_frame from tf at ``stamp`` (else the latest), or None when tf has no path."""
        import tf2_ros
        fid = frame_id.lstrip("/")
        errors = (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException)
        for t in ([stamp] if stamp is not None else []) + [rospy.Time(0)]:
            try:
                if self.timeout > 0:
                    tr = self.buffer.lookup_transform(self.base, fid, t, rospy.Duration(self.timeout))
                else:           # no wait (and no clock needed)
                    tr = self.buffer.lookup_transform(self.base, fid, t)
            except errors as e:
                self._why = str(e) or type(e).__name__
                continue
            p, q = tr.transform.translation, tr.transform.rotation
            return pose_from_pq([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
        return None

    def __getitem__(self, frame_id: str):
        fid = frame_id.lstrip("/")
        if fid == self.base:
            return np.eye(4)
        T = self.lookup(fid) if fid else None
        if T is not None:
            self.source[fid] = "tf"
            return T
        if fid in self.fallback:
            why = getattr(self, "_why", "no transform")
            self.source[fid] = f"constant (no tf {self.base} -> {fid}: {why})"
            if fid not in self._warned:
                self._warned.add(fid)
                rospy.logwarn("%s: no tf %s -> %s (%s); using the built-in constant", self.node, self.base, fid, why)
            return self.fallback[fid]
        raise KeyError(fid)

    def __contains__(self, frame_id) -> bool:
        try:
            self[frame_id]
            return True
        except KeyError:
            return False

    def __iter__(self):
        return iter(sorted(set(self.fallback) | {self.base}))

    def __len__(self) -> int:
        return len(set(self.fallback) | {self.base})
