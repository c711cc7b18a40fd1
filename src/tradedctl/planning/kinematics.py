"""Forward kinematics and Jacobians of one Baxter arm, read from THE URDF.

Every joint origin, axis and limit comes from ``scene.baxter.joints()`` — the
very file the sim loads into pybullet — so there is one source of truth
(``test/test_planning_kinematics.py`` checks this FK against pybullet's).

Why our own numpy FK and not pybullet or Pinocchio: the optimiser needs the
poses and Jacobians of ~20 collision bodies at ~60 configurations per
iteration. A batched numpy chain computes all of them in one pass (a few
hundred microseconds), whereas pybullet needs a ``resetJointState`` plus a
``getLinkState`` / ``calculateJacobian`` round trip per body and
configuration, and Pinocchio (PyPI ``pin``) would be another heavy
dependency for a 7-joint serial chain.

Model: each movable joint *i* has a constant transform ``A_i`` from its
parent frame (the URDF origin, including all fixed joints in between) and
rotates/translates about its axis. A link's pose is the frame of the last
movable joint on its path times a constant offset. Prismatic finger joints
are held at a given opening (they are not planned).
"""
from __future__ import annotations

import numpy as np

from tradedctl.geometry import make_pose, rpy_matrix
from tradedctl.scene import baxter


def _origin(j) -> np.ndarray:
    return make_pose(rpy_matrix(*j.rpy), j.xyz)


def _axis_rotation(axis, q) -> np.ndarray:
    """Batched (N, 4, 4) rotation about a unit ``axis`` by angles q (N,)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    q = np.asarray(q, dtype=float)
    c, s = np.cos(q), np.sin(q)
    C = 1 - c
    x, y, z = a
    R = np.empty(q.shape + (4, 4))
    R[..., 0, 0] = c + x * x * C
    R[..., 0, 1] = x * y * C - z * s
    R[..., 0, 2] = x * z * C + y * s
    R[..., 1, 0] = y * x * C + z * s
    R[..., 1, 1] = c + y * y * C
    R[..., 1, 2] = y * z * C - x * s
    R[..., 2, 0] = z * x * C - y * s
    R[..., 2, 1] = z * y * C + x * s
    R[..., 2, 2] = c + z * z * C
    R[..., :3, 3] = 0.0
    R[..., 3, :3] = 0.0
    R[..., 3, 3] = 1.0
    return R


class ArmKinematics:
    """Batched FK / Jacobians of one arm (default the right) in the base frame.

    ``gripper_opening``: per-finger displacement (m, 0 = closed, 0.020833 =
    fully open) used for the finger links.
    """

    def __init__(self, arm: str = "right", gripper_opening: float = 0.020833):
        self.arm = arm
        self.joint_names = baxter.arm_joint_names(arm)
        self.lower, self.upper, self.velocity = baxter.joint_limits(arm)
        self.tcp_link = baxter.TCP_LINK[arm]
        self._js = baxter.joints()
        self._by_child = {j.child: j for j in self._js.values()}
        self.gripper_opening = float(gripper_opening)
        self._finger_joints = set(baxter.GRIPPER_JOINTS[arm])
        # A_i: frame of movable joint i-1 (or base) -> pre-rotation frame of joint i
        self._A = []
        self._axes = []
        prev = "base"
        for name in self.joint_names:
            j = self._js[name]
            self._A.append(self._fixed_chain(prev, j.parent) @ _origin(j))
            self._axes.append(np.array(j.axis, dtype=float))
            prev = j.child
        self._A = np.array(self._A)
        self._z_axis = [bool(np.allclose(a / np.linalg.norm(a), (0, 0, 1))) for a in self._axes]
        self._joint_child = [self._js[n].child for n in self.joint_names]
        self._offsets = {}

    # --- tree walking -------------------------------------------------
    def _path(self, link: str):
        """Joints from ``base`` down to ``link`` (root first)."""
        path = []
        cur = link
        while cur != "base":
            if cur not in self._by_child:
                raise ValueError(f"link {link!r} is not below 'base' in the URDF")
            j = self._by_child[cur]
            path.append(j)
            cur = j.parent
        return path[::-1]

    def _fixed_chain(self, ancestor: str, link: str) -> np.ndarray:
        """Constant transform ancestor -> link over non-arm joints."""
        T = np.eye(4)
        if ancestor == link:
            return T
        path = self._path(link)
        names = [j.parent for j in path]
        if ancestor != "base":
            if ancestor not in names:
                raise ValueError(f"{ancestor!r} is not an ancestor of {link!r}")
            path = path[names.index(ancestor):]
        for j in path:
            T = T @ self._joint_transform_fixed(j)
        return T

    def _joint_transform_fixed(self, j) -> np.ndarray:
        T = _origin(j)
        if j.type == "prismatic":
            lo, hi = sorted((j.lower, j.upper))
            d = self.gripper_opening if hi > 0 else -self.gripper_opening
            d = float(np.clip(d, lo, hi))
            T = T @ make_pose(t=d * np.asarray(j.axis, dtype=float))
        elif j.type in ("revolute", "continuous") and j.name not in self.joint_names:
            pass  # other arm / head joints at 0 (not used for the planning arm)
        return T

    def link_offset(self, link: str):
        """(index of the last arm joint on the path or -1 for base, constant offset)."""
        if link in self._offsets:
            return self._offsets[link]
        path = self._path(link)
        idx, start = -1, "base"
        for j in path:
            if j.name in self.joint_names:
                idx, start = self.joint_names.index(j.name), j.child
        off = self._fixed_chain(start, link)
        self._offsets[link] = (idx, off)
        return idx, off

    # --- kinematics ---------------------------------------------------
    def joint_frames(self, q) -> np.ndarray:
        """(N, 7, 4, 4) frames of the 7 joints' child links (after rotation)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        N = q.shape[0]
        F = np.empty((N, 7, 4, 4))
        T = np.broadcast_to(np.eye(4), (N, 4, 4))
        for i in range(7):
            M = T @ self._A[i]
            if self._z_axis[i]:  # rotation about local z: mix the first two columns
                c, s = np.cos(q[:, i])[:, None], np.sin(q[:, i])[:, None]
                T = M.copy()
                T[:, :, 0] = c * M[:, :, 0] + s * M[:, :, 1]
                T[:, :, 1] = -s * M[:, :, 0] + c * M[:, :, 1]
            else:
                T = M @ _axis_rotation(self._axes[i], q[:, i])
            F[:, i] = T
        return F

    def link_poses(self, q, links, frames=None) -> np.ndarray:
        """(N, L, 4, 4) base-frame poses of ``links``."""
        F = self.joint_frames(q) if frames is None else frames
        out = np.empty((F.shape[0], len(links), 4, 4))
        for k, link in enumerate(links):
            idx, off = self.link_offset(link)
            out[:, k] = (F[:, idx] if idx >= 0 else np.eye(4)) @ off
        return out

    def fk(self, q, link=None) -> np.ndarray:
        """Pose (4, 4) of ``link`` (default the TCP) for one q, or (N, 4, 4) for a batch."""
        q = np.asarray(q, dtype=float)
        T = self.link_poses(np.atleast_2d(q), [link or self.tcp_link])[:, 0]
        return T[0] if q.ndim == 1 else T

    def axes_origins(self, frames):
        """Joint axes (N, 7, 3) and origins (N, 7, 3) in the base frame."""
        z = np.einsum("nkij,kj->nki", frames[..., :3, :3], np.array(self._axes))
        return z, frames[..., :3, 3]

    def point_jacobian(self, frames, joint_index, points) -> np.ndarray:
        """(N, 3, 7) Jacobian of base-frame ``points`` (N, 3) rigidly attached
        after arm joint ``joint_index`` (array (N,) or int); columns of later
        joints are zero."""
        z, o = self.axes_origins(frames)
        J = np.cross(z, points[:, None, :] - o).transpose(0, 2, 1)
        jidx = np.broadcast_to(np.asarray(joint_index), (points.shape[0],))
        mask = np.arange(7)[None, :] <= jidx[:, None]
        return J * mask[:, None, :]

    def tcp_jacobian(self, q):
        """(T (N,4,4), J (N,6,7)): TCP pose and geometric Jacobian [v; w]."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        F = self.joint_frames(q)
        T = self.link_poses(q, [self.tcp_link], F)[:, 0]
        z, _ = self.axes_origins(F)
        idx, _ = self.link_offset(self.tcp_link)
        Jp = self.point_jacobian(F, idx, T[:, :3, 3])
        Jw = z.transpose(0, 2, 1) * (np.arange(7) <= idx)[None, None, :]
        return T, np.concatenate([Jp, Jw], axis=1)

    def clip(self, q) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)


def orientation_error(R_goal, R) -> np.ndarray:
    """Rotation vector (base frame) taking R to R_goal (small-angle exact log)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(np.asarray(R_goal)[:3, :3] @ np.asarray(R)[:3, :3].T).as_rotvec()


def pose_error(T_goal, T, axis_only: bool = False) -> np.ndarray:
    """6-vector [position error; orientation error] of T relative to T_goal."""
    e = np.empty(6)
    e[:3] = T_goal[:3, 3] - T[:3, 3]
    e[3:] = orientation_error(T_goal, T)
    return e


def _rotvec_batch(R):
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3) (vectorised log map)."""
    R = np.asarray(R, dtype=float)
    tr = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    ang = np.arccos(tr)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    s = np.sin(ang)
    small = s < 1e-6
    scale = np.where(small, 0.5, ang / (2.0 * np.where(small, 1.0, s)))
    out = w * scale[..., None]
    near_pi = small & (ang > 1.0)
    if np.any(near_pi):  # rare: angle ~ pi, use scipy for those
        from scipy.spatial.transform import Rotation
        out[near_pi] = Rotation.from_matrix(R[near_pi]).as_rotvec()
    return out


def pose_errors(T_goal, T) -> np.ndarray:
    """(M, 6) errors [p_goal - p; rotvec(R_goal R^T)] for stacks of poses."""
    e = np.empty(T.shape[:-2] + (6,))
    e[..., :3] = T_goal[..., :3, 3] - T[..., :3, 3]
    e[..., 3:] = _rotvec_batch(T_goal[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2))
    return e


def solve_ik_batch(kin: ArmKinematics, T_goal, q_seed, iters: int = 60, tol_pos: float = 5e-4,
                   tol_rot: float = 5e-3, damping: float = 1e-4, q_rest=None,
                   rest_weight: float = 0.0):
    """Damped least-squares IK for M goals at once (M, 4, 4) from seeds (M, 7).

    Our own because it runs on the same numpy FK (one model) batched over
    all grasp candidates and seeds in one pass, a few ms for ~100 problems,
    which per-call pybullet IK would not give. Stays within the joint limits
    (clipping). Returns (q (M, 7), ok (M,), errors (M, 6)).
    """
    T_goal = np.asarray(T_goal, dtype=float).reshape(-1, 4, 4)
    q = kin.clip(np.array(np.broadcast_to(q_seed, (T_goal.shape[0], 7)), dtype=float))
    M = q.shape[0]
    I6 = np.eye(6)
    qr = None if q_rest is None else np.asarray(q_rest, dtype=float)
    act = np.arange(M)
    for _ in range(iters):
        T, J = kin.tcp_jacobian(q[act])
        e = pose_errors(T_goal[act], T)
        conv = (np.linalg.norm(e[:, :3], axis=1) < tol_pos) & (np.linalg.norm(e[:, 3:], axis=1) < tol_rot)
        keep = ~conv
        if not keep.any():
            break
        act, J, e = act[keep], J[keep], e[keep]
        JJt = J @ J.transpose(0, 2, 1) + damping * I6
        y = np.linalg.solve(JJt, e[..., None])[..., 0]
        dq = np.einsum("mji,mj->mi", J, y)
        if qr is not None and rest_weight > 0:
            Jpinv = J.transpose(0, 2, 1) @ np.linalg.inv(JJt)
            Nsp = np.eye(7) - Jpinv @ J
            dq += rest_weight * np.einsum("mij,mj->mi", Nsp, qr - q[act])
        n = np.linalg.norm(dq, axis=1, keepdims=True)
        dq = np.where(n > 0.4, dq * 0.4 / np.maximum(n, 1e-12), dq)
        q[act] = kin.clip(q[act] + dq)
    T = kin.fk(q)
    e = pose_errors(T_goal, T.reshape(-1, 4, 4))
    ok = (np.linalg.norm(e[:, :3], axis=1) < 2 * tol_pos) & (np.linalg.norm(e[:, 3:], axis=1) < 2 * tol_rot)
    return q, ok, e


def solve_ik(kin: ArmKinematics, T_goal, q_seed, **kw):
    """Single-goal IK: (q (7,), ok)."""
    q, ok, _ = solve_ik_batch(kin, np.asarray(T_goal)[None], np.asarray(q_seed)[None], **kw)
    return q[0], bool(ok[0])
