"""The ros-drivers/leap_motion driver's messages without its package.

``/leap_motion/leap_device`` carries ``leap_motion/Human`` (driver v0.0.12,
shared/reference/dbot.md section 5). The ``intent`` node subscribes with
``rospy.AnyMsg`` and :class:`LeapDecoder` builds the message classes from
the definition that comes with the connection (``genpy.dynamic``), so the
leap_motion package need not be installed. :data:`LEAP_MSGS` are the
definitions (fields only) for writing such messages into bags with
``tradedctl.bagio.BagWriter(extra_types=LEAP_MSGS)``.
"""
from __future__ import annotations

import numpy as np

from tradedctl.intent.hand import HandFrame

HUMAN_TYPE = "leap_motion/Human"

LEAP_MSGS = {
    "leap_motion/Human": """std_msgs/Header header
int32 lmc_frame_id
int32 nr_of_hands
int32 nr_of_fingers
int32 nr_of_gestures
float32 current_frames_per_second
string to_string
Hand right_hand
Hand left_hand
""",
    "leap_motion/Hand": """std_msgs/Header header
int32 lmc_hand_id
bool is_present
bool valid_gestures
float32 time_visible
float32 confidence
float32 roll
float32 pitch
float32 yaw
geometry_msgs/Vector3 direction
geometry_msgs/Vector3 normal
float32 grab_strength
float32 pinch_strength
float32[] palm_velocity
geometry_msgs/Point palm_center
float32 palm_width
float32 sphere_radius
float32[] sphere_center
string to_string
Finger[] finger_list
Gesture[] gesture_list
Arm arm
""",
    "leap_motion/Arm": """std_msgs/Header header
geometry_msgs/Pose elbow
geometry_msgs/Pose wrist
float32[] center
geometry_msgs/Vector3 direction
""",
    "leap_motion/Finger": """std_msgs/Header header
int32 lmc_finger_id
uint8 type
float32 length
float32 width
string to_string
Bone[] bone_list
""",
    "leap_motion/Bone": """std_msgs/Header header
uint8 type
float32 length
float32 width
string to_string
geometry_msgs/Pose bone_start
geometry_msgs/Pose bone_end
float32[] center
""",
    "leap_motion/Gesture": """int32 lmc_gesture_id
bool is_valid
int64 duration_us
float32 duration_s
int32 gesture_state
int32 gesture_type
string to_string
int32[] pointable_ids
""",
}


class LeapDecoder:
    """Decodes ``rospy.AnyMsg`` messages with the connection's own definition."""

    def __init__(self):
        self._classes = {}

    def decode(self, anymsg):
        """The deserialised message (a genpy dynamic class); ValueError if impossible."""
        hdr = getattr(anymsg, "_connection_header", None) or {}
        mtype, mdef = hdr.get("type", ""), hdr.get("message_definition", "")
        if not mtype or not mdef:
            raise ValueError("connection header has no type/message_definition")
        key = (mtype, hdr.get("md5sum", ""))
        if key not in self._classes:
            import genpy.dynamic
            self._classes[key] = genpy.dynamic.generate_dynamic(mtype, mdef)[mtype]
        msg = self._classes[key]()
        msg.deserialize(anymsg._buff)
        return msg


def hand_fields_to_frame(hand, t: float) -> HandFrame:
    """A HandFrame from anything with the fields of leap_motion/Hand or tradedctl/Hand."""
    v = list(getattr(hand, "palm_velocity", []) or [])
    return HandFrame(
        t=float(t), is_present=bool(hand.is_present),
        palm_center=np.array([hand.palm_center.x, hand.palm_center.y, hand.palm_center.z], dtype=float),
        direction=np.array([hand.direction.x, hand.direction.y, hand.direction.z], dtype=float),
        normal=np.array([hand.normal.x, hand.normal.y, hand.normal.z], dtype=float),
        roll=float(hand.roll), pitch=float(hand.pitch), yaw=float(hand.yaw),
        grab_strength=float(hand.grab_strength), pinch_strength=float(hand.pinch_strength),
        palm_velocity=np.array((v + [0.0, 0.0, 0.0])[:3], dtype=float),
        confidence=float(hand.confidence))


def human_to_frame(human) -> HandFrame:
    """The right hand of a ``leap_motion/Human`` (the paper's users reach with the right
    hand); the Human header stamp is the frame time."""
    t = human.header.stamp.to_sec()
    hand = human.right_hand
    if hand is None:
        return HandFrame(t=t, is_present=False)
    return hand_fields_to_frame(hand, t)
