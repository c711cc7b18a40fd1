"""Baxter's motion interface: the action definition is control_msgs 1.5's (md5 sums), and the
follower core honours goals, path / goal tolerances and goal_time_tolerance as Baxter's server."""
import hashlib
from pathlib import Path

import numpy as np
import pytest
import rospy
from trajectory_msgs.msg import JointTrajectoryPoint

from tradedctl import msg as M
from tradedctl.ros.joint_trajectory_action import (GOAL_TOLERANCE_VIOLATED, INVALID_GOAL, INVALID_JOINTS,
                                                   PATH_TOLERANCE_VIOLATED, SUCCESSFUL,
                                                   FollowJointTrajectoryCore)

ROOT = Path(__file__).resolve().parents[1]

#: md5 sums of control_msgs 1.5's generated messages, as published in generated code of public
#: repositories (e.g. rosserial's control_msgs headers, ROS# test data; found by searching the sums)
CONTROL_MSGS_MD5 = {
    "FollowJointTrajectoryAction": "bc4f9b743838566551c0390c65f1a248",
    "FollowJointTrajectoryActionGoal": "cff5c1d533bf2f82dd0138d57f4304bb",
    "FollowJointTrajectoryActionResult": "c4fb3b000dc9da4fd99699380efcc5d9",
    "FollowJointTrajectoryActionFeedback": "d8920dc4eae9fc107e00999cce4be641",
    "FollowJointTrajectoryGoal": "69636787b6ecbde4d61d711979bc7ecb",
    "FollowJointTrajectoryResult": "493383b18409bfb604b4e26c676401d2",
    "FollowJointTrajectoryFeedback": "10817c60c2486ef6b33e97dcd87f4474",
    "JointTolerance": "f544fe9c16cf04547e135dd6063ff5be",
}
#: md5 of the definition files themselves at control_msgs tag 1.5.2 (ros-controls/control_msgs,
#: control_msgs/action/FollowJointTrajectory.action and control_msgs/msg/JointTolerance.msg)
UPSTREAM_FILE_MD5 = {"action/FollowJointTrajectory.action": "f27f7cd9c85af41c602cc1af1b30476a",
                     "msg/JointTolerance.msg": "497c854e94a0a8974a8f8944087809db"}

LIMB = [f"right_{s}" for s in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]


@pytest.mark.parametrize("name", sorted(CONTROL_MSGS_MD5))
def test_md5_sums_equal_control_msgs(name):
    assert getattr(M, name)._md5sum == CONTROL_MSGS_MD5[name]


def test_definition_files_identical_to_control_msgs_1_5():
    for rel, md5 in UPSTREAM_FILE_MD5.items():
        assert hashlib.md5((ROOT / rel).read_bytes()).hexdigest() == md5, rel


def goal(times, positions, names=LIMB, path=None, goal_tol=None, goal_time=0.0, stamp=0.0):
    g = M.FollowJointTrajectoryGoal()
    g.trajectory.joint_names = list(names)
    g.trajectory.header.stamp = rospy.Time.from_sec(stamp)
    for t, q in zip(times, positions):
        g.trajectory.points.append(JointTrajectoryPoint(positions=list(q),
                                                        time_from_start=rospy.Duration.from_sec(t)))
    for n, v in (path or {}).items():
        g.path_tolerance.append(M.JointTolerance(name=n, position=v))
    for n, v in (goal_tol or {}).items():
        g.goal_tolerance.append(M.JointTolerance(name=n, position=v))
    g.goal_time_tolerance = rospy.Duration.from_sec(goal_time)
    return g


Q0 = {n: 0.0 for n in LIMB}
Q1 = np.full(7, 0.5)


def run(core, follow, t_end=5.0, dt=0.01, v=None):
    """Step the core from t=0; ``follow(t, desired) -> actual`` plays the arm."""
    t = 0.0
    while t < t_end:
        des = core.desired(t - core.start_time) if core.active else None
        q = dict(zip(core.plan["names"], follow(t, des)))
        out = core.update(t, q, v or {})
        if out.state != "active":
            return out, t
        t += dt
    return None, t


def test_invalid_goals():
    c = FollowJointTrajectoryCore(LIMB)
    assert c.accept(goal([1.0], [[0.1]], names=["left_s0"]), 0.0, Q0)[0] == INVALID_JOINTS
    assert c.accept(goal([1.0], [[0.1]], names=["torso_t0"]), 0.0, Q0)[0] == INVALID_JOINTS
    assert c.accept(goal([], []), 0.0, Q0)[0] == INVALID_GOAL
    assert c.accept(goal([1.0], [[0.1] * 6]), 0.0, Q0)[0] == INVALID_GOAL
    assert c.accept(goal([1.0], [[np.nan] * 7]), 0.0, Q0)[0] == INVALID_GOAL
    assert c.accept(goal([1.0, 1.0], [Q1, Q1]), 0.0, Q0)[0] == INVALID_GOAL
    g = goal([1.0], [Q1])
    g.trajectory.points[0].velocities = [0.0] * 3              # wrong length: refused, not ignored
    assert c.accept(g, 0.0, Q0)[0] == INVALID_GOAL
    g.trajectory.points[0].velocities = [np.nan] * 7
    assert c.accept(g, 0.0, Q0)[0] == INVALID_GOAL

    def limits(n, t, Q):
        raise ValueError("joint limits exceeded")
    code, text = c.accept(goal([1.0], [Q1]), 0.0, Q0, validate=limits)
    assert code == INVALID_GOAL and "limits" in text
    assert not c.active                       # a rejected goal leaves no plan behind


def test_success_and_desired_interpolation():
    c = FollowJointTrajectoryCore(LIMB)
    assert c.accept(goal([2.0], [Q1]), 0.0, Q0) == (SUCCESSFUL, "")
    np.testing.assert_allclose(c.desired(1.0), Q1 / 2)        # from the current position (prepended)
    out, t = run(c, lambda t, d: d)
    assert out.state == "succeeded" and out.error_code == SUCCESSFUL
    assert 2.0 <= t < 2.05                                     # goal_time 0: judged at the end


def test_path_tolerance_violated_and_erased():
    c = FollowJointTrajectoryCore(LIMB)
    c.accept(goal([2.0], [Q1]), 0.0, Q0)
    out, t = run(c, lambda t, d: np.zeros(7))                  # the arm does not move
    assert out.state == "aborted" and out.error_code == PATH_TOLERANCE_VIOLATED
    assert abs(t - 0.8) < 0.02                                 # 0.2 rad behind at 0.8 s (default 0.2)
    c.accept(goal([2.0], [Q1], path={n: 0.05 for n in LIMB}), 0.0, Q0)
    out, t = run(c, lambda t, d: np.zeros(7))
    assert out.error_code == PATH_TOLERANCE_VIOLATED and abs(t - 0.2) < 0.02
    c.accept(goal([2.0], [Q1], path={n: -1.0 for n in LIMB}), 0.0, Q0)   # erased
    out, _ = run(c, lambda t, d: np.zeros(7))
    assert out.state == "succeeded"                           # no goal check by default either


def test_goal_tolerance_and_goal_time():
    lag = lambda t, d: d - 0.05                                # ends 0.05 rad short
    c = FollowJointTrajectoryCore(LIMB)
    c.accept(goal([1.0], [Q1], goal_tol={n: 0.01 for n in LIMB}), 0.0, Q0)
    out, _ = run(c, lag)
    assert out.state == "aborted" and out.error_code == GOAL_TOLERANCE_VIOLATED
    c.accept(goal([1.0], [Q1], goal_tol={n: 0.1 for n in LIMB}), 0.0, Q0)
    assert run(c, lag)[0].state == "succeeded"
    # the arm gets there 0.3 s late: fails with goal_time 0, succeeds with goal_time_tolerance 0.5
    late = lambda t, d: Q1 * min(1.0, max(0.0, t - 0.3))
    c.accept(goal([1.0], [Q1], path={n: -1 for n in LIMB}, goal_tol={n: 0.01 for n in LIMB}), 0.0, Q0)
    assert run(c, late)[0].error_code == GOAL_TOLERANCE_VIOLATED
    c.accept(goal([1.0], [Q1], path={n: -1 for n in LIMB}, goal_tol={n: 0.01 for n in LIMB}, goal_time=0.5),
             0.0, Q0)
    out, t = run(c, late)
    assert out.state == "succeeded" and t >= 1.5 - 1e-9
    # still moving at the end
    c.accept(goal([1.0], [Q1]), 0.0, Q0)
    out, _ = run(c, lambda t, d: d, v={n: 0.5 for n in LIMB})
    assert out.error_code == GOAL_TOLERANCE_VIOLATED and "moving" in out.error_string


def test_tolerance_zero_means_default_and_stamp_waits():
    c = FollowJointTrajectoryCore(LIMB, path_tolerance=0.1)
    c.accept(goal([2.0], [Q1], path={n: 0.0 for n in LIMB}, stamp=1.0), 0.0, Q0)
    assert c.start_time == 1.0
    out, t = run(c, lambda t, d: np.zeros(7))
    assert out.error_code == PATH_TOLERANCE_VIOLATED and abs(t - 1.4) < 0.02   # 0.1 rad at 0.4 s after 1.0
