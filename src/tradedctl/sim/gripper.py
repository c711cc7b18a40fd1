"""Baxter's electric grippers in pybullet: finger commands and the grasp.

Closing a gripper drives its fingers shut (position control with the URDF's
20 N effort). While it is commanded closed, an object touched by both fingers
is grasped: a fixed constraint between the gripper base link and the object
is added (friction alone is unreliable in pybullet) and the fingers hold where
they touched, so the object follows the hand. Opening removes the constraint.
A command takes ``GRIPPER_TIME`` s of sim time (``busy``).
"""
from __future__ import annotations

import pybullet as p

from tradedctl.geometry import invert, pose_from_pq, pq_from_pose
from tradedctl.scene import baxter

#: Opening of the l finger joint (r = minus it) when open / closed.
FINGER_OPEN = 0.020833
FINGER_CLOSED = 0.0
GRIPPER_FORCE = 20.0
GRIPPER_TIME = 0.6


class Grippers:
    """Both arms' grippers of one world (``world``: its robot, links, bodies, ``_hold``)."""

    def __init__(self, world):
        self.w = world
        self._p = world._p
        self.finger_joints = {a: baxter.GRIPPER_JOINTS[a] for a in baxter.ARMS}
        self.grasps = {}                                     # arm -> (object name, constraint id)
        self.cmd = {a: (False, 0.0) for a in baxter.ARMS}    # arm -> (closed, busy until)

    def _touching(self, arm):
        """Name of the object touched by both fingers of ``arm`` (or None)."""
        w, pre = self.w, "r" if arm == "right" else "l"
        left = {w.link_index[f"{pre}_gripper_l_finger"], w.link_index[f"{pre}_gripper_l_finger_tip"]}
        right = {w.link_index[f"{pre}_gripper_r_finger"], w.link_index[f"{pre}_gripper_r_finger_tip"]}
        for n, b in w.bodies.items():
            links = {c[3] for c in p.getContactPoints(w.robot, b, **self._p)}
            if links & left and links & right:
                return n
        return None

    def start(self, arm: str, closed: bool):
        if arm not in baxter.ARMS:
            raise ValueError(f"unknown arm {arm!r}; known: {baxter.ARMS}")
        l, r = self.finger_joints[arm]
        target = FINGER_CLOSED if closed else FINGER_OPEN
        if not closed:
            self.release(arm)
        self.w._hold({l: target, r: -target})
        self.cmd[arm] = (bool(closed), self.w.time + GRIPPER_TIME)

    def busy(self, arm: str) -> bool:
        return self.w.time < self.cmd.get(arm, (False, 0.0))[1]

    def held(self, arm: str = "right"):
        g = self.grasps.get(arm)
        return g[0] if g else None

    def state(self, arm: str) -> dict:
        """What a Baxter gripper reports (``EndEffectorState``'s content): ``closed`` (the
        last command), ``moving`` (the command still settling), ``held`` (the object
        grasped, or None) and ``position`` (percent of the travel, 100 = open)."""
        closed, until = self.cmd[arm]
        l, _ = self.finger_joints[arm]
        q = self.w.joint_positions()[l]
        return {"closed": closed, "moving": self.w.time < until, "held": self.held(arm),
                "position": max(0.0, min(100.0, 100.0 * q / FINGER_OPEN))}

    def holder(self, name: str):
        """The arm holding object ``name``, or None."""
        return next((a for a, g in self.grasps.items() if g and g[0] == name), None)

    def step(self):
        """Before a physics step: a closed gripper grasps what both fingers touch."""
        for arm, (closed, _) in self.cmd.items():
            if closed:
                self._try_grasp(arm)

    def _try_grasp(self, arm):
        w = self.w
        if arm in self.grasps:
            return
        n = self._touching(arm)
        if n is None:
            return
        link = w.link_index[f"{arm}_gripper_base_link"]
        ls = p.getLinkState(w.robot, link, computeForwardKinematics=True, **self._p)
        T_w_link = pose_from_pq(ls[0], ls[1])   # constraint frames are relative to the link's inertial frame
        pos, quat = p.getBasePositionAndOrientation(w.bodies[n], **self._p)
        T_link_obj = invert(T_w_link) @ pose_from_pq(pos, quat)
        pp, qq = pq_from_pose(T_link_obj)
        p.changeDynamics(w.bodies[n], -1, activationState=p.ACTIVATION_STATE_WAKE_UP, **self._p)
        p.changeDynamics(w.bodies[n], -1, activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING, **self._p)
        c = p.createConstraint(w.robot, link, w.bodies[n], -1, p.JOINT_FIXED, [0, 0, 0],
                               list(pp), [0, 0, 0], list(qq), [0, 0, 0, 1], **self._p)
        p.changeConstraint(c, maxForce=200, **self._p)
        self.grasps[arm] = (n, c)
        # the fingers stay where they touched: no fight between the motors and the constraint
        q = w.joint_positions()
        w._hold({j: q[j] for j in self.finger_joints[arm]})

    def release(self, arm):
        g = self.grasps.pop(arm, None)
        if g:
            p.removeConstraint(g[1], **self._p)
            if g[0] in self.w.bodies:
                p.changeDynamics(self.w.bodies[g[0]], -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                                 **self._p)

    def release_all(self):
        for arm in list(self.grasps):
            self.release(arm)
