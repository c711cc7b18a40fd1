"""Planner kinematics and collision model: FK against pybullet on the same URDF,
Jacobians and distance gradients against finite differences, batched IK."""
import numpy as np
import pytest

from tradedctl.planning.collision import CollisionModel, object_obstacle, table_obstacle
from tradedctl.planning.kinematics import ArmKinematics, solve_ik_batch
from tradedctl.scene import baxter


@pytest.fixture(scope="module")
def kin():
    return ArmKinematics()


def test_fk_matches_pybullet(kin):
    import pybullet as p
    cid = p.connect(p.DIRECT)
    try:
        rid = p.loadURDF(str(baxter.urdf_path()), useFixedBase=True, physicsClientId=cid)
        jidx, lidx = {}, {}
        for i in range(p.getNumJoints(rid, physicsClientId=cid)):
            info = p.getJointInfo(rid, i, physicsClientId=cid)
            jidx[info[1].decode()] = i
            lidx[info[12].decode()] = i
        rng = np.random.default_rng(0)
        for _ in range(5):
            q = rng.uniform(kin.lower, kin.upper)
            for n, v in zip(kin.joint_names, q):
                p.resetJointState(rid, jidx[n], v, physicsClientId=cid)
            for f in baxter.GRIPPER_JOINTS["right"]:
                j = baxter.joints()[f]
                p.resetJointState(rid, jidx[f], 0.020833 if j.upper > 0 else -0.020833, physicsClientId=cid)
            for link in ("right_gripper", "right_wrist", "right_upper_elbow_visual", "r_gripper_l_finger_tip"):
                s = p.getLinkState(rid, lidx[link], computeForwardKinematics=True, physicsClientId=cid)
                T = kin.fk(q, link)
                assert np.allclose(T[:3, 3], s[4], atol=1e-6), link
                R = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
                assert np.allclose(T[:3, :3], R, atol=1e-6), link
    finally:
        p.disconnect(cid)


def test_tcp_offset_and_neutral(kin):
    q = baxter.named_pose("neutral")
    T_w = kin.fk(q, "right_wrist")
    T = kin.fk(q)
    assert np.isclose(np.linalg.norm(T[:3, 3] - T_w[:3, 3]), 0.27125, atol=1e-6)
    assert np.allclose(T[:3, 3], (0.646, -0.841, 0.063), atol=2e-3)   # reference table 1.5


def test_jacobian_finite_difference(kin):
    q = np.array([0.1, -0.5, 0.3, 1.2, -0.2, 0.8, 0.4])
    T, J = kin.tcp_jacobian(q)
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        dp = (kin.fk(q + dq)[:3, 3] - kin.fk(q - dq)[:3, 3]) / (2 * eps)
        assert np.allclose(J[0, :3, i], dp, atol=1e-6)


def test_batched_ik_round_trip(kin):
    rng = np.random.default_rng(1)
    q_true = baxter.named_pose("ready") + rng.normal(0, 0.2, (20, 7))
    q_true = kin.clip(q_true)
    T = kin.fk(q_true)
    q, ok, e = solve_ik_batch(kin, T, np.broadcast_to(baxter.named_pose("ready"), (20, 7)))
    assert ok.mean() >= 0.9
    assert np.allclose(kin.fk(q[ok])[:, :3, 3], T[ok][:, :3, 3], atol=1e-3)
    assert np.all(q >= kin.lower - 1e-9) and np.all(q <= kin.upper + 1e-9)


def test_distance_gradient_finite_difference():
    model = CollisionModel()
    T_obj = np.eye(4)
    T_obj[:3, 3] = (0.65, -0.45, -0.15)
    model.set_obstacles([table_obstacle(), object_obstacle("cube", T_obj)])
    q = baxter.named_pose("neutral")
    c, F, _ = model.distances(q[None], 0.3)
    assert len(c.distance) > 0
    G = model.gradients(c, F)
    eps = 1e-5
    for k in range(min(len(c.distance), 4)):
        for i in (0, 1, 3, 5):
            dq = np.zeros(7)
            dq[i] = eps
            cp, _, _ = model.distances(np.vstack([q + dq, q - dq]), 0.3)
            sel = [(cp.config == s) & (cp.body == c.body[k]) & (cp.obstacle == c.obstacle[k]) for s in (0, 1)]
            fd = (cp.distance[sel[0]][0] - cp.distance[sel[1]][0]) / (2 * eps)
            assert abs(fd - G[k, i]) < 1e-3 + 0.05 * abs(fd)


def test_signed_distance_negative_in_penetration():
    model = CollisionModel()
    q = baxter.named_pose("neutral")
    tcp = ArmKinematics().fk(q)
    T_obj = np.eye(4)
    T_obj[:3, 3] = tcp[:3, 3] - (0, 0, 0.02)   # a cube around the finger tips
    model.set_obstacles([object_obstacle("cube", T_obj)])
    c, _, _ = model.distances(q[None], 0.05)
    assert c.distance.min() < 0
