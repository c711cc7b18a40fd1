"""Conversions between the tracker services/messages (DBOT's ObjectState) and
the tracker facade's types (``perception.tracking``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from tradedctl.msg import ObjectOri, ObjectState, ObjectsState, TrackStatus
from tradedctl.perception.frame_check import FrameCheckParams, FrameRejected, byte_order_hint
from tradedctl.perception.tracking import TrackedState, TrackRequest
from tradedctl.ros.convert import msg_to_pose, pose_stamped, twist_stamped
from tradedctl.scene.catalogue import MESH_DIRECTORY, MESH_PACKAGE, resolve_mesh

__all__ = ["request_from_msg", "state_to_msg", "states_to_msg", "track_status_msg", "depth_from_msg"]


def request_from_msg(msg: ObjectState, camera_frame: str | None = None, package: str = MESH_PACKAGE,
                     directory: str = MESH_DIRECTORY) -> TrackRequest:
    """A TrackRequest from a request's ObjectState; ValueError saying why not.

    An empty ``ori`` means the mesh ``<objects/package>/<objects/directory>/<name>.obj``
    (DBOT's TrackObject rule). The pose must be in the depth image's frame
    (an empty frame_id is taken as that frame)."""
    name = msg.name.strip()
    if not name:
        raise ValueError("empty object name")
    ori = msg.ori
    if ori.package or ori.directory or ori.name:
        pkg, dirn, mesh = ori.package, ori.directory, ori.name
    else:
        pkg, dirn, mesh = package, directory, f"{name}.obj"
    try:
        path = resolve_mesh(pkg, dirn, mesh)
    except (FileNotFoundError, ValueError) as e:
        raise ValueError(f"{name}: unknown mesh ({e})") from None
    frame = msg.pose.header.frame_id
    if frame and camera_frame and frame != camera_frame:
        raise ValueError(f"{name}: pose is in frame {frame!r}; give it in the depth image frame {camera_frame!r}")
    try:
        T = msg_to_pose(msg.pose.pose)
    except ValueError as e:
        raise ValueError(f"{name}: {e}") from None
    return TrackRequest(name, Path(path), T, (pkg, dirn, mesh))


def state_to_msg(s: TrackedState, frame_id: str, stamp) -> ObjectState:
    """One ObjectState: pose and velocity (per second) stamped with the depth image's header."""
    return ObjectState(name=s.name, ori=ObjectOri(*s.ori), pose=pose_stamped(s.T_cam_obj, frame_id, stamp),
                       velocity=twist_stamped(s.linear, s.angular, frame_id, stamp))


def states_to_msg(states, frame_id: str, stamp) -> ObjectsState:
    return ObjectsState(active_object_id=0, objects_state=[state_to_msg(s, frame_id, stamp) for s in states])


def track_status_msg(states, frame_id: str, stamp) -> TrackStatus:
    """TrackStatus of the states of one frame (the depth image's header)."""
    m = TrackStatus(names=[s.name for s in states], confidence=[float(np.clip(s.confidence, 0, 1)) for s in states],
                    lost=[bool(s.lost) for s in states],
                    seconds_unsupported=[float(s.seconds_unsupported) for s in states])
    m.header.frame_id, m.header.stamp = frame_id, stamp
    return m


def depth_from_msg(msg, params: FrameCheckParams | None = None):
    """The depth array of an Image (``convert.depth_image_to_array``), with the
    image's fields checked against its data first; FrameRejected says why not
    (a wrong ``is_bigendian`` flag is named as such)."""
    from tradedctl.ros.convert import depth_image_to_array
    bpp = {"32FC1": 4, "16UC1": 2, "mono16": 2}.get(msg.encoding)
    if bpp is None:
        raise FrameRejected(f"unsupported depth encoding {msg.encoding!r} (want 32FC1 or 16UC1)")
    if msg.height <= 0 or msg.width <= 0:
        raise FrameRejected("empty depth image")
    if msg.step < msg.width * bpp:
        raise FrameRejected(f"step {msg.step} is less than width {msg.width} x {bpp} bytes of {msg.encoding}")
    if len(msg.data) != msg.height * msg.step:
        raise FrameRejected(f"{msg.encoding} image of {msg.height} rows x step {msg.step} needs "
                            f"{msg.height * msg.step} bytes, has {len(msg.data)}")
    try:
        depth = depth_image_to_array(msg)
    except ValueError as e:
        raise FrameRejected(str(e)) from None
    p = params or FrameCheckParams()
    fin = np.isfinite(depth)
    if fin.any():
        inr = np.count_nonzero(fin & (depth >= p.near) & (depth <= p.far))
        if inr < (1.0 - p.max_out_of_range) * np.count_nonzero(fin):
            raw = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[:, :msg.width * bpp]
            hint = byte_order_hint(raw, "f4" if bpp == 4 else "u2", bool(msg.is_bigendian),
                                   1.0 if bpp == 4 else 0.001, p)
            if hint:
                raise FrameRejected(hint)
    return depth
