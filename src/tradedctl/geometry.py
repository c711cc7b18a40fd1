"""The one geometry convention of tradedctl.

* A pose is a 4x4 homogeneous matrix ``T_a_b`` (numpy float64) that maps
  coordinates of frame ``b`` into frame ``a``: ``p_a = T_a_b @ p_b``.
  Compose as ``T_a_c = T_a_b @ T_b_c``.
* Where a pose travels as position + quaternion (ROS messages, pybullet,
  files), the quaternion is ``(x, y, z, w)`` — the order of ROS, pybullet and
  ``scipy.spatial.transform.Rotation.as_quat``.
* Units: metres, radians, seconds.
* Frames: ``world`` (floor, z up), ``base`` (Baxter's torso, z up, x forward,
  y to the robot's left), ``head_camera`` (optical: z forward, x right,
  y down).

Everything else (sim, perception, planning, tests) uses these functions
rather than rolling its own.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = [
    "make_pose", "pose_from_pq", "pq_from_pose", "invert", "transform_points",
    "quat_is_unit", "normalize_quat", "rotation_angle", "translation_distance",
    "rpy_matrix", "look_at", "rot_x", "rot_y", "rot_z", "quat_from_matrix",
    "matrix_from_quat",
]


def make_pose(R=None, t=None) -> np.ndarray:
    """4x4 pose from a 3x3 rotation (default identity) and a translation."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = np.asarray(R, dtype=float)
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def matrix_from_quat(q) -> np.ndarray:
    """3x3 rotation from a quaternion (x, y, z, w); it is normalised first.

    Closed form (the same matrix as scipy's ``Rotation.from_quat(q).as_matrix()``,
    tested): the sim converts every link pose of every frame, and a scipy
    ``Rotation`` costs ~10x more for one quaternion."""
    x, y, z, w = np.asarray(q, dtype=float).reshape(4).tolist()
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n >= 1e-12):
        raise ValueError(f"not a quaternion: {q}")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quat_from_matrix(R) -> np.ndarray:
    """Quaternion (x, y, z, w) with w >= 0 from a 3x3 rotation.

    Shepperd's method on the largest of the four squared components (closed
    form, for the speed reason of :func:`matrix_from_quat`; equal to scipy's
    ``Rotation.from_matrix`` for rotation matrices, tested)."""
    m = np.asarray(R, dtype=float)[:3, :3]
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    k = int(np.argmax([m[0, 0], m[1, 1], m[2, 2], tr]))
    if k == 3:
        q = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1.0 + tr])
    else:
        i, j, l = k, (k + 1) % 3, (k + 2) % 3
        q = np.empty(4)
        q[i] = 1.0 + 2.0 * m[i, i] - tr
        q[j] = m[j, i] + m[i, j]
        q[l] = m[l, i] + m[i, l]
        q[3] = m[l, j] - m[j, l]
    q = q / np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def pose_from_pq(position, quat) -> np.ndarray:
    """4x4 pose from a position (3,) and a quaternion (x, y, z, w)."""
    return make_pose(matrix_from_quat(quat), position)


def pq_from_pose(T):
    """(position (3,), quaternion (x, y, z, w)) from a 4x4 pose."""
    T = np.asarray(T, dtype=float)
    return T[:3, 3].copy(), quat_from_matrix(T[:3, :3])


def invert(T) -> np.ndarray:
    """Inverse of a rigid 4x4 pose."""
    T = np.asarray(T, dtype=float)
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def transform_points(T, points) -> np.ndarray:
    """Apply a 4x4 pose (or a stack (..., 4, 4)) to points (N, 3)."""
    T = np.asarray(T, dtype=float)
    P = np.asarray(points, dtype=float)
    return P @ np.swapaxes(T[..., :3, :3], -1, -2) + T[..., None, :3, 3]


def quat_is_unit(q, tol: float = 1e-3) -> bool:
    """True when q has 4 finite entries and unit norm within ``tol``."""
    q = np.asarray(q, dtype=float).reshape(-1)
    return q.size == 4 and bool(np.all(np.isfinite(q))) and abs(np.linalg.norm(q) - 1.0) < tol


def normalize_quat(q) -> np.ndarray:
    q = np.asarray(q, dtype=float).reshape(4)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"not a quaternion: {q}")
    return q / n


def rotation_angle(R1, R2) -> float:
    """Angle (rad) of the rotation that takes R1 to R2 (3x3 or 4x4 inputs)."""
    R = np.asarray(R1)[:3, :3].T @ np.asarray(R2)[:3, :3]
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def translation_distance(T1, T2) -> float:
    return float(np.linalg.norm(np.asarray(T1)[:3, 3] - np.asarray(T2)[:3, 3]))


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rpy_matrix(roll, pitch, yaw) -> np.ndarray:
    """URDF convention: R = Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose of an *optical* camera frame (z forward, x right, y down) at
    ``eye`` looking at ``target``; ``up`` is the world direction that appears
    up in the image."""
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: view direction parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_pose(np.column_stack([x, y, z]), eye)
