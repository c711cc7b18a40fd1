"""The planner node's answer (ros/planner_node.py) on a fake core: no master."""
from types import SimpleNamespace

import numpy as np

from tradedctl.ros.planner_node import PlannerService
from tradedctl.srv import PlanGraspRequest


class Diag:
    def __init__(self):
        self.counts, self.errors = {}, []

    def count(self, k):
        self.counts[k] = self.counts.get(k, 0) + 1

    def error(self, e):
        self.errors.append(e)


class Core:
    def __init__(self, ok):
        self.ok, self.seen = ok, []

    def handle(self, obj, d, motion, execute, run, grip):
        self.seen.append((obj, d, motion, execute, run, grip))
        if not self.ok:
            return False, "goal unreachable: no collision-free IK solution", SimpleNamespace(
                planning_time=0.4, success=False)
        names = [f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]
        return True, "planned", SimpleNamespace(planning_time=0.3, success=True, joint_names=names,
                                                times=np.array([0.0, 1.0]), positions=np.zeros((2, 7)),
                                                velocities=np.zeros((2, 7)), min_clearance=0.02)


def test_a_plan_is_answered_with_its_trajectory_and_counted():
    diag, core = Diag(), Core(True)
    run, grip = (lambda res: (True, "")), (lambda c: (True, ""))
    out = PlannerService(core, run, grip, diag).on_plan(PlanGraspRequest("cup", "top", "grasp", True))
    assert out.success and out.message == "planned" and out.planning_time == 0.3
    assert len(out.trajectory.points) == 2 and out.trajectory.points[-1].time_from_start.to_sec() == 1.0
    assert out.min_clearance == 0.02 and diag.counts == {"plans ok": 1}
    assert core.seen[0][:4] == ("cup", "top", "grasp", True) and core.seen[0][4] is run and core.seen[0][5] is grip


def test_a_failed_plan_says_why_and_carries_no_trajectory():
    diag, warned = Diag(), []
    out = PlannerService(Core(False), None, None, diag, warn=warned.append).on_plan(
        PlanGraspRequest("bowl", "right", "grasp", False))
    assert not out.success and "IK" in out.message and not out.trajectory.points and out.planning_time == 0.4
    assert diag.counts == {"plans failed": 1} and "bowl/right/grasp" in diag.errors[0] and warned


def test_a_retrieve_needs_a_held_object():
    from sensor_msgs.msg import JointState
    from tradedctl.ros.planning import PlannerCore

    class Planner:
        joint_names = ["right_s0"]

        def plan(self, *a):
            raise AssertionError("a refused retrieve is never planned")
    core = PlannerCore(Planner(), {})
    fingers = ["r_gripper_l_finger_joint", "r_gripper_r_finger_joint"]
    assert core.gripper_empty() == ""                       # no finger state: cannot tell
    for q in ([0.0, 0.0], [0.020833, -0.020833]):            # closed on nothing, open
        core.on_joints(JointState(name=fingers, position=q))
        ok, msg, res = core.handle("cup", "top", "retrieve", True)
        assert not ok and "holds nothing" in msg and res is None
    core.on_joints(JointState(name=fingers, position=[0.012, -0.012]))     # stopped on an object
    assert core.gripper_empty() == ""


def test_the_pose_age_at_each_plan():
    """now minus the stamp of the poses the plan starts from, in the log line and kept"""
    core, logged = Core(True), []
    core.poses_stamp = 10.0
    clock = iter([10.05, 10.25])
    srv = PlannerService(core, None, None, None, log=logged.append, now=lambda: next(clock))
    srv.on_plan(PlanGraspRequest("cup", "top", "grasp", False))
    srv.on_plan(PlanGraspRequest("cup", "top", "retrieve", False))
    assert np.allclose(srv.pose_ages, [0.05, 0.25])
    assert logged[0].endswith("(pose age 0.050 s)")
    assert PlannerService(Core(True), None, None, None).pose_age() is None     # no clock, no stamp
