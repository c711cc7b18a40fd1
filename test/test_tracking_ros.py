"""Tracker message conversions (ros/tracker.py), no master needed."""
import math

import numpy as np
import pytest
import rospy

from tradedctl.geometry import make_pose, rot_z
from tradedctl.msg import ObjectOri, ObjectState
from tradedctl.perception.tracking import TrackedState
from tradedctl.ros.convert import msg_to_pose, pose_stamped
from tradedctl.ros.tracker import request_from_msg, state_to_msg, states_to_msg


def state(name="cup", ori=("", "", ""), T=None, frame="head_camera"):
    T = make_pose(rot_z(0.3), (0.1, 0.0, 1.0)) if T is None else T
    return ObjectState(name=name, ori=ObjectOri(*ori), pose=pose_stamped(T, frame, rospy.Time(0)))


def test_request_default_mesh_and_explicit_ori():
    r = request_from_msg(state(), "head_camera")
    assert r.name == "cup" and r.mesh_path.name == "cup.obj" and r.mesh_path.is_file()
    assert np.allclose(r.T_cam_obj, make_pose(rot_z(0.3), (0.1, 0.0, 1.0)))
    r2 = request_from_msg(state("mine", ("tradedctl", "meshes", "bowl.obj")), "head_camera")
    assert r2.mesh_path.name == "bowl.obj" and r2.ori == ("tradedctl", "meshes", "bowl.obj")


@pytest.mark.parametrize("msg,why", [
    (state(""), "empty"),
    (state("teacup"), "mesh"),
    (state("cup", ("tradedctl", "meshes", "nope.obj")), "mesh"),
    (state("cup", frame="base"), "frame"),
])
def test_request_errors(msg, why):
    with pytest.raises(ValueError, match=why):
        request_from_msg(msg, "head_camera")


def test_request_bad_quaternions():
    m = state()
    m.pose.pose.orientation.x = math.nan
    with pytest.raises(ValueError, match="cup"):
        request_from_msg(m, "head_camera")
    m = state()
    m.pose.pose.orientation.w = 2.0
    with pytest.raises(ValueError, match="unit"):
        request_from_msg(m, "head_camera")


def test_state_messages_carry_stamp_frame_and_velocity():
    T = make_pose(t=(0.0, 0.1, 0.9))
    s = TrackedState("cube", T, np.array([0.1, 0, 0]), np.array([0, 0, 0.5]), ("tradedctl", "meshes", "cube.obj"))
    stamp = rospy.Time(12, 5)
    m = state_to_msg(s, "head_camera", stamp)
    assert m.pose.header.stamp == stamp and m.velocity.header.frame_id == "head_camera"
    assert np.allclose(msg_to_pose(m.pose.pose), T)
    assert m.velocity.twist.linear.x == pytest.approx(0.1) and m.velocity.twist.angular.z == pytest.approx(0.5)
    assert m.ori.name == "cube.obj"
    all_ = states_to_msg([s, s], "head_camera", stamp)
    assert len(all_.objects_state) == 2
