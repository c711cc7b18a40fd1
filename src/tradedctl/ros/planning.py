"""ROS side of the planner: ObjectsState -> base-frame poses, plans -> JointTrajectory,
and the request handling of ``/planner/plan`` (PlanGrasp) used by ``scripts/planner``.

Object poses arrive in the ObjectsState header frame of each object's
PoseStamped (normally ``head_camera``, as the trackers and the sim's ground
truth publish); they are brought to ``base`` through a frames mapping: in the
node ``ros.frames.TfFrames`` (tf), in library tests ``constant_frames()``.
"""
from __future__ import annotations

import threading
import time

import numpy as np
import rospy
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tradedctl.ros.convert import msg_to_pose
from tradedctl.scene.catalogue import OBJECT_NAMES, object_name_from_mesh


#: The planner node's parameters and defaults (the planner's own under ``planner``);
#: any other is an error at start-up.
NODE_PARAMS = {"planner": {}, "objects_topic": "/sim/objects_state", "joint_states_topic": "/joint_states",
               "execute_action": "/robot/limb/right/follow_joint_trajectory", "goal_time_tolerance": 0.2,
               "execute_service": "/sim/execute_trajectory", "gripper_service": "/sim/set_gripper",
               "service_timeout": 30.0, "max_pose_age": 2.0, "max_pose_wait": 2.0, "max_joint_age": 0.0,
               "gripper_state_topic": "/robot/end_effector/right_gripper/state"}


def objects_state_to_poses(msg, frames):
    """({name: T_base_obj}, [problems]) of an ObjectsState; ``frames`` maps a frame id to
    ``T_base_frame`` (``ros.frames.TfFrames`` or ``constant_frames()``). Broken entries
    are skipped and reported, never raised."""
    poses, problems = {}, []
    for i, s in enumerate(msg.objects_state):
        name = s.name or object_name_from_mesh(s.ori.name)
        if name not in OBJECT_NAMES:
            problems.append(f"object {i}: unknown name {name!r}")
            continue
        fid = s.pose.header.frame_id.lstrip("/")
        try:
            T_base_frame = frames[fid]
        except KeyError:
            problems.append(f"{name}: unknown frame {fid!r} (no tf to base; known: {', '.join(sorted(frames))})")
            continue
        try:
            T = msg_to_pose(s.pose.pose)
        except ValueError as e:
            problems.append(f"{name}: {e}")
            continue
        poses[name] = T_base_frame @ T
    return poses, problems


def trajectory_msg(joint_names, times, positions, velocities=None, stamp=None) -> JointTrajectory:
    m = JointTrajectory()
    m.joint_names = list(joint_names)
    if stamp is not None:
        m.header.stamp = stamp
    for k, (t, q) in enumerate(zip(times, positions)):
        pt = JointTrajectoryPoint(positions=[float(v) for v in q])
        if velocities is not None and len(velocities) == len(positions):
            pt.velocities = [float(v) for v in velocities[k]]
        pt.time_from_start = rospy.Duration.from_sec(float(t))
        m.points.append(pt)
    return m


#: m: a finger joint this close to one of its limits is at that limit (open, or shut on nothing).
GRIPPER_LIMIT_TOL = 0.001


class PlannerCore:
    """State and request handling of the planner node (no rospy calls to the graph here
    except through the ``execute`` / ``gripper`` callables it is given)."""

    def __init__(self, planner, frames: dict, max_pose_age: float = 0.0,
                 max_joint_age: float = 0.0, clock=None, max_pose_wait: float = 0.0):
        """``max_pose_age`` (s, 0: any age): poses older are refused. Their age is ``clock()``
        minus the newest pose stamp of the message (ROS time in the node: simulated
        time runs as the sim does), or, with no ``clock``, the wall time since the
        message arrived. A request finding the poses stale waits up to ``max_pose_wait``
        s for fresher ones first (a tracker publishes a frame interval apart), and one
        finding no joint state yet as long for the first."""
        self.planner = planner
        self.frames = frames
        self.clock = clock
        self.max_pose_wait = float(max_pose_wait)
        self.max_pose_age = max_pose_age
        self.max_joint_age = max_joint_age
        self._lock = threading.Lock()
        self._busy = threading.Lock()
        self.poses = None
        self.poses_time = None
        #: header stamp (s, the clock of the graph: sim time in the sim) of the objects_state
        #: the poses came from: the node reports their age when it plans (stamp vs now)
        self.poses_stamp = None
        self.joints = {}
        self.joints_time = None
        self.problems = []
        #: the gripper's last EndEffectorState (gripping, moving, stamp s, position %), or None
        self.gripper = None

    # --- subscribers ----------------------------------------------------
    def on_objects(self, msg):
        poses, problems = objects_state_to_poses(msg, self.frames)
        stamp = None
        if self.clock is not None:
            stamps = [s.pose.header.stamp.to_sec() for s in msg.objects_state]
            stamp = max(stamps) if stamps and max(stamps) > 0 else self.clock()
        with self._lock:
            self.problems = problems
            if poses:
                self.poses, self.poses_time = poses, (stamp if stamp is not None else time.monotonic())
                # ObjectsState has no header: its objects' poses carry the frame's stamp
                stamps = [o.pose.header.stamp.to_sec() for o in msg.objects_state]
                self.poses_stamp = min(stamps) if stamps else None
        return problems

    def pose_age(self) -> float:
        """Seconds since the newest poses were stamped (module-level clock rules in __init__)."""
        now = self.clock() if self.clock is not None else time.monotonic()
        with self._lock:
            return float("inf") if self.poses_time is None else now - self.poses_time

    def on_joints(self, msg):
        if len(msg.name) != len(msg.position):
            return "joint_states: name and position lengths differ"
        with self._lock:
            for n, v in zip(msg.name, msg.position):
                if np.isfinite(v):
                    self.joints[n] = float(v)
            self.joints_time = time.monotonic()
        return None

    def on_gripper_state(self, msg):
        """``EndEffectorState`` of the planning arm's gripper (a Baxter's, or the sim's)."""
        vals = (msg.gripping, msg.moving)
        if any(v not in (0, 1, 2) for v in vals) or not np.isfinite(msg.position):
            return f"gripper state: flags {vals} or position {msg.position} out of range"
        with self._lock:
            self.gripper = (msg.gripping == 1, msg.moving == 1, msg.timestamp.to_sec(), float(msg.position))
        return None

    def _wait_for(self, ready):
        """Poll ``ready()`` every 20 ms until it holds or ``max_pose_wait`` s have passed."""
        end = time.monotonic() + self.max_pose_wait
        while not ready() and time.monotonic() < end:
            time.sleep(0.02)

    def start_state(self):
        """(q0, None) or (None, why). A request that finds no joint state yet (a planner
        just (re)started) waits up to ``max_pose_wait`` s for the first one, as for poses."""
        names = self.planner.joint_names
        def have_joints():
            with self._lock:
                return all(n in self.joints for n in names)
        self._wait_for(have_joints)
        with self._lock:
            missing = [n for n in names if n not in self.joints]
            if missing:
                return None, (f"no joint state received for {', '.join(missing)} "
                              f"(waited {self.max_pose_wait:g} s)")
            if self.max_joint_age > 0 and time.monotonic() - self.joints_time > self.max_joint_age:
                return None, "joint states are stale"
            return np.array([self.joints[n] for n in names]), None

    def current_poses(self):
        with self._lock:
            if not self.poses:
                why = "; ".join(self.problems) if self.problems else "none received yet"
                return None, f"no object poses received ({why})"
        if self.max_pose_age > 0:
            self._wait_for(lambda: self.pose_age() <= self.max_pose_age)
            age = self.pose_age()
            if age > self.max_pose_age:
                return None, (f"object poses are stale: the newest is {age:.2f} s old (max_pose_age "
                              f"{self.max_pose_age:g} s); is the tracker publishing?")
        with self._lock:
            return dict(self.poses), None

    def gripper_empty(self, arm: str = "right") -> str:
        """Why the gripper holds nothing ('' = it holds something, or cannot tell).

        With the gripper's ``EndEffectorState`` (:meth:`on_gripper_state`): a settled
        state stamped at or after the request that is ``gripping`` lets it through; one
        that is not refuses (open or closed) only once ``max_pose_wait`` s passed with no
        gripping one. The wait is for a node whose clock lags its source's: under load the
        planner's /clock can fall behind the sim by more than the gripper's settling time,
        so a state stamped after the planner's "now" may still be one from before the
        close that answered "holding cup" (the planner.test flake of session 10). Without one, from the
        finger joints: both fingers at their *closed* limit is a gripper shut on
        nothing; at the open limit they cannot tell (an object as wide as the opening,
        the lego brick across or the teapot, keeps them there when held)."""
        if self.gripper is not None and self.clock is not None:
            asked = self.clock()

            def settled():
                """The latest state if it is settled and stamped at or after the request."""
                with self._lock:
                    g = self.gripper
                return g if g[2] >= asked - 1e-6 and not g[1] else None
            self._wait_for(lambda: (settled() or (False,))[0])
            state = settled()
            if state is not None:
                gripping, _, stamp, pos = state
                if gripping:
                    return ""
                return (f"retrieve refused: the {arm} gripper reports it holds nothing (not gripping, "
                        f"{pos:.0f} % open; its state of {stamp:.3f} s, asked at {asked:.3f} s); grasp an object first")
        from tradedctl.scene import baxter
        lims = baxter.joints()
        with self._lock:
            q = {n: self.joints.get(n) for n in baxter.GRIPPER_JOINTS[arm]}
        if any(v is None for v in q.values()):
            return ""
        # the closed limit of each finger is the one nearer zero opening (0 for both of Baxter's)
        closed = [abs(v - min((lims[n].lower, lims[n].upper), key=abs)) < GRIPPER_LIMIT_TOL for n, v in q.items()]
        if all(closed):
            return (f"retrieve refused: the {arm} gripper is closed on nothing (fingers at "
                    + ", ".join(f"{v:.4f}" for v in q.values()) + "); grasp an object first")
        return ""

    # --- service --------------------------------------------------------
    def handle(self, object_name, direction, motion, execute, execute_fn=None, gripper_fn=None):
        """(success, message, PlanResult or None). ``execute_fn(result) -> (ok, msg)`` runs
        the trajectory, ``gripper_fn(closed) -> (ok, msg)`` drives the gripper. A retrieve
        needs a held object (:meth:`gripper_empty`): refused with a message otherwise."""
        if motion == "retrieve":
            why = self.gripper_empty()
            if why:
                return False, why, None
        if not self._busy.acquire(blocking=False):
            return False, "planner busy with another request", None
        try:
            q0, err = self.start_state()
            if err:
                return False, err, None
            poses, err = self.current_poses()
            if err:
                return False, err, None
            res = self.planner.plan(q0, poses, object_name, direction, motion)
            if not res.success:
                return False, res.message, res
            msg = res.message
            if execute:
                if execute_fn is None:
                    return False, "execute requested but no execution service is configured", res
                if motion == "grasp" and gripper_fn is not None:
                    ok, m = gripper_fn(False)
                    if not ok:
                        return False, f"planned, but opening the gripper failed: {m}", res
                ok, m = execute_fn(res)
                if not ok:
                    return False, f"planned, but execution failed: {m}", res
                msg += f"; executed: {m}"
                if motion == "grasp" and gripper_fn is not None:
                    ok, m = gripper_fn(True)
                    if not ok:
                        return False, f"executed, but closing the gripper failed: {m}", res
                    msg += f"; {m}"
            return True, msg, res
        finally:
            self._busy.release()
