"""ROS-side conversions of intent (no master): Hand/Intent msgs, leap_motion/Human
decoding from a connection's definition, ObjectsState in head_camera."""
import io

import numpy as np
import rospy
from geometry_msgs.msg import Point, Vector3

from tradedctl import geometry as G
from tradedctl.intent.hand import HandFrame
from tradedctl.msg import Hand, ObjectState, ObjectsState
from tradedctl.ros.intent import (frame_to_hand_msg, hand_msg_to_frame, objects_state_to_positions,
                                  positions_from_param)
from tradedctl.ros.leap import LEAP_MSGS, LeapDecoder, human_to_frame
from tradedctl.scene.camera import CameraModel


def _human_definition():
    sep = "\n" + "=" * 80 + "\n"
    parts = [LEAP_MSGS["leap_motion/Human"]]
    for t in ("leap_motion/Hand", "leap_motion/Finger", "leap_motion/Bone", "leap_motion/Gesture",
              "leap_motion/Arm"):
        parts.append(f"MSG: {t}\n" + LEAP_MSGS[t])
    import std_msgs.msg, geometry_msgs.msg
    for cls in (std_msgs.msg.Header, geometry_msgs.msg.Vector3, geometry_msgs.msg.Point,
                geometry_msgs.msg.Pose, geometry_msgs.msg.Quaternion):
        parts.append(f"MSG: {cls._type}\n" + cls._full_text.split(sep)[0])
    return sep.join(parts)


def test_hand_msg_round_trip():
    f = HandFrame(t=12.5, palm_center=np.array([0.01, 0.2, -0.05]), direction=np.array([0, 0, -1.0]),
                  normal=np.array([0, -1.0, 0]), roll=0.1, pitch=-0.2, yaw=0.3, grab_strength=0.7,
                  palm_velocity=np.array([0.1, 0, 0]))
    m = frame_to_hand_msg(f, rospy.Time.from_sec(12.5))
    assert isinstance(m, Hand)
    g = hand_msg_to_frame(m)
    assert np.isclose(g.t, 12.5) and np.allclose(g.palm_center, f.palm_center, atol=1e-6)
    assert np.isclose(g.yaw, 0.3, atol=1e-6) and g.is_present


def test_leap_human_decoded_from_connection_definition():
    import genpy.dynamic
    defn = _human_definition()
    cls = genpy.dynamic.generate_dynamic("leap_motion/Human", defn)["leap_motion/Human"]
    h = cls()
    h.header.stamp = rospy.Time.from_sec(3.25)
    h.right_hand.is_present = True
    h.right_hand.palm_center.y = 0.21
    h.right_hand.normal.y = -1.0
    h.right_hand.yaw = 0.4
    h.right_hand.palm_velocity = [0.0, 0.1, 0.0]
    buf = io.BytesIO()
    h.serialize(buf)
    any_msg = rospy.AnyMsg()
    any_msg._connection_header = {"type": "leap_motion/Human", "message_definition": defn, "md5sum": cls._md5sum}
    any_msg._buff = buf.getvalue()
    dec = LeapDecoder()
    f = human_to_frame(dec.decode(any_msg))
    assert f.is_present and np.isclose(f.t, 3.25) and np.isclose(f.palm_center[1], 0.21)
    assert np.isclose(f.yaw, 0.4) and np.isclose(f.palm_velocity[1], 0.1)
    bad = rospy.AnyMsg()
    bad._connection_header = {}
    bad._buff = b""
    try:
        dec.decode(bad)
        raise AssertionError("no error")
    except ValueError:
        pass


def test_objects_state_from_camera_frame_to_base():
    cam = CameraModel()
    msg = ObjectsState()
    for name, p in {"cup": [0.6, -0.3, -0.15], "cube": [0.55, -0.1, -0.15]}.items():
        s = ObjectState(name=name)
        Tc = G.invert(cam.T_base_camera) @ G.make_pose(t=p)
        s.pose.header.frame_id = "head_camera"
        s.pose.pose.position = Point(*Tc[:3, 3])
        msg.objects_state.append(s)
    nan = ObjectState(name="bowl")
    nan.pose.pose.position = Point(float("nan"), 0, 0)
    msg.objects_state.append(nan)
    pos = objects_state_to_positions(msg)
    assert sorted(pos) == ["cube", "cup"]
    assert np.allclose(pos["cup"], [0.6, -0.3, -0.15], atol=1e-9)
    assert np.allclose(positions_from_param({"a": [1, 2, 3]})["a"], [1, 2, 3])
    for bad in ([1, 2], {"a": [1, 2]}, {"a": [1, "x", 3]}):
        try:
            positions_from_param(bad)
            raise AssertionError("accepted " + repr(bad))
        except ValueError:
            pass
