"""Writes ``intent_scenes_leap.bag``: two demonstrations of one family-B
simulated user (:mod:`tradedctl.intent.users_b`: overlapping sub-movements,
late palm turn) as ``leap_motion/Human`` on ``/leap_motion/leap_device``,
with the objects on ``/particle_tracker/objects_state`` (head_camera, 10 Hz):

1. a scene of TWO objects (cup, bowl): a ``top`` reach for the bowl;
2. 1.5 s without a hand, then a NEW scene of FIVE other objects (cube, jug,
   teapot, sphere, lego_toy; the tracker output changes mid-stream): a
   ``right`` reach for the jug whose palm turns late (this person turns at
   ~77 % of the reach).

Run: python test/bags/make_intent_scene_bags.py   (committed output; re-run to remake)
"""
from pathlib import Path

import numpy as np

from tradedctl import geometry as G
from tradedctl.bagio import BagWriter, header
from tradedctl.intent.layout import random_layout
from tradedctl.intent.users_b import SimulatedUserB
from tradedctl.ros.leap import LEAP_MSGS
from tradedctl.scene.camera import CameraModel

HERE = Path(__file__).parent
USER_SEED = 3
SCENES = [  # (names, layout seed, target, direction, episode seed)
    (["cup", "bowl"], 31, "bowl", "top", 1),
    (["cube", "jug", "teapot", "sphere", "lego_toy"], 32, "jug", "right", 2),
]
T0, GAP = 1.0, 1.5


def episodes():
    user = SimulatedUserB("normal", USER_SEED)
    out = []
    for names, ls, target, d, es in SCENES:
        layout = random_layout(ls, names=names)
        out.append((layout, user.episode(layout, target, d, seed=es)))
    return out


def main():
    from make_intent_bags import _human
    cam = CameraModel()
    T_cam_base = G.invert(cam.T_base_camera)
    t_start = T0
    seq = 0
    with BagWriter(HERE / "intent_scenes_leap.bag", extra_types=LEAP_MSGS) as bag:
        P, Q, V3 = bag.cls("geometry_msgs/Point"), bag.cls("geometry_msgs/Quaternion"), bag.cls("geometry_msgs/Vector3")
        PS, PoseS, Tw = (bag.cls("geometry_msgs/PoseStamped"), bag.cls("geometry_msgs/Pose"),
                         bag.cls("geometry_msgs/TwistStamped"))

        def objects(layout, t):
            states = []
            for name, p in layout.as_dict().items():
                pos, q = G.pq_from_pose(T_cam_base @ G.make_pose(t=p))
                states.append(bag.cls("tradedctl/ObjectState")(
                    name=name, ori=bag.cls("tradedctl/ObjectOri")("tradedctl", "meshes", f"{name}.obj"),
                    pose=PS(header=header(bag.ts, t, cam.frame_id), pose=PoseS(position=P(*pos), orientation=Q(*q))),
                    velocity=Tw(header=header(bag.ts, t, cam.frame_id),
                                twist=bag.cls("geometry_msgs/Twist")(linear=V3(0.0, 0.0, 0.0),
                                                                    angular=V3(0.0, 0.0, 0.0)))))
            bag.write("/particle_tracker/objects_state", "tradedctl/ObjectsState",
                      bag.cls("tradedctl/ObjectsState")(active_object_id=0, objects_state=states), t)

        for k, (layout, ep) in enumerate(episodes()):
            if k:      # the gap: no hand, the new scene's objects already reported
                for t in np.arange(t_start - GAP + 0.3, t_start, 0.1):
                    objects(layout, float(t))
            for i, f in enumerate(ep.frames):
                t = t_start + f.t
                bag.write("/leap_motion/leap_device", "leap_motion/Human", _human(bag, f, t, seq), t)
                seq += 1
                if i % 18 == 0:
                    objects(layout, t)
            print(f"scene {k}: {layout.names}, {ep.target}/{ep.direction}, {len(ep.frames)} frames "
                  f"({ep.duration:.2f} s) from t = {t_start:.2f}, onset {ep.onset}, palm turn from "
                  f"{ep.meta['turn_onset_s']:.2f} s after onset of a {ep.meta['reach']:.2f} s reach")
            t_start += ep.duration + GAP
    print(f"bag in {HERE}")


if __name__ == "__main__":
    main()
