"""ROS conversions of the sim node (no master needed)."""
import numpy as np
import pytest
import rospy
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tradedctl.geometry import invert, make_pose, rot_z
from tradedctl.ros.convert import msg_to_pose
from tradedctl.ros.sim import (objects_state_msg, segmentation_from_msg, segmentation_msg,
                               trajectory_from_msg, transform_msg)
from tradedctl.scene.camera import CameraModel


def test_trajectory_from_msg():
    m = JointTrajectory(joint_names=["a", "b"])
    for t in (0.5, 1.0):
        m.points.append(JointTrajectoryPoint(positions=[t, -t], time_from_start=rospy.Duration.from_sec(t)))
    names, t, Q = trajectory_from_msg(m)
    assert names == ["a", "b"] and np.allclose(t, [0.5, 1.0]) and np.allclose(Q, [[0.5, -0.5], [1.0, -1.0]])
    m.points[1].positions = [1.0]
    with pytest.raises(ValueError, match="point 1"):
        trajectory_from_msg(m)
    with pytest.raises(ValueError, match="no points"):
        trajectory_from_msg(JointTrajectory(joint_names=["a"]))
    with pytest.raises(ValueError, match="no joint_names"):
        trajectory_from_msg(JointTrajectory())


@pytest.mark.parametrize("field,value,match", [
    ("velocities", [0.1], "1 velocities for 2 joints"),
    ("velocities", [0.1, float("nan")], "velocities contain NaN"),
    ("accelerations", [0.0, 0.0, 0.0], "3 accelerations"),
    ("effort", [float("inf"), 0.0], "effort contain NaN"),
])
def test_trajectory_from_msg_refuses_malformed_optional_fields(field, value, match):
    m = JointTrajectory(joint_names=["a", "b"])
    m.points.append(JointTrajectoryPoint(positions=[0.1, 0.2], time_from_start=rospy.Duration.from_sec(1.0)))
    trajectory_from_msg(m)                                   # no optional fields: fine
    m.points[0].velocities = [0.0, 0.0]
    trajectory_from_msg(m)                                   # one a joint: fine
    setattr(m.points[0], field, value)
    with pytest.raises(ValueError, match=match):
        trajectory_from_msg(m)


def test_objects_state_in_camera_frame():
    cam = CameraModel()
    T = make_pose(rot_z(0.3), (0.6, -0.3, -0.15))
    stamp = rospy.Time.from_sec(1.5)
    m = objects_state_msg({"cup": T}, {"cup": (np.array([0.1, 0, 0]), np.zeros(3))},
                          invert(cam.T_base_camera), cam.frame_id, stamp)
    o = m.objects_state[0]
    assert o.name == "cup" and (o.ori.package, o.ori.directory, o.ori.name) == ("tradedctl", "meshes", "cup.obj")
    assert o.pose.header.frame_id == "head_camera" and o.pose.header.stamp == stamp
    assert np.allclose(cam.T_base_camera @ msg_to_pose(o.pose.pose), T, atol=1e-9)
    v = o.velocity.twist.linear
    assert np.allclose(cam.T_base_camera[:3, :3] @ [v.x, v.y, v.z], [0.1, 0, 0])


def test_segmentation_roundtrip_and_tf():
    seg = np.random.default_rng(0).integers(0, 8, (48, 64)).astype(np.int32)
    m = segmentation_msg(seg, "head_camera", rospy.Time(2))
    assert m.encoding == "32SC1" and np.array_equal(segmentation_from_msg(m), seg)
    tf = transform_msg(make_pose(t=(0, 0, 0.93)), "world", "base", rospy.Time(0))
    assert tf.child_frame_id == "base" and tf.transform.translation.z == pytest.approx(0.93)
