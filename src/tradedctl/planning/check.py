"""Independent collision check of a trajectory in pybullet.

Uses the sim's own ``World`` (the same URDF, pybullet's own collision
shapes of Baxter, the objects' sim collision shapes: box / sphere / hull /
V-HACD parts, the table): the arm is teleported through the trajectory
sampled densely (joint-space steps <= 1 cm, i.e. 0.01 rad), and at every
sample pybullet's closest-point query reports any contact (distance <= 0)
of the robot with the table or an object, and of the planning arm's
elbow-to-fingertip links with the torso, pedestal, head and other arm. The
only contacts allowed are the fingers on the grasp target once the TCP is
within the approach (pre-grasp distance + 1 cm of the grasp pose), and on
a held object. Nothing here shares code with the planner's fcl model.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from tradedctl.planning.grasps import PRE_GRASP_DISTANCE
from tradedctl.scene import baxter

SELF_CHECK_SUFFIXES = ("upper_elbow", "upper_elbow_visual", "lower_elbow", "upper_forearm",
                       "upper_forearm_visual", "lower_forearm", "wrist", "hand_link", "gripper_base_link")


def densify(positions, dq_max: float = 0.01) -> np.ndarray:
    """Linear resampling of a joint path so that consecutive samples are <= dq_max apart (L2)."""
    P = np.asarray(positions, dtype=float)
    out = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / dq_max)))
        s = np.arange(1, k + 1)[:, None] / k
        out.append(a + s * (b - a))
    return np.vstack(out)


class PybulletChecker:
    def __init__(self, world=None, arm: str = "right"):
        if world is None:
            from tradedctl.sim.world import World
            world = World(seed=0)
        self.w = world
        self.arm = arm
        self._p = dict(physicsClientId=world.cid)
        self.joint_ids = [world.joint_index[n] for n in baxter.arm_joint_names(arm)]
        li = world.link_index
        pre = "r" if arm == "right" else "l"
        other = "left" if arm == "right" else "right"
        self.fingers = {li[f"{pre}_gripper_{s}"] for s in ("l_finger", "r_finger", "l_finger_tip",
                                                           "r_finger_tip")}
        self.self_links = [li[f"{arm}_{s}"] for s in SELF_CHECK_SUFFIXES if f"{arm}_{s}" in li] + \
            sorted(self.fingers)
        others = [n for n in ("torso", "pedestal", "collision_head_link_1", "collision_head_link_2")
                  if n in li]
        others += [n for n in li if n.startswith(f"{other}_") or n.startswith(f"{'l' if pre == 'r' else 'r'}_gripper")]
        self.other_links = [li[n] for n in others
                            if p.getCollisionShapeData(world.robot, li[n], **self._p)]
        from tradedctl.planning.kinematics import ArmKinematics
        self.kin = ArmKinematics(arm)

    def set_scene(self, poses: dict) -> dict:
        """Place the objects (they settle in the sim); returns the settled ground truth."""
        return self.w.set_object_poses(poses)

    def check(self, positions, target: str | None = None, T_grasp=None, held: str | None = None,
              dq_max: float = 0.01):
        """(ok, n_samples, first contact description or '', min distance (m) to non-target things)."""
        Q = densify(positions, dq_max)
        w = self.w
        bodies = dict(w.bodies)
        bodies["table"] = w.table
        near_grasp = np.zeros(len(Q), dtype=bool)
        if T_grasp is not None and target is not None:
            tcp = self.kin.fk(Q)[:, :3, 3]
            near_grasp = np.linalg.norm(tcp - np.asarray(T_grasp)[:3, 3], axis=1) <= PRE_GRASP_DISTANCE + 0.01
        q_save = [p.getJointState(w.robot, j, **self._p)[0] for j in self.joint_ids]
        held_save = None
        if held is not None:
            from tradedctl.geometry import invert, pose_from_pq, pq_from_pose
            hb = w.bodies[held]
            held_save = p.getBasePositionAndOrientation(hb, **self._p)
            T_tcp = self.kin.fk(Q)
            T_tcp_obj = invert(T_tcp[0]) @ w.T_base_world @ pose_from_pq(*held_save)
            z0 = T_tcp[0, 2, 3]
        dmin = np.inf
        try:
            for k, q in enumerate(Q):
                for j, v in zip(self.joint_ids, q):
                    p.resetJointState(w.robot, j, float(v), **self._p)
                if held is not None:
                    pos, quat = pq_from_pose(w.T_world_base @ T_tcp[k] @ T_tcp_obj)
                    p.resetBasePositionAndOrientation(hb, list(pos), list(quat), **self._p)
                p.performCollisionDetection(**self._p)
                for name, b in bodies.items():
                    if name == held:
                        continue
                    cps = p.getClosestPoints(w.robot, b, 0.05, **self._p)
                    for c in cps:
                        d, link = c[8], c[3]
                        if name == target and link in self.fingers and near_grasp[k]:
                            continue
                        if name != target:
                            dmin = min(dmin, d)
                        if d <= 0.0:
                            return False, k, f"sample {k}: link {self._link_name(link)} touches {name} ({d * 1000:.1f} mm)", dmin
                    if held is not None and name != held:
                        lifting = T_tcp[k, 2, 3] < z0 + 0.02
                        for c in p.getClosestPoints(hb, b, 0.0, **self._p):
                            if not (name == "table" and lifting):
                                return False, k, f"sample {k}: held {held} touches {name}", dmin
                for a in self.self_links:
                    for b_ in self.other_links:
                        if p.getClosestPoints(w.robot, w.robot, 0.0, a, b_, **self._p):
                            return False, k, (f"sample {k}: self-collision {self._link_name(a)} / "
                                              f"{self._link_name(b_)}"), dmin
        finally:
            for j, v in zip(self.joint_ids, q_save):
                p.resetJointState(w.robot, j, v, **self._p)
            if held_save is not None:
                p.resetBasePositionAndOrientation(hb, *held_save, **self._p)
        return True, len(Q), "", float(dmin)

    def _link_name(self, idx):
        for n, i in self.w.link_index.items():
            if i == idx:
                return n
        return str(idx)
