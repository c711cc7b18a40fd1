"""GraspPlanner: constraints of returned plans, timing limits, bad input, and a
full grasp + retrieve executed in the sim World and checked in pybullet."""
import numpy as np
import pytest

from tradedctl.planning.grasps import grasp_candidates
from tradedctl.planning.planner import GraspPlanner
from tradedctl.planning.timing import time_path
from tradedctl.scene import baxter, scenes
from tradedctl.scene.catalogue import OBJECT_NAMES


@pytest.fixture(scope="module")
def planner():
    return GraspPlanner()


@pytest.fixture(scope="module")
def scene():
    return scenes.place(["cup", "cube", "bowl"], 0)


Q0 = baxter.named_pose("ready")


@pytest.mark.parametrize("target,direction", [("cup", "top"), ("cube", "right")])
def test_plan_meets_constraints(planner, scene, target, direction):
    r = planner.plan(Q0, scene, target, direction, "grasp")
    assert r.success, r.message
    assert r.joint_names == baxter.arm_joint_names("right")
    assert np.allclose(r.positions[0], Q0, atol=1e-6)
    assert np.all(r.positions >= planner.kin.lower - 1e-6) and np.all(r.positions <= planner.kin.upper + 1e-6)
    # the goal: the TCP reaches the grasp pose within 2 mm / 0.02 rad
    T = planner.kin.fk(r.positions[-1])
    assert np.linalg.norm(T[:3, 3] - r.T_grasp[:3, 3]) < 2e-3
    assert np.arccos(np.clip((np.trace(T[:3, :3].T @ r.T_grasp[:3, :3]) - 1) / 2, -1, 1)) < 0.02
    # straight approach: the waypoints after the pre-grasp lie on the approach line
    P = planner.kin.fk(r.waypoints[r.approach_start:])[:, :3, 3]
    a = r.T_grasp[:3, 2]
    off = (P - r.T_grasp[:3, 3]) - np.outer((P - r.T_grasp[:3, 3]) @ a, a)
    assert np.abs(off).max() < 3e-3
    # toppra timing within the URDF velocity limits and the 1 rad/s^2 acceleration limit
    v = np.abs(np.diff(r.positions, axis=0) / np.diff(r.times)[:, None])
    assert np.all(v.max(axis=0) <= planner.kin.velocity * 1.02)
    assert np.abs(r.velocities[0]).max() < 1e-3 and np.abs(r.velocities[-1]).max() < 1e-3
    assert r.min_clearance >= 0.01
    assert 0 < r.planning_time < 10


def test_retrieve_lifts(planner, scene):
    g = planner.plan(Q0, scene, "cup", "top", "grasp")
    assert g.success, g.message
    r = planner.plan(g.positions[-1], scene, "cup", "top", "retrieve")
    assert r.success, r.message
    z = planner.kin.fk(r.positions)[:, 2, 3]
    assert z[-1] - z[0] >= 0.1


def test_retrieve_lifts_an_object_whose_estimate_sank_into_the_table(planner, scene):
    """The closed fingers hide the object; a tracker estimate 3 cm too low put the held
    hull inside the table and the lift failed ("right_gripper within -0.6 cm of table", a
    Table III pick over ROS). The held object is raised onto the table top instead."""
    g = planner.plan(Q0, scene, "cube", "top", "grasp")
    assert g.success, g.message
    sunk = dict(scene)
    sunk["cube"] = scene["cube"].copy()
    sunk["cube"][2, 3] -= 0.03
    r = planner.plan(g.positions[-1], sunk, "cube", "top", "retrieve")
    assert r.success, r.message
    assert planner.kin.fk(r.positions)[-1, 2, 3] - planner.kin.fk(g.positions[-1])[2, 3] >= 0.1


def test_retrieve_escapes_a_neighbour_the_fingers_graze(planner):
    """Fingers closed on the target that sit shallowly (< 2 cm) inside a neighbour's
    estimate (a tracker a few mm off, objects that touch) lift out of it; deeper is still
    a start state in collision (the lego / cube retrieves that failed in the benchmarks)."""
    scene = scenes.place(["cube", "bowl"], 0)
    g = planner.plan(Q0, scene, "cube", "top", "grasp")
    assert g.success, g.message
    q = g.positions[-1]
    T = planner.kin.fk(q)

    def beside(d):                       # the sphere d m from the TCP along the finger axis
        S = np.eye(4)
        S[:3, 3] = T[:3, 3] + d * T[:3, 1]
        return {"cube": scene["cube"], "sphere": S}
    r = planner.plan(q, beside(0.0575), "cube", "top", "retrieve")    # a finger 0.6 cm inside
    assert r.success, r.message
    assert planner.kin.fk(r.positions)[-1, 2, 3] - T[2, 3] >= 0.1
    r = planner.plan(q, beside(0.040), "cube", "top", "retrieve")     # 2.3 cm inside
    assert not r.success and "start state in collision" in r.message and "sphere" in r.message


def test_a_pre_grasp_arm_whose_descent_is_blocked_gives_way_to_another_seeds_arm(planner):
    """Recorded from Table III (Late, seed 4, the lego after the jug): the nearest
    collision-free pre-grasp of both top grasps descends onto the lego's estimate, while
    the untuck seed's arm reaches the yaw-180 grasp cleanly. The ranking used to keep only
    the nearest arm per grasp, and the pick failed as "goal unreachable"."""
    from scipy.spatial.transform import Rotation

    def pose(t, rotvec):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rotation.from_rotvec(rotvec).as_matrix(), t
        return T
    poses = {"lego_toy": pose([0.522, -0.2864, -0.1479], [0.0196, -0.0206, -0.787]),
             "sphere": pose([0.704, -0.5452, -0.149], [0.1998, -0.1229, -1.7525])}
    q0 = np.array([-0.5265, -0.8246, 0.1024, 1.2753, 0.3872, 0.9413, 0.3])
    r = planner.plan(q0, poses, "lego_toy", "top", "grasp")
    assert r.success, r.message
    assert r.min_clearance >= 0.01


def test_grasp_candidates_all_objects():
    T = np.eye(4)
    T[:3, 3] = (0.6, -0.4, -0.15)
    for n in OBJECT_NAMES:
        for d in ("top", "right"):
            c = grasp_candidates(n, T, d)
            assert c, (n, d)
            for g in c:
                R = g.T_grasp[:3, :3]
                assert np.allclose(R.T @ R, np.eye(3), atol=1e-9)
                assert np.isclose(np.linalg.norm(g.T_pre[:3, 3] - g.T_grasp[:3, 3]), 0.10)
                if d == "top":
                    assert np.allclose(R[:, 2], (0, 0, -1))
                else:
                    assert R[1, 2] > 0.1 and -0.99 < R[2, 2] < 0   # toward +y, tilted down <= 80 deg


@pytest.mark.parametrize("args,expect", [
    (("teacup", "top", "grasp"), "unknown object"),
    (("cup", "left", "grasp"), "unknown direction"),
    (("cup", "top", "throw"), "unknown motion"),
    (("sphere", "top", "grasp"), "not among"),
])
def test_bad_requests(planner, scene, args, expect):
    r = planner.plan(Q0, scene, *args)
    assert not r.success and expect in r.message
    assert len(r.positions) == 0


def test_no_poses_and_bad_start(planner, scene):
    r = planner.plan(Q0, {}, "cup", "top", "grasp")
    assert not r.success and "no object poses" in r.message
    r = planner.plan(np.full(7, np.nan), scene, "cup", "top", "grasp")
    assert not r.success and "start state" in r.message


def test_start_in_collision(planner, scene):
    T = planner.kin.fk(Q0)
    poses = dict(scene)
    Tc = np.eye(4)
    Tc[:3, 3] = T[:3, 3] - (0, 0, 0.03)    # the bowl's wall through the fingers
    poses["bowl"] = Tc
    r = planner.plan(Q0, poses, "cup", "top", "grasp")
    assert not r.success and "collision" in r.message


def test_unreachable_goal(planner, scene):
    poses = dict(scene)
    T = np.eye(4)
    T[:3, 3] = (1.6, -0.3, -0.15)
    poses["cup"] = T
    r = planner.plan(Q0, poses, "cup", "top", "grasp")
    assert not r.success and "unreachable" in r.message


def test_time_path_limits():
    path = np.linspace(Q0, Q0 + 0.5, 10)
    tr = time_path(path)
    assert tr.duration > 0
    assert np.abs(tr.accelerations).max() <= 1.05
    assert np.allclose(tr.positions[-1], path[-1], atol=1e-6)


def test_grasp_and_retrieve_in_sim(planner):
    """Plan in-process, execute in the sim World, grasp for real, retrieve; checked in pybullet."""
    from tradedctl.planning.check import PybulletChecker
    from tradedctl.sim.world import World
    w = World(seed=0)
    try:
        poses = w.set_scene(["cup", "cube", "bowl"], seed=0)
        names = planner.joint_names
        q = lambda: np.array([w.joint_positions()[n] for n in names])
        g = planner.plan(q(), poses, "cup", "top", "grasp")
        assert g.success, g.message
        ok, _, what, _ = PybulletChecker(w).check(g.positions, "cup", g.T_grasp)
        assert ok, what
        assert w.execute_trajectory(names, g.times, g.positions)[0]
        ok, msg = w.set_gripper("right", True)
        assert ok and "holding cup" in msg, msg
        r = planner.plan(q(), w.object_poses(), "cup", "top", "retrieve")
        assert r.success, r.message
        assert w.execute_trajectory(names, r.times, r.positions)[0]
        after = w.object_poses()
        assert after["cup"][2, 3] - poses["cup"][2, 3] >= 0.10
        for n in ("cube", "bowl"):
            assert np.linalg.norm(after[n][:3, 3] - poses[n][:3, 3]) < 0.01
    finally:
        w.close()
