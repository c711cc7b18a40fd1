"""Conversions between the tracker services/messages (DBOT's ObjectState) and
the tracker facade's types (``perception.tracking``)."""
from __future__ import annotations

from pathlib import Path

from tradedctl.msg import ObjectOri, ObjectState, ObjectsState
from tradedctl.perception.tracking import TrackedState, TrackRequest
from tradedctl.ros.convert import msg_to_pose, pose_stamped, twist_stamped
from tradedctl.scene.catalogue import MESH_DIRECTORY, MESH_PACKAGE, resolve_mesh

__all__ = ["request_from_msg", "state_to_msg", "states_to_msg"]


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
