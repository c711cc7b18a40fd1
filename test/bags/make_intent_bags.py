"""Writes the intent rostest bags: one simulated ``normal`` user's ``top`` reach
for the cup (layout below), 180 Hz, with a few bad frames mixed in:

* ``intent_cup_top_hand.bag``: ``/hand`` (tradedctl/Hand); one NaN frame and
  the user's dropped frames (``is_present`` false);
* ``intent_cup_top_leap.bag``: the same frames as ``leap_motion/Human`` on
  ``/leap_motion/leap_device`` (right hand), plus the objects on
  ``/particle_tracker/objects_state`` (ObjectsState, head_camera frame, 10 Hz).

Run: python test/bags/make_intent_bags.py   (committed output; re-run to remake)
"""
from pathlib import Path

import numpy as np

from tradedctl import geometry as G
from tradedctl.bagio import BagWriter, header
from tradedctl.intent.layout import Layout
from tradedctl.intent.users import SimulatedUser
from tradedctl.ros.leap import LEAP_MSGS
from tradedctl.scene.camera import CameraModel

HERE = Path(__file__).parent
#: The layout (base frame), also in test/intent_hand.test's ~object_positions.
LAYOUT = {"cube": [0.56, -0.08, -0.15], "cup": [0.64, -0.32, -0.15], "bowl": [0.58, -0.58, -0.15]}
USER_SEED, EPISODE_SEED, T0 = 7, 3, 1.0


def episode():
    layout = Layout.from_dict({k: np.array(v) for k, v in LAYOUT.items()})
    return SimulatedUser("normal", USER_SEED).episode(layout, "cup", "top", seed=EPISODE_SEED)


def _human(bag, f, t, seq: int):
    """A ``leap_motion/Human`` of one frame: the right hand from ``f``, no left hand."""
    right = _hand(bag, f, t, True)
    left = _hand(bag, type(f)(t=f.t, is_present=False, confidence=0.0), t, True)
    return bag.cls("leap_motion/Human")(
        header=header(bag.ts, t, "leap_hands", seq), lmc_frame_id=seq, nr_of_hands=int(f.is_present),
        nr_of_fingers=0, nr_of_gestures=0, current_frames_per_second=180.0, to_string="",
        right_hand=right, left_hand=left)


def _hand(bag, f, t, leap: bool, nan=False):
    V3, P = bag.cls("geometry_msgs/Vector3"), bag.cls("geometry_msgs/Point")
    pc = np.array(f.palm_center, float)
    if nan:
        pc = pc * np.nan
    kw = dict(header=header(bag.ts, t, "leap_hands"), is_present=f.is_present,
              confidence=float(f.confidence), roll=float(f.roll), pitch=float(f.pitch), yaw=float(f.yaw),
              direction=V3(*map(float, f.direction)), normal=V3(*map(float, f.normal)),
              grab_strength=float(f.grab_strength), pinch_strength=float(f.pinch_strength),
              palm_velocity=np.asarray(f.palm_velocity, dtype=np.float32), palm_center=P(*map(float, pc)))
    if not leap:
        return bag.cls("tradedctl/Hand")(**kw)
    Pose, Q = bag.cls("geometry_msgs/Pose"), bag.cls("geometry_msgs/Quaternion")
    pose = Pose(position=P(0.0, 0.0, 0.0), orientation=Q(0.0, 0.0, 0.0, 1.0))
    arm = bag.cls("leap_motion/Arm")(header=header(bag.ts, t), elbow=pose, wrist=pose,
                                     center=np.zeros(3, np.float32), direction=V3(0.0, 0.0, -1.0))
    return bag.cls("leap_motion/Hand")(
        lmc_hand_id=1, valid_gestures=False, time_visible=float(t - T0), palm_width=0.08,
        sphere_radius=0.05, sphere_center=np.zeros(3, np.float32), to_string="", finger_list=[],
        gesture_list=[], arm=arm, **kw)


def main():
    ep = episode()
    nan_at = ep.onset + 40
    with BagWriter(HERE / "intent_cup_top_hand.bag") as bag:
        for i, f in enumerate(ep.frames):
            t = T0 + f.t
            bag.write("/hand", "tradedctl/Hand", _hand(bag, f, t, False, nan=i == nan_at), t)
    cam = CameraModel()
    T_cam_base = G.invert(cam.T_base_camera)
    with BagWriter(HERE / "intent_cup_top_leap.bag", extra_types=LEAP_MSGS) as bag:
        for i, f in enumerate(ep.frames):
            t = T0 + f.t
            bag.write("/leap_motion/leap_device", "leap_motion/Human", _human(bag, f, t, i), t)
            if i % 18 == 0:
                PS, PoseS, Tw = (bag.cls("geometry_msgs/PoseStamped"), bag.cls("geometry_msgs/Pose"),
                                 bag.cls("geometry_msgs/TwistStamped"))
                P, Q, V3 = bag.cls("geometry_msgs/Point"), bag.cls("geometry_msgs/Quaternion"), bag.cls("geometry_msgs/Vector3")
                states = []
                for name, p in LAYOUT.items():
                    Tc = T_cam_base @ G.make_pose(t=p)
                    pos, q = G.pq_from_pose(Tc)
                    states.append(bag.cls("tradedctl/ObjectState")(
                        name=name, ori=bag.cls("tradedctl/ObjectOri")("tradedctl", "meshes", f"{name}.obj"),
                        pose=PS(header=header(bag.ts, t, cam.frame_id), pose=PoseS(position=P(*pos), orientation=Q(*q))),
                        velocity=Tw(header=header(bag.ts, t, cam.frame_id),
                                    twist=bag.cls("geometry_msgs/Twist")(linear=V3(0.0, 0.0, 0.0), angular=V3(0.0, 0.0, 0.0)))))
                bag.write("/particle_tracker/objects_state", "tradedctl/ObjectsState",
                          bag.cls("tradedctl/ObjectsState")(active_object_id=0, objects_state=states), t)
    print(f"{len(ep.frames)} frames ({ep.duration:.2f} s), onset {ep.onset}, bags in {HERE}")


if __name__ == "__main__":
    main()
