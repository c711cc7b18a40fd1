"""Writes test/bags/initializer_frame.bag: one rendered RGB-D frame of the
sim (seeded scene, Kinect noise) with its camera_info and the ground truth.

Topics: /camera/rgb/image_raw (rgb8), /camera/depth/image (32FC1 m, NaN =
no return), /camera/depth/camera_info, and /initializer_test/ground_truth
(tradedctl/ObjectsState, poses T_camera_object in head_camera with the
frame's stamp). Run: python test/bags/make_initializer_bag.py (committed
output; re-run to remake)."""
from pathlib import Path

import numpy as np

from tradedctl.bagio import BagWriter, header
from tradedctl.geometry import invert, pq_from_pose
from tradedctl.scene.catalogue import spec

NAMES = ["cube", "lego_toy", "teapot", "cup", "jug", "bowl"]
SEED = 4


def main(path=Path(__file__).with_name("initializer_frame.bag"), names=NAMES, seed=SEED, appearance=None,
         T_base_camera=None, tf=False):
    """``appearance``: ``World.set_appearance`` keyword arguments; ``T_base_camera``: another camera
    pose; ``tf``: also write it as /tf_static (``base`` -> ``head_camera``)."""
    from tradedctl.scene.camera import CameraModel
    from tradedctl.sim.world import World
    w = World(seed=seed, noise=True,
              camera=CameraModel().with_pose(T_base_camera) if T_base_camera is not None else None)
    poses = w.set_scene(names, seed=seed)
    if appearance:
        w.set_appearance(**appearance)
    f = w.render()
    cam = f.camera
    T_cam_base = invert(cam.T_base_camera)
    t = 1.0
    extra = {"tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms"} if tf else None
    with BagWriter(path, extra_types=extra) as bag:
        ts = bag.ts
        if tf:
            TFM, TS_, Tr = bag.cls("tf2_msgs/TFMessage"), bag.cls("geometry_msgs/TransformStamped"), \
                bag.cls("geometry_msgs/Transform")
            V, Qt = bag.cls("geometry_msgs/Vector3"), bag.cls("geometry_msgs/Quaternion")
            p_, q_ = pq_from_pose(cam.T_base_camera)
            bag.write("/tf_static", "tf2_msgs/TFMessage",
                      TFM(transforms=[TS_(header=header(ts, t, "base"), child_frame_id=cam.frame_id,
                                          transform=Tr(translation=V(*p_), rotation=Qt(*q_)))]), t,
                      latching=True)
        Image, Info = bag.cls("sensor_msgs/Image"), bag.cls("sensor_msgs/CameraInfo")
        RoI = bag.cls("sensor_msgs/RegionOfInterest")
        rgb = np.ascontiguousarray(f.rgb, dtype=np.uint8)
        bag.write("/camera/rgb/image_raw", "sensor_msgs/Image",
                  Image(header=header(ts, t, cam.frame_id), height=cam.height, width=cam.width,
                        encoding="rgb8", is_bigendian=0, step=cam.width * 3,
                        data=np.frombuffer(rgb.tobytes(), np.uint8)), t)
        d = np.ascontiguousarray(f.depth, dtype="<f4")
        bag.write("/camera/depth/image", "sensor_msgs/Image",
                  Image(header=header(ts, t, cam.frame_id), height=cam.height, width=cam.width,
                        encoding="32FC1", is_bigendian=0, step=cam.width * 4,
                        data=np.frombuffer(d.tobytes(), np.uint8)), t)
        K = cam.K
        P = np.c_[K, np.zeros(3)]
        bag.write("/camera/depth/camera_info", "sensor_msgs/CameraInfo",
                  Info(header=header(ts, t, cam.frame_id), height=cam.height, width=cam.width,
                       distortion_model="plumb_bob", D=np.zeros(5), K=K.ravel(), R=np.eye(3).ravel(),
                       P=P.ravel(), binning_x=0, binning_y=0,
                       roi=RoI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)), t)
        OS, OSS, Ori = bag.cls("tradedctl/ObjectState"), bag.cls("tradedctl/ObjectsState"), bag.cls("tradedctl/ObjectOri")
        PS, Pose = bag.cls("geometry_msgs/PoseStamped"), bag.cls("geometry_msgs/Pose")
        Pt, Q = bag.cls("geometry_msgs/Point"), bag.cls("geometry_msgs/Quaternion")
        TS, Tw, V3 = bag.cls("geometry_msgs/TwistStamped"), bag.cls("geometry_msgs/Twist"), bag.cls("geometry_msgs/Vector3")
        states = []
        for n in names:
            pos, q = pq_from_pose(T_cam_base @ poses[n])
            hdr = header(ts, t, cam.frame_id)
            states.append(OS(name=n, ori=Ori(package="tradedctl", directory="meshes", name=f"{n}.obj"),
                             pose=PS(header=hdr, pose=Pose(position=Pt(*pos), orientation=Q(*q))),
                             velocity=TS(header=hdr, twist=Tw(linear=V3(0, 0, 0), angular=V3(0, 0, 0)))))
        bag.write("/initializer_test/ground_truth", "tradedctl/ObjectsState",
                  OSS(active_object_id=0, objects_state=states), t)
    visible = {n: int(np.count_nonzero(f.seg == spec(n).class_id)) for n in names}
    print("visible pixels", visible)
    return path


if __name__ == "__main__":
    print(main())
