"""The sim's trajectory validation and follower (sim/trajectory.py): pure numpy, no pybullet."""
import numpy as np
import pytest

from tradedctl.sim.trajectory import JointLimits, TrajectoryFollower, check_joint_values, check_trajectory

LIM = JointLimits({"a": -1.0, "b": -2.0}, {"a": 1.0, "b": 2.0}, {"a": 1.0, "b": 2.0})
NOW = {"a": 0.0, "b": 0.5}


def test_a_later_first_point_gets_the_current_position_prepended():
    names, t, Q = check_trajectory(["a", "b"], [0.5, 1.0], [[0.2, 0.6], [0.4, 0.7]], NOW, LIM)
    assert names == ["a", "b"] and list(t) == [0.0, 0.5, 1.0]
    assert np.allclose(Q[0], [0.0, 0.5]) and Q.shape == (3, 2)


@pytest.mark.parametrize("names,t,Q,why", [
    ([], [1.0], [[0.0]], "no joint names"),
    (["a"], [], np.zeros((0, 1)), "no points"),
    (["a"], [1.0, 2.0], [[0.1, 0.2]], "shape"),
    (["a"], [1.0, float("nan")], [[0.1], [0.2]], "NaN"),
    (["a"], [1.0, 1.0], [[0.1], [0.2]], "strictly increasing"),
    (["a"], [-0.5], [[0.1]], "non-negative"),
    (["c"], [1.0], [[0.1]], "unknown joints"),
    (["a", "a"], [1.0], [[0.1, 0.1]], "repeated"),
    (["a"], [1.0], [[1.5]], "joint limits exceeded"),
    (["a"], [0.0], [[0.3]], "away from the current"),
    (["a"], [0.1], [[0.5]], "velocity limits exceeded"),
])
def test_bad_trajectories_are_refused_saying_why(names, t, Q, why):
    with pytest.raises(ValueError, match=why):
        check_trajectory(names, t, Q, NOW, LIM)


def test_the_follower_interpolates_then_holds_the_last_point():
    f = TrajectoryFollower(["a"], [0.0, 1.0, 3.0], [[0.0], [1.0], [0.0]], t0=10.0)
    q, v, done = f.setpoint(10.5)
    assert q == pytest.approx([0.5]) and v == pytest.approx([1.0]) and not done
    q, v, done = f.setpoint(12.0)
    assert q == pytest.approx([0.5]) and v == pytest.approx([-0.5]) and not done
    q, v, done = f.setpoint(13.5)
    assert q == pytest.approx([0.0]) and v == pytest.approx([0.0]) and done and f.duration == 3.0
    single = TrajectoryFollower(["a"], [0.0], [[0.2]], t0=0.0)
    assert single.setpoint(0.0)[2] and single.setpoint(0.0)[0] == pytest.approx([0.2])
    check_joint_values(["a", "b"], LIM, [[0.0, 0.0], [0.5, 1.9]])
