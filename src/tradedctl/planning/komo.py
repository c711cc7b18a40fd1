"""KOMO baseline (PyPI ``robotic`` 0.4.2, rai) on the same Baxter arm and scenes.

rai's URDF importer fails on Baxter's URDF (reference section 7), so the
right-arm chain is built here directly in a ``ry.Config`` from the planner's
own kinematic model (``ArmKinematics``: the URDF's joint origins and axes)
and collision bodies (``collision.robot_bodies``: the URDF's cylinders and
boxes), with the torso/pedestal hulls, the table box and each object's
convex hull. The problem follows the reference's KOMO-on-Baxter setup: one
phase x 30 slices, kOrder 2, collisions on (``accumulatedCollisions`` eq),
joint limits ineq, the pre-grasp pose at t = 0.7 and the grasp pose at t = 1
(``poseDiff`` eq), zero final velocity, acceleration cost 0.01, started
from the same IK solution our planner uses (``initWithPath`` of the joint
interpolation). As in the reference, the target is marked non-contact (the
fingers must enter it). Optional: only the benchmark imports this module.
"""
from __future__ import annotations

import time

import numpy as np

from tradedctl.geometry import quat_from_matrix
from tradedctl.planning.collision import object_hull, robot_bodies, robot_fixed_hulls
from tradedctl.planning.kinematics import ArmKinematics
from tradedctl.scene import workspace


def available() -> bool:
    try:
        import robotic  # noqa: F401
        return True
    except Exception:
        return False


def _pose7(T):
    q = quat_from_matrix(T[:3, :3])   # x y z w
    return [*T[:3, 3], q[3], q[0], q[1], q[2]]   # rai: position + quaternion (w, x, y, z)


class KomoBaxter:
    def __init__(self, kin: ArmKinematics | None = None):
        import robotic as ry
        self.ry = ry
        ry.params_add({"fcl/mesh": False}) if hasattr(ry, "params_add") else None
        self.kin = kin or ArmKinematics()
        self.base_C = self._build_robot()

    def _build_robot(self):
        ry = self.ry
        kin = self.kin
        C = ry.Config()
        C.addFrame("base")
        parent = "base"
        links = []
        for i, name in enumerate(kin.joint_names):
            o = C.addFrame(f"{name}_origin", parent)
            o.setRelativePose(_pose7(kin._A[i]))
            l = C.addFrame(f"{name}_link", f"{name}_origin")
            l.setJoint(ry.JT.hingeZ, [kin.lower[i], kin.upper[i]])
            links.append(f"{name}_link")
            parent = f"{name}_link"
        for k, b in enumerate(robot_bodies(kin.arm)):
            idx, off = kin.link_offset(b.link)
            f = C.addFrame(f"body{k}", links[idx] if idx >= 0 else "base")
            f.setRelativePose(_pose7(off @ b.offset))
            tag, size = b.shape
            # sphere-swept shapes: rai's own GJK gives penetration depths for them (its fcl
            # path reports 0 for penetrating boxes / meshes, so collisions would be invisible)
            if tag == "cylinder":
                f.setShape(ry.ST.ssCylinder, [size[0], size[1], 0.002])
            elif tag == "box":
                f.setShape(ry.ST.ssBox, [*size, 0.002])
            else:
                f.setShape(ry.ST.sphere, size)
            # the shoulder links touch the torso by design (our planner ignores that pair too);
            # -3: rai skips pairs within 3 frames up the tree, i.e. neighbouring links
            f.setContact(0 if b.link.endswith(("upper_shoulder", "lower_shoulder")) else -3)
        idx, off = kin.link_offset(kin.tcp_link)
        C.addFrame("tcp", links[idx]).setRelativePose(_pose7(off)).setShape(ry.ST.marker, [0.05])
        for n, v in robot_fixed_hulls().items():
            C.addFrame(f"fixed_{n}", "base").setConvexMesh(np.asarray(v, dtype=float)).setShape(
                ry.ST.ssCvx, [0.001]).setContact(1)
        table = C.addFrame("table", "base")
        table.setShape(ry.ST.ssBox, [*workspace.TABLE_SIZE, 0.002])
        table.setRelativePosition(list(workspace.TABLE_CENTER))
        table.setContact(1)
        return C

    def plan(self, q0, poses, target, T_pre, T_grasp, q_pre, q_grasp, slices: int = 30):
        """(success, path (slices, 7) or None, seconds incl. problem setup, message)."""
        ry = self.ry
        t0 = time.perf_counter()
        C = ry.Config()
        C.addConfigurationCopy(self.base_C)
        for n, T in poses.items():
            v, _ = object_hull(n)
            f = C.addFrame(f"obj_{n}", "base").setConvexMesh(np.asarray(v, dtype=float)).setShape(
                ry.ST.ssCvx, [0.001])
            f.setRelativePose(_pose7(np.asarray(T)))
            f.setContact(0 if n == target else 1)
        C.addFrame("pre", "base").setShape(ry.ST.marker, [0.05]).setRelativePose(_pose7(T_pre))
        C.addFrame("goal", "base").setShape(ry.ST.marker, [0.05]).setRelativePose(_pose7(T_grasp))
        C.setJointState(np.asarray(q0, dtype=float))
        komo = ry.KOMO(C, 1.0, slices, 2, True)
        komo.addControlObjective([], 2, 0.01)
        komo.addObjective([], ry.FS.accumulatedCollisions, [], ry.OT.eq, [1e1])
        komo.addObjective([], ry.FS.jointLimits, [], ry.OT.ineq, [1e1])
        komo.addObjective([0.7], ry.FS.poseDiff, ["tcp", "pre"], ry.OT.eq, [1e1])
        komo.addObjective([1.0], ry.FS.poseDiff, ["tcp", "goal"], ry.OT.eq, [1e1])
        komo.addObjective([1.0], ry.FS.qItself, [], ry.OT.eq, [1e1], [], 1)
        n_pre = int(round(0.7 * slices))
        init = np.vstack([np.linspace(q0, q_pre, n_pre + 1)[1:],
                          np.linspace(q_pre, q_grasp, slices - n_pre + 1)[1:]])
        komo.initWithPath(init)
        sol = ry.NLP_Solver(komo.nlp(), verbose=0)
        sol.setOptions(damping=0.1, stopTolerance=1e-3, lambdaMax=100.0, stopInners=20, stopEvals=200)
        ret = sol.solve()
        dt = time.perf_counter() - t0
        path = np.asarray(komo.getPath())
        feasible = bool(getattr(ret, "feasible", False))
        return feasible, path, dt, f"KOMO eq {getattr(ret, 'eq', float('nan')):.3g} " \
                                   f"ineq {getattr(ret, 'ineq', float('nan')):.3g}"
