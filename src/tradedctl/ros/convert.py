"""Conversions between ROS messages and the library's types (tradedctl.geometry
convention: 4x4 poses, quaternions x, y, z, w)."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped, Twist, TwistStamped, Point, Quaternion, Vector3
from sensor_msgs.msg import CameraInfo, Image

from tradedctl import geometry as G
from tradedctl.scene.camera import CameraModel


def pose_to_msg(T) -> Pose:
    p, q = G.pq_from_pose(T)
    return Pose(position=Point(*p), orientation=Quaternion(*q))


def msg_to_pose(msg: Pose, check_unit: bool = True) -> np.ndarray:
    """4x4 from a geometry_msgs/Pose; ValueError on NaN or a non-unit quaternion."""
    p = np.array([msg.position.x, msg.position.y, msg.position.z], dtype=float)
    q = np.array([msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w])
    if not np.all(np.isfinite(p)):
        raise ValueError(f"pose position has NaN/inf: {p}")
    if check_unit and not G.quat_is_unit(q, tol=1e-2):
        raise ValueError(f"pose orientation is not a unit quaternion: {q}")
    return G.pose_from_pq(p, q)


def pose_stamped(T, frame_id: str, stamp) -> PoseStamped:
    m = PoseStamped(pose=pose_to_msg(T))
    m.header.frame_id, m.header.stamp = frame_id, stamp
    return m


def twist_stamped(linear, angular, frame_id: str, stamp) -> TwistStamped:
    m = TwistStamped(twist=Twist(linear=Vector3(*map(float, linear)),
                                 angular=Vector3(*map(float, angular))))
    m.header.frame_id, m.header.stamp = frame_id, stamp
    return m


def camera_info_msg(cam: CameraModel, stamp=None) -> CameraInfo:
    m = CameraInfo()
    m.header.frame_id = cam.frame_id
    if stamp is not None:
        m.header.stamp = stamp
    m.width, m.height = cam.width, cam.height
    m.distortion_model = "plumb_bob"
    m.D = [0.0] * 5
    m.K = [cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0]
    m.R = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    m.P = [cam.fx, 0.0, cam.cx, 0.0, 0.0, cam.fy, cam.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return m


def camera_from_info(msg: CameraInfo, T_base_camera=None) -> CameraModel:
    """CameraModel from a CameraInfo (intrinsics from K).

    ValueError unless the size is positive, fx and fy are finite and
    positive, and the principal point is finite and inside the image (NaN
    fails every comparison, so each test is written to pass only on good
    values)."""
    if not (msg.width > 0 and msg.height > 0):
        raise ValueError(f"camera_info has no valid intrinsics: size {msg.width}x{msg.height}")
    fx, fy, cx, cy = (float(msg.K[i]) for i in (0, 4, 2, 5))
    if not (np.isfinite([fx, fy, cx, cy]).all() and fx > 0 and fy > 0
            and 0 <= cx <= msg.width and 0 <= cy <= msg.height):
        raise ValueError(f"camera_info has no valid intrinsics: fx {fx}, fy {fy}, cx {cx}, cy {cy}")
    cam = CameraModel(width=msg.width, height=msg.height, fx=msg.K[0], fy=msg.K[4],
                      cx=msg.K[2], cy=msg.K[5])
    if T_base_camera is not None:
        cam.T_base_camera = np.asarray(T_base_camera, dtype=float)
    if msg.header.frame_id:
        cam.frame_id = msg.header.frame_id
    return cam


def depth_image_to_array(msg: Image) -> np.ndarray:
    """Depth image as float32 metres with NaN where there is no return.

    Accepts 32FC1 metres and 16UC1 millimetres (0 -> NaN); zeros are never
    depth (DBOT's drift bug, dbot_ros#3). ValueError on anything else.
    """
    if msg.height <= 0 or msg.width <= 0:
        raise ValueError("empty depth image")
    if msg.encoding == "32FC1":
        dt = np.dtype("<f4") if not msg.is_bigendian else np.dtype(">f4")
        need = msg.height * msg.width * 4
        if len(msg.data) < need or msg.step < msg.width * 4:
            raise ValueError("32FC1 depth image data too short")
        a = np.frombuffer(msg.data, dtype=np.uint8, count=msg.height * msg.step)
        a = a.reshape(msg.height, msg.step)[:, :msg.width * 4].copy().view(dt).astype(np.float32)
        a = a.reshape(msg.height, msg.width)
        a[~np.isfinite(a) | (a <= 0)] = np.nan
        return a
    if msg.encoding in ("16UC1", "mono16"):
        dt = np.dtype("<u2") if not msg.is_bigendian else np.dtype(">u2")
        if len(msg.data) < msg.height * msg.step or msg.step < msg.width * 2:
            raise ValueError("16UC1 depth image data too short")
        a = np.frombuffer(msg.data, dtype=np.uint8, count=msg.height * msg.step)
        a = a.reshape(msg.height, msg.step)[:, :msg.width * 2].copy().view(dt).reshape(msg.height, msg.width)
        out = a.astype(np.float32) / 1000.0
        out[a == 0] = np.nan
        return out
    raise ValueError(f"unsupported depth encoding {msg.encoding!r} (want 32FC1 or 16UC1)")


def _image(a: np.ndarray, encoding: str, frame_id: str, stamp) -> Image:
    """An Image of the contiguous (H, W[, C]) array ``a``, rows unpadded."""
    m = Image(height=a.shape[0], width=a.shape[1], encoding=encoding, is_bigendian=0,
              step=a.strides[0], data=a.tobytes())
    m.header.frame_id = frame_id
    if stamp is not None:
        m.header.stamp = stamp
    return m


def array_to_depth_image(depth, frame_id: str, stamp=None) -> Image:
    return _image(np.ascontiguousarray(depth, dtype="<f4"), "32FC1", frame_id, stamp)


def rgb_image_to_array(msg: Image) -> np.ndarray:
    """(H, W, 3) uint8 RGB from rgb8 / bgr8 / rgba8 / bgra8 images."""
    ch = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}.get(msg.encoding)
    if ch is None:
        raise ValueError(f"unsupported colour encoding {msg.encoding!r}")
    if len(msg.data) < msg.height * msg.step or msg.step < msg.width * ch:
        raise ValueError("colour image data too short")
    a = np.frombuffer(msg.data, dtype=np.uint8, count=msg.height * msg.step)
    a = a.reshape(msg.height, msg.step)[:, :msg.width * ch].reshape(msg.height, msg.width, ch)
    a = a[..., :3]
    if msg.encoding.startswith("bgr"):
        a = a[..., ::-1]
    return np.ascontiguousarray(a)


def array_to_rgb_image(rgb, frame_id: str, stamp=None) -> Image:
    return _image(np.ascontiguousarray(rgb[..., :3], dtype=np.uint8), "rgb8", frame_id, stamp)
