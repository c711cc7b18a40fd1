"""ROS conversions of the planner (no master): ObjectsState -> base poses, trajectories, core."""
import numpy as np

from tradedctl.msg import ObjectOri, ObjectsState, ObjectState
from tradedctl.ros.convert import pose_stamped
from tradedctl.ros.frames import constant_frames as frame_transforms
from tradedctl.ros.planning import PlannerCore, objects_state_to_poses, trajectory_msg
from tradedctl.scene.camera import CameraModel


def _msg(entries):
    m = ObjectsState()
    for name, T, frame in entries:
        s = ObjectState(name=name, ori=ObjectOri("tradedctl", "meshes", f"{name}.obj"))
        s.pose = pose_stamped(T, frame, None)
        m.objects_state.append(s)
    return m


def test_camera_frame_to_base():
    cam = CameraModel()
    T_base = np.eye(4)
    T_base[:3, 3] = (0.6, -0.3, -0.15)
    T_cam = np.linalg.inv(cam.T_base_camera) @ T_base
    poses, problems = objects_state_to_poses(_msg([("cup", T_cam, "head_camera"),
                                                   ("cube", T_base, "base")]), frame_transforms(cam))
    assert not problems
    assert np.allclose(poses["cup"], T_base, atol=1e-6)
    assert np.allclose(poses["cube"], T_base)


def test_broken_entries_skipped():
    m = _msg([("cup", np.eye(4), "base"), ("cube", np.eye(4), "nowhere"), ("foo", np.eye(4), "base")])
    m.objects_state[0].pose.pose.orientation.w = 3.0
    poses, problems = objects_state_to_poses(m, frame_transforms())
    assert poses == {} and len(problems) == 3


def test_trajectory_msg():
    t = np.array([0.0, 0.5, 1.0])
    Q = np.arange(21, dtype=float).reshape(3, 7)
    m = trajectory_msg([f"j{i}" for i in range(7)], t, Q, np.zeros((3, 7)))
    assert len(m.points) == 3 and m.points[2].time_from_start.to_sec() == 1.0
    assert list(m.points[1].positions) == list(Q[1])


class _FakePlanner:
    joint_names = [f"right_{s}" for s in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]


def test_core_without_data():
    core = PlannerCore(_FakePlanner(), frame_transforms())
    ok, msg, res = core.handle("cup", "top", "grasp", True)
    assert not ok and "no joint state" in msg and res is None
    from sensor_msgs.msg import JointState
    core.on_joints(JointState(name=_FakePlanner.joint_names, position=[0.0] * 7))
    ok, msg, _ = core.handle("cup", "top", "grasp", True)
    assert not ok and "no object poses" in msg


def test_core_waits_for_the_first_joint_state():
    """A planner just respawned may be asked before /joint_states reached it: it waits up
    to max_pose_wait for the first one (the fault benchmark's intent + planner kill failed
    a plan this way)."""
    import threading
    from sensor_msgs.msg import JointState
    core = PlannerCore(_FakePlanner(), frame_transforms(), max_pose_wait=2.0)
    threading.Timer(0.3, core.on_joints, [JointState(name=_FakePlanner.joint_names, position=[0.0] * 7)]).start()
    q0, err = core.start_state()
    assert err is None and np.allclose(q0, 0.0)
    late = PlannerCore(_FakePlanner(), frame_transforms(), max_pose_wait=0.2)
    q0, err = late.start_state()
    assert q0 is None and "no joint state" in err and "waited 0.2 s" in err


def test_core_keeps_the_stamp_of_its_poses():
    """The planner node reports the age of the poses it plans from: the core keeps the
    stamp of the objects_state they came from (the oldest object's), and only of one it
    took poses from."""
    import genpy
    core = PlannerCore(_FakePlanner(), frame_transforms())
    assert core.poses_stamp is None
    m = _msg([("cup", np.eye(4), "base"), ("cube", np.eye(4), "base")])
    m.objects_state[0].pose.header.stamp = genpy.Time(12, 500000000)
    m.objects_state[1].pose.header.stamp = genpy.Time(12, 0)
    assert core.on_objects(m) == []
    assert core.poses_stamp == 12.0
    bad = _msg([("cube", np.eye(4), "nowhere")])
    bad.objects_state[0].pose.header.stamp = genpy.Time(20, 0)
    assert core.on_objects(bad)                    # rejected: poses and stamp unchanged
    assert core.poses_stamp == 12.0 and set(core.poses) == {"cup", "cube"}


def test_retrieve_needs_a_gripping_gripper():
    """With the gripper's EndEffectorState, a retrieve from an open (or closed-on-nothing)
    gripper is refused, one that grips is planned; a state older than the request or still
    moving is waited for (up to max_pose_wait) and, if none settles, the finger joints
    decide (open: cannot tell)."""
    import threading
    import genpy
    from tradedctl.msg import EndEffectorState
    now = [100.0]
    core = PlannerCore(_FakePlanner(), frame_transforms(), clock=lambda: now[0], max_pose_wait=0.3)

    def state(gripping, moving, t, pos):
        return EndEffectorState(timestamp=genpy.Time.from_sec(t), gripping=int(gripping), moving=int(moving),
                                position=pos)
    assert core.gripper_empty() == ""                           # no state, no fingers: cannot tell
    assert core.on_gripper_state(state(False, False, 100.0, 100.0)) is None
    assert "holds nothing" in core.gripper_empty() and "100 % open" in core.gripper_empty()
    ok, msg, res = core.handle("cup", "top", "retrieve", False)
    assert not ok and "holds nothing" in msg and res is None
    core.on_gripper_state(state(True, False, 100.0, 40.0))
    assert core.gripper_empty() == ""
    # an old state (before the request) saying 'not gripping' is not trusted: a newer one is waited for
    core.on_gripper_state(state(False, False, 99.5, 100.0))
    threading.Timer(0.1, core.on_gripper_state, [state(True, False, 100.0, 35.0)]).start()
    assert core.gripper_empty() == ""
    # a settled 'not gripping' stamped after the request may still predate the close (the node's
    # clock lags the sim's): a gripping one that comes within max_pose_wait wins
    core.on_gripper_state(state(False, False, 100.2, 100.0))
    threading.Timer(0.1, core.on_gripper_state, [state(True, False, 100.3, 100.0)]).start()
    assert core.gripper_empty() == ""
    core.on_gripper_state(state(False, True, 100.0, 60.0))      # still moving, nothing settles: fingers decide
    assert core.gripper_empty() == ""
    assert "out of range" in core.on_gripper_state(state(5, False, 100.0, 10.0))
    assert core.gripper[0] is False and core.gripper[1] is True  # the rejected state changed nothing
