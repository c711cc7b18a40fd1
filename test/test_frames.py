"""ros.frames: ObjectsState into base through tf; a moved camera changes nothing in base.

No master: the tf2 buffer is filled by hand, as /tf_static would fill it.
"""
import numpy as np
import pytest
import rospy
from geometry_msgs.msg import TransformStamped

from tradedctl import geometry as G
from tradedctl.msg import ObjectState, ObjectsState
from tradedctl.ros.convert import pose_stamped
from tradedctl.ros.frames import TfFrames, constant_frames
from tradedctl.ros.intent import objects_state_to_positions
from tradedctl.ros.planning import objects_state_to_poses
from tradedctl.scene.camera import CameraModel

tf2_ros = pytest.importorskip("tf2_ros")

OBJECTS = {"cup": G.make_pose(G.rot_z(0.4), [0.62, -0.30, -0.15]),
           "cube": G.make_pose(G.rot_z(-1.1), [0.55, -0.08, -0.15])}


def buffer_with(T_base_camera, frame="head_camera"):
    buf = tf2_ros.Buffer(debug=False)
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = "base", frame
    p, q = G.pq_from_pose(T_base_camera)
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = map(float, p)
    t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = map(float, q)
    buf.set_transform_static(t, "test")
    return buf


def scene_seen_from(T_base_camera, frame="head_camera"):
    """The ObjectsState a tracker on that camera publishes (poses in the camera frame)."""
    m = ObjectsState()
    for name, T in OBJECTS.items():
        s = ObjectState(name=name)
        s.pose = pose_stamped(G.invert(T_base_camera) @ T, frame, rospy.Time(0))
        m.objects_state.append(s)
    return m


def moved_camera():
    """The head camera turned 25 deg about base z (a head pan) and raised 6 cm."""
    T = CameraModel().T_base_camera.copy()
    return G.make_pose(G.rot_z(np.radians(25.0)), [0.0, 0.0, 0.06]) @ T


@pytest.mark.parametrize("T_cam", [CameraModel().T_base_camera, moved_camera()], ids=["head", "moved"])
def test_objects_land_in_the_same_place_in_base(T_cam):
    frames = TfFrames(buffer=buffer_with(T_cam))
    poses, problems = objects_state_to_poses(scene_seen_from(T_cam), frames)
    assert problems == []
    for n, T in OBJECTS.items():
        assert np.allclose(poses[n], T, atol=1e-6), n
    pos = objects_state_to_positions(scene_seen_from(T_cam), frames)
    for n, T in OBJECTS.items():
        assert np.allclose(pos[n], T[:3, 3], atol=1e-6), n
    assert frames.source["head_camera"] == "tf"


def test_the_constant_would_misplace_a_moved_camera():
    """What tf is for: the built-in head pose puts every object of the moved camera off."""
    poses, _ = objects_state_to_poses(scene_seen_from(moved_camera()), constant_frames())
    assert min(np.linalg.norm(poses[n][:3, 3] - T[:3, 3]) for n, T in OBJECTS.items()) > 0.1


def test_without_tf_the_constant_is_used_and_said():
    frames = TfFrames(buffer=tf2_ros.Buffer(debug=False))
    T_cam = CameraModel().T_base_camera
    poses, problems = objects_state_to_poses(scene_seen_from(T_cam), frames)
    assert problems == [] and np.allclose(poses["cup"], OBJECTS["cup"], atol=1e-6)
    assert frames.source["head_camera"].startswith("constant")
    assert frames.lookup("head_camera") is None


def test_a_frame_nobody_knows_is_reported_not_raised():
    frames = TfFrames(buffer=tf2_ros.Buffer(debug=False))
    poses, problems = objects_state_to_poses(scene_seen_from(CameraModel().T_base_camera, "kinect2_rgb"), frames)
    assert poses == {} and len(problems) == 2 and "kinect2_rgb" in problems[0]
    assert objects_state_to_positions(scene_seen_from(CameraModel().T_base_camera, "kinect2_rgb"), frames) == {}
