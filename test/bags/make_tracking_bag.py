"""Writes test/bags/tracking_static.bag for the tracker rostests.

A seeded sim scene (cup, cube, bowl; World seed 3, scene seed 3), 1.5 s of
depth at 30 Hz with Kinect noise on, kept small: the depth is stored already
downsampled by 4 (160x120, the pixel each 4x4 block keeps, as the trackers
downsample) as **16UC1 millimetres** (0 = no return), with a camera_info
whose intrinsics describe exactly those pixels. The trackers replay it with
``downsampling_factor: 1``. Ground truth and the initial poses the test asks
for (ground truth moved 2 cm in the table plane and turned 20 deg, seeded)
ride along, in the depth image frame:

* ``/camera/depth/image`` (sensor_msgs/Image 16UC1), ``/camera/depth/camera_info``
* ``/ground_truth/objects_state`` (tradedctl/ObjectsState, once per frame)
* ``/test/initial_objects_state`` (tradedctl/ObjectsState, once at the start)

Run: python test/bags/make_tracking_bag.py  (committed output; re-run to remake).
"""
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("TRADEDCTL_RENDERER", "tiny")

from tradedctl.bagio import BagWriter, header  # noqa: E402
from tradedctl.experiments.tracking import perturb  # noqa: E402
from tradedctl.geometry import pq_from_pose  # noqa: E402
from tradedctl.perception.render import downsample_depth  # noqa: E402
from tradedctl.perception.tracking import SimFrames  # noqa: E402
from tradedctl.sim.world import World  # noqa: E402

OBJECTS = ["cup", "cube", "bowl"]
FACTOR = 4
RATE = 30.0
SECONDS = 1.5
T0 = 1.0


def main(path=Path(__file__).with_name("tracking_static.bag")):
    w = World(seed=3, noise=True)
    w.set_scene(OBJECTS, seed=3)
    src = SimFrames(w, rate=RATE, static=True, seed=3)
    gt = src.ground_truth()
    cam = w.camera
    frame = cam.frame_id
    rng = np.random.default_rng(3)
    init = {n: perturb(gt[n], rng, cam.T_base_camera) for n in OBJECTS}
    with BagWriter(path) as bag:
        ts = bag.ts
        C = lambda t: bag.cls(t)  # noqa: E731

        def objects_state(poses, t):
            out = []
            for n in OBJECTS:
                p, q = pq_from_pose(poses[n])
                pose = C("geometry_msgs/PoseStamped")(
                    header=header(ts, t, frame), pose=C("geometry_msgs/Pose")(
                        position=C("geometry_msgs/Point")(*map(float, p)),
                        orientation=C("geometry_msgs/Quaternion")(*map(float, q))))
                zero = C("geometry_msgs/Vector3")(0.0, 0.0, 0.0)
                vel = C("geometry_msgs/TwistStamped")(header=header(ts, t, frame),
                                                     twist=C("geometry_msgs/Twist")(linear=zero, angular=zero))
                out.append(C("tradedctl/ObjectState")(name=n, ori=C("tradedctl/ObjectOri")("tradedctl", "meshes", f"{n}.obj"),
                                                      pose=pose, velocity=vel))
            return C("tradedctl/ObjectsState")(active_object_id=0, objects_state=out)

        bag.write("/test/initial_objects_state", "tradedctl/ObjectsState", objects_state(init, T0), T0, latching=True)
        W, H = cam.width // FACTOR, cam.height // FACTOR
        o = FACTOR // 2
        fx, fy = cam.fx / FACTOR, cam.fy / FACTOR
        cx, cy = (cam.cx - o) / FACTOR, (cam.cy - o) / FACTOR
        for k, t, depth in src.frames(int(SECONDS * RATE)):
            tt = T0 + t
            d = downsample_depth(depth, FACTOR)
            mm = np.where(np.isfinite(d), np.round(d * 1000.0), 0).astype("<u2")
            img = C("sensor_msgs/Image")(header=header(ts, tt, frame, k), height=H, width=W, encoding="16UC1",
                                         is_bigendian=0, step=W * 2, data=np.frombuffer(mm.tobytes(), np.uint8))
            roi = C("sensor_msgs/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
            info = C("sensor_msgs/CameraInfo")(
                header=header(ts, tt, frame, k), height=H, width=W, distortion_model="plumb_bob",
                D=np.zeros(5), K=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1.0]),
                R=np.eye(3).reshape(-1), P=np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1.0, 0]),
                binning_x=0, binning_y=0, roi=roi)
            bag.write("/camera/depth/camera_info", "sensor_msgs/CameraInfo", info, tt)
            bag.write("/camera/depth/image", "sensor_msgs/Image", img, tt)
            bag.write("/ground_truth/objects_state", "tradedctl/ObjectsState", objects_state(gt, tt), tt)
    w.close()
    return path


if __name__ == "__main__":
    p = main()
    print(p, f"{p.stat().st_size / 1e6:.2f} MB")
