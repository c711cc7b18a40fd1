"""ROS <-> library for intent: tradedctl/Hand, tradedctl/Intent, object
positions from ObjectsState (head_camera or base frame) or from a param."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point, Vector3

from tradedctl import geometry as G
from tradedctl.intent.hand import HandFrame
from tradedctl.ros.leap import hand_fields_to_frame
from tradedctl.scene.camera import CameraModel


def hand_msg_to_frame(msg) -> HandFrame:
    """tradedctl/Hand -> HandFrame (time = header stamp)."""
    return hand_fields_to_frame(msg, msg.header.stamp.to_sec())


def frame_to_hand_msg(frame: HandFrame, stamp, frame_id: str = "leap_hands"):
    from tradedctl.msg import Hand
    m = Hand()
    m.header.stamp, m.header.frame_id = stamp, frame_id
    m.is_present = bool(frame.is_present)
    m.confidence = float(frame.confidence)
    m.roll, m.pitch, m.yaw = float(frame.roll), float(frame.pitch), float(frame.yaw)
    m.direction = Vector3(*map(float, frame.direction))
    m.normal = Vector3(*map(float, frame.normal))
    m.grab_strength, m.pinch_strength = float(frame.grab_strength), float(frame.pinch_strength)
    m.palm_velocity = [float(v) for v in frame.palm_velocity]
    m.palm_center = Point(*map(float, frame.palm_center))
    return m


def intent_msg(result, header):
    from tradedctl.msg import Intent
    m = Intent()
    m.header = header
    m.object_names = list(result.object_names)
    m.object_probabilities = [float(p) for p in result.object_probabilities]
    m.directions = list(result.directions)
    m.direction_probabilities = [float(p) for p in result.direction_probabilities]
    m.object_name, m.direction = result.object_name, result.direction
    m.consecutive = int(result.consecutive)
    m.goal_identified = bool(result.goal_identified)
    return m


def objects_state_stamp(msg) -> float:
    """The latest pose stamp of an ObjectsState (s; 0 when none is set)."""
    return max([s.pose.header.stamp.to_sec() for s in msg.objects_state] or [0.0])


def objects_state_to_positions(msg, frames=None) -> dict:
    """{name: base-frame position} of an ObjectsState; ``frames`` maps each pose's
    frame id to ``T_base_frame`` (``ros.frames.TfFrames`` in the node; default the
    built-in ``constant_frames()``). Bad entries and unknown frames are left out."""
    from tradedctl.ros.frames import constant_frames
    frames = constant_frames() if frames is None else frames
    out = {}
    for s in msg.objects_state:
        p = s.pose.pose.position
        v = np.array([p.x, p.y, p.z], dtype=float)
        if not s.name or not np.all(np.isfinite(v)):
            continue
        try:
            T = frames[s.pose.header.frame_id.lstrip("/") or CameraModel().frame_id]
        except KeyError:
            continue
        out[s.name] = G.transform_points(T, v[None])[0]
    return out


def positions_from_param(value) -> dict:
    """{name: (x, y, z)} from a param dict name -> [x, y, z] (base frame); ValueError."""
    if not isinstance(value, dict):
        raise ValueError("object positions param must be a dict name -> [x, y, z]")
    out = {}
    for k, v in value.items():
        a = np.asarray(v, dtype=float).reshape(-1)
        if a.size != 3 or not np.all(np.isfinite(a)):
            raise ValueError(f"position of {k!r} must be 3 finite numbers, got {v!r}")
        out[str(k)] = a
    return out


class TrackedObjects:
    """The objects the tracker reports now (no rospy: times are passed in).

    ``update(positions, now)`` with each ObjectsState's {name: position};
    ``current(now)`` -> {name: position} of the objects seen within ``timeout``
    s, or in the newest message (an object drops out when the tracker reported
    without it for that long, not when the tracker is silent). The intent node passes message stamps (the tracker's pose stamps, the
    hand frame's stamp), so a node that lags behind its input drops nothing
    it should keep. A message that shares no name with the objects held is a new scene and
    replaces them; ``keep_missing`` keeps every object ever seen instead
    (the old behaviour): one the tracker no longer reports (picked) at the place
    it was first seen, where it stood on the table (not where the tracker last
    followed it, in the gripper), as the in-process episode keeps it.
    """

    def __init__(self, timeout: float = 1.0, keep_missing: bool = False):
        self.timeout, self.keep_missing = float(timeout), bool(keep_missing)
        self.seen = {}          # name -> (position, last time seen)
        self.first = {}         # name -> position when first seen (keep_missing)
        self.previous, self.scene_start = {}, -np.inf    # the scene before, for frames older than this one

    def update(self, positions: dict, now: float):
        if not positions:
            return
        if not self.keep_missing and self.seen and not set(positions) & set(self.seen):
            self.previous, self.scene_start = self.seen, float(now)     # a new scene
            self.seen = {}
        for n, p in positions.items():
            self.seen[n] = (np.asarray(p, dtype=float).reshape(3), float(now))
            self.first.setdefault(n, self.seen[n][0])

    def current(self, now: float) -> dict:
        """Objects at time ``now``; a frame stamped before the current scene began (a
        node lagging behind its input) still gets the scene it was recorded in."""
        if self.keep_missing:
            fresh = self._fresh(now)
            return {n: fresh[n] if n in fresh else self.first[n] for n in self.seen}
        return self._fresh(now)

    def _fresh(self, now: float) -> dict:
        """The objects not left out of the tracker's output for over ``timeout`` s: seen within
        ``timeout`` of ``now``, or in the newest message (a tracker that fell silent, e.g. on a
        loaded machine, leaves its last layout in place; traded_control names a dead tracker,
        ``objects_max_age``)."""
        src = self.previous if now < self.scene_start else self.seen
        latest = max((v[1] for v in src.values()), default=-np.inf)
        return {n: v[0] for n, v in src.items() if now - v[1] <= self.timeout or v[1] >= latest}

    def on_table(self, now: float) -> set:
        """Names the tracker reported within ``timeout`` s of ``now`` (kept or
        not): the objects still on the table, the goal's candidates."""
        return set(self._fresh(now))
