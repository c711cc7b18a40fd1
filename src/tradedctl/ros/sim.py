"""ROS conversions of the sim node: trajectories, joint states, tf, ground-truth objects state."""
from __future__ import annotations

import json

import numpy as np
from geometry_msgs.msg import Transform, TransformStamped, Quaternion, Vector3
from sensor_msgs.msg import Image, JointState

from tradedctl import geometry as G
from tradedctl.msg import ObjectOri, ObjectsState, ObjectState
from tradedctl.ros.convert import pose_stamped, twist_stamped
from tradedctl.scene.catalogue import MESH_DIRECTORY, MESH_PACKAGE, spec


def point_error(i: int, pt, n_joints: int):
    """Why point ``i`` of a JointTrajectory with ``n_joints`` joints is malformed, or None.

    Positions must match the joint names; velocities, accelerations and
    effort are optional (empty) but, when given, must match too and be
    finite. The follower interpolates positions only, so a malformed
    optional field would otherwise be accepted silently."""
    if len(pt.positions) != n_joints:
        return f"point {i} has {len(pt.positions)} positions for {n_joints} joints"
    for field in ("velocities", "accelerations", "effort"):
        v = getattr(pt, field)
        if len(v) not in (0, n_joints):
            return f"point {i} has {len(v)} {field} for {n_joints} joints (give none or one a joint)"
        if len(v) and not np.all(np.isfinite(np.asarray(v, dtype=float))):
            return f"point {i}: {field} contain NaN or inf"
    return None


def trajectory_from_msg(msg):
    """(joint names, times (N,), positions (N, J)) of a trajectory_msgs/JointTrajectory.

    ValueError says what is wrong (no joints, no points, a malformed point:
    ``point_error``). Values (NaN, limits) are checked by
    ``World.check_trajectory``.
    """
    names = list(msg.joint_names)
    if not names:
        raise ValueError("trajectory has no joint_names")
    if not msg.points:
        raise ValueError("trajectory has no points")
    Q, t = [], []
    for i, pt in enumerate(msg.points):
        err = point_error(i, pt, len(names))
        if err:
            raise ValueError(err)
        Q.append(list(pt.positions))
        t.append(pt.time_from_start.to_sec())
    return names, np.array(t, dtype=float), np.array(Q, dtype=float)


def segmentation_msg(seg, frame_id: str, stamp) -> Image:
    """Ground-truth segmentation as a ``32SC1`` image of catalogue class ids (0 = not an object)."""
    seg = np.ascontiguousarray(seg, dtype="<i4")
    m = Image(height=seg.shape[0], width=seg.shape[1], encoding="32SC1", is_bigendian=0,
              step=seg.shape[1] * 4, data=seg.tobytes())
    m.header.frame_id, m.header.stamp = frame_id, stamp
    return m


def segmentation_from_msg(msg: Image) -> np.ndarray:
    if msg.encoding != "32SC1":
        raise ValueError(f"segmentation encoding {msg.encoding!r}, expected 32SC1")
    return np.frombuffer(msg.data, dtype=">i4" if msg.is_bigendian else "<i4").reshape(msg.height, msg.width)


def joint_state_msg(positions: dict, velocities: dict, stamp) -> JointState:
    m = JointState()
    m.header.stamp = stamp
    m.name = list(positions)
    m.position = [float(positions[n]) for n in m.name]
    m.velocity = [float(velocities.get(n, 0.0)) for n in m.name]
    return m


def end_effector_state_msg(state: dict, stamp, gripper_id: int = 65538):
    """``EndEffectorState`` (baxter_core_msgs' fields) of ``World.gripper_state``: enabled,
    calibrated, ready; ``gripping`` while an object is held, ``missed`` for a gripper
    closed on nothing; ``position`` in percent (100 = open), ``force`` 100 % while held."""
    from tradedctl.msg import EndEffectorState
    T, F = EndEffectorState.STATE_TRUE, EndEffectorState.STATE_FALSE
    m = EndEffectorState(timestamp=stamp, id=gripper_id, enabled=T, calibrated=T, ready=T, error=F, reverse=F)
    m.moving = T if state["moving"] else F
    m.gripping = T if state["held"] else F
    m.missed = T if (state["closed"] and not state["held"] and not state["moving"]) else F
    m.position = float(state["position"])
    m.force = 100.0 if state["held"] else 0.0
    m.state = json.dumps({"holding": state["held"], "commanded": "closed" if state["closed"] else "open"})
    return m


def transform_msg(T, parent: str, child: str, stamp) -> TransformStamped:
    p, q = G.pq_from_pose(T)
    m = TransformStamped(transform=Transform(translation=Vector3(*p), rotation=Quaternion(*q)))
    m.header.frame_id, m.header.stamp, m.child_frame_id = parent, stamp, child
    return m


def objects_state_msg(poses: dict, velocities: dict, T_frame_base, frame_id: str, stamp) -> ObjectsState:
    """Ground-truth ``ObjectsState``: poses ``{name: T_base_obj}`` and velocities ``{name: (v, w)}``
    (base frame, per second) expressed in ``frame_id`` (whose pose is ``inv(T_frame_base)``)."""
    T_frame_base = np.asarray(T_frame_base, dtype=float)
    R = T_frame_base[:3, :3]
    out = ObjectsState(active_object_id=0)
    for n, T in poses.items():
        v, w = velocities.get(n, (np.zeros(3), np.zeros(3)))
        out.objects_state.append(ObjectState(
            name=n, ori=ObjectOri(package=MESH_PACKAGE, directory=MESH_DIRECTORY, name=spec(n).mesh_file),
            pose=pose_stamped(T_frame_base @ T, frame_id, stamp),
            velocity=twist_stamped(R @ np.asarray(v), R @ np.asarray(w), frame_id, stamp)))
    return out
