"""The one camera model: Baxter's head RGB-D camera.

A Kinect-like depth camera (640x480, fx = fy = 525 px) mounted on Baxter's
head display, at the head camera position of the description
(base (0.188, 0, 0.750)), tilted down to look at the table (the real head
camera looks only 10 deg down and would miss the table). The optical frame
(z forward, x right, y down) is published as ``head_camera``.

Depth is in metres, NaN where there is no return or out of
``[near, far]``. The noise model is the Kinect axial noise of Nguyen et al.
(2012), sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2, the depth-dependent
Gaussian that DBOT's observation model also assumes.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.geometry import look_at

HEAD_CAMERA_FRAME = "head_camera"
#: Eye position and look-at target in the base frame.
HEAD_CAMERA_EYE = (0.1884, 0.0, 0.7497)
HEAD_CAMERA_TARGET = (0.65, -0.30, -0.15)


def camera_pose(pitch_deg: float, distance: float, target=HEAD_CAMERA_TARGET, azimuth_deg=None) -> np.ndarray:
    """``T_base_camera`` of an optical frame looking at ``target`` (base frame) from ``distance`` m,
    pitched ``pitch_deg`` below the horizontal. ``azimuth_deg``: the direction from the target to the
    eye about base z (default: that of the head camera, so pitch 58.5 deg at 1.06 m is the head
    camera's pose). Used for other camera poses (training data, benchmarks); the camera model and its
    intrinsics stay one."""
    tgt = np.asarray(target, dtype=float)
    if azimuth_deg is None:
        d = np.asarray(HEAD_CAMERA_EYE) - np.asarray(HEAD_CAMERA_TARGET)
        az = np.arctan2(d[1], d[0])
    else:
        az = np.radians(azimuth_deg)
    p = np.radians(pitch_deg)
    eye = tgt + distance * np.array([np.cos(p) * np.cos(az), np.cos(p) * np.sin(az), np.sin(p)])
    return look_at(eye, tgt)


def camera_pitch_deg(T_base_camera) -> float:
    """Pitch of the optical axis below the base's horizontal plane (degrees)."""
    z = np.asarray(T_base_camera, dtype=float)[:3, 2]
    return float(np.degrees(np.arcsin(np.clip(-z[2], -1.0, 1.0))))


@dataclass
class CameraModel:
    width: int = 640
    height: int = 480
    fx: float = 525.0
    fy: float = 525.0
    cx: float = 319.5
    cy: float = 239.5
    near: float = 0.4
    far: float = 4.0
    #: Pose of the optical frame in the base frame.
    T_base_camera: np.ndarray = field(
        default_factory=lambda: look_at(HEAD_CAMERA_EYE, HEAD_CAMERA_TARGET))
    frame_id: str = HEAD_CAMERA_FRAME

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def scaled(self, factor: int) -> "CameraModel":
        """The same camera at 1/factor resolution (DBOT's downsampling_factor)."""
        f = float(factor)
        return CameraModel(self.width // factor, self.height // factor, self.fx / f, self.fy / f,
                           (self.cx + 0.5) / f - 0.5, (self.cy + 0.5) / f - 0.5,
                           self.near, self.far, self.T_base_camera.copy(), self.frame_id)

    def with_pose(self, T_base_camera) -> "CameraModel":
        """The same camera (intrinsics) at another pose in the base frame."""
        return CameraModel(self.width, self.height, self.fx, self.fy, self.cx, self.cy, self.near, self.far,
                           np.asarray(T_base_camera, dtype=float).copy(), self.frame_id)

    def project(self, points_cam) -> np.ndarray:
        """Pixel coordinates (N, 2) = (u, v) of points (N, 3) in the optical frame."""
        P = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        return np.column_stack([self.fx * P[:, 0] / P[:, 2] + self.cx,
                                self.fy * P[:, 1] / P[:, 2] + self.cy])

    def rays(self) -> np.ndarray:
        """(H, W, 3) ray directions with z = 1 through each pixel centre."""
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy,
                         np.ones_like(u, dtype=float)], axis=-1)

    def backproject(self, depth, mask=None) -> np.ndarray:
        """Points (N, 3) in the optical frame from a depth image (NaN skipped)."""
        d = np.asarray(depth, dtype=float)
        ok = np.isfinite(d) & (d > 0)
        if mask is not None:
            ok &= np.asarray(mask, dtype=bool)
        v, u = np.nonzero(ok)
        z = d[v, u]
        return np.column_stack([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z])

    @staticmethod
    def noise_sigma(z):
        """Kinect axial noise sigma (m) at depth z (m)."""
        z = np.asarray(z, dtype=float)
        return 0.0012 + 0.0019 * (z - 0.4) ** 2

    def add_noise(self, depth, rng: np.random.Generator) -> np.ndarray:
        """Depth image with depth-dependent Gaussian noise (NaN stays NaN)."""
        d = np.asarray(depth, dtype=np.float32)
        return (d + rng.standard_normal(d.shape) * self.noise_sigma(d)).astype(np.float32)
