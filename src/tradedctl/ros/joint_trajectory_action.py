"""Baxter's joint trajectory action (control_msgs/FollowJointTrajectory) for the sim.

``FollowJointTrajectoryCore`` is the follower's logic, testable without a
master: it validates a goal, gives the desired point at each time, and judges
the path tolerance while the trajectory runs and the goal tolerance at its
end, as Baxter's own server (baxter_interface's joint_trajectory_action, its
``PositionJointTrajectoryActionServer`` parameters) does:

* the goal's ``path_tolerance`` / ``goal_tolerance`` entries (by joint name,
  ``position`` field) replace the server's defaults; a 0 keeps the default;
  a negative value erases the check. Defaults as Baxter's dynamic
  reconfigure: path 0.2 rad, goal -1 (no goal position check), goal_time 0 s,
  stopped_velocity_tolerance 0.25 rad/s;
* ``goal_time_tolerance`` (when non-zero) replaces the default goal_time: the
  arm holds the last point for that long after the end, then the goal is
  judged;
* the path check aborts with PATH_TOLERANCE_VIOLATED as soon as a joint is
  ``|desired - actual| >= tolerance`` (tolerance >= 0); at the end a joint
  outside its (positive) goal tolerance, or any joint faster than
  ``stopped_velocity_tolerance`` (> 0), aborts with GOAL_TOLERANCE_VIOLATED;
* a joint name the limb does not have: INVALID_JOINTS; no points, sizes that
  do not match, times not increasing, NaN or a trajectory the robot cannot
  follow (``validate``, e.g. ``World.check_trajectory``): INVALID_GOAL;
* ``header.stamp`` 0 starts now, a later stamp waits for it; a first point
  later than 0 starts from the current position (as one point does on Baxter).

Interpolation is linear in position between points, as the sim's
``World`` follows a trajectory (Baxter's server fits Bezier splines).

``JointTrajectoryActionServer`` puts the core on actionlib (SimpleActionServer
in callback mode) for the sim node, whose main loop owns the world:
``tick()`` in that loop runs the core on the world's joint states,
publishes feedback, starts and stops the world's trajectory.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.msg import FollowJointTrajectoryFeedback, FollowJointTrajectoryResult
from tradedctl.ros.sim import point_error

SUCCESSFUL = FollowJointTrajectoryResult.SUCCESSFUL
INVALID_GOAL = FollowJointTrajectoryResult.INVALID_GOAL
INVALID_JOINTS = FollowJointTrajectoryResult.INVALID_JOINTS
PATH_TOLERANCE_VIOLATED = FollowJointTrajectoryResult.PATH_TOLERANCE_VIOLATED
GOAL_TOLERANCE_VIOLATED = FollowJointTrajectoryResult.GOAL_TOLERANCE_VIOLATED

#: Baxter's defaults (baxter_interface cfg/PositionJointTrajectoryActionServer.cfg)
DEFAULT_PATH_TOLERANCE = 0.2
DEFAULT_GOAL_TOLERANCE = -1.0
DEFAULT_GOAL_TIME = 0.0
DEFAULT_STOPPED_VELOCITY = 0.25


@dataclass
class Outcome:
    """What ``update`` decided: ``state`` is active | succeeded | aborted."""
    state: str
    error_code: int = SUCCESSFUL
    error_string: str = ""
    desired: np.ndarray = field(default_factory=lambda: np.zeros(0))
    actual: np.ndarray = field(default_factory=lambda: np.zeros(0))
    t: float = 0.0


class FollowJointTrajectoryCore:
    """The follower's logic for one limb; see the module docstring."""

    def __init__(self, joint_names, path_tolerance=DEFAULT_PATH_TOLERANCE,
                 goal_tolerance=DEFAULT_GOAL_TOLERANCE, goal_time: float = DEFAULT_GOAL_TIME,
                 stopped_velocity_tolerance: float = DEFAULT_STOPPED_VELOCITY):
        self.limb = list(joint_names)
        per = lambda v: {n: float(v.get(n, DEFAULT_PATH_TOLERANCE) if isinstance(v, dict) else v) for n in self.limb}
        self.default_path = per(path_tolerance)
        self.default_goal = ({n: float(goal_tolerance.get(n, DEFAULT_GOAL_TOLERANCE)) for n in self.limb}
                             if isinstance(goal_tolerance, dict) else {n: float(goal_tolerance) for n in self.limb})
        self.default_goal_time = float(goal_time)
        self.stopped_velocity = float(stopped_velocity_tolerance)
        self.plan = None

    # ------------------------------------------------------------------ goal
    def accept(self, goal, now: float, q_now: dict, validate=None):
        """Validate ``goal`` (FollowJointTrajectoryGoal) at sim time ``now`` with the limb at
        ``q_now`` ({joint: position}); on success it becomes the plan. Returns (error_code,
        error_string): SUCCESSFUL, INVALID_JOINTS or INVALID_GOAL. ``validate(names, times,
        positions)`` may raise ValueError (the robot's own limits)."""
        self.plan = None
        tr = goal.trajectory
        names = list(tr.joint_names)
        bad = [n for n in names if n not in self.limb]
        if not names:
            return INVALID_JOINTS, "trajectory has no joint_names"
        if bad:
            return INVALID_JOINTS, f"joints {bad} are not joints of this limb {self.limb}"
        if len(set(names)) != len(names):
            return INVALID_JOINTS, f"repeated joint names in {names}"
        if not tr.points:
            return INVALID_GOAL, "trajectory has no points"
        Q, t = [], []
        for i, pt in enumerate(tr.points):
            err = point_error(i, pt, len(names))
            if err:
                return INVALID_GOAL, err
            Q.append(list(pt.positions))
            t.append(pt.time_from_start.to_sec())
        Q, t = np.array(Q, dtype=float), np.array(t, dtype=float)
        if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(t))):
            return INVALID_GOAL, "trajectory contains NaN or inf"
        if t[0] < 0 or np.any(np.diff(t) <= 0):
            return INVALID_GOAL, "time_from_start must be non-negative and strictly increasing"
        if t[0] > 0:   # start from where the arm is
            t = np.r_[0.0, t]
            Q = np.vstack([[q_now[n] for n in names], Q])
        if validate is not None:
            try:
                validate(names, t, Q)
            except ValueError as e:
                return INVALID_GOAL, str(e)
        path, goal_tol = {}, {}
        given_p = {x.name: x.position for x in goal.path_tolerance}
        given_g = {x.name: x.position for x in goal.goal_tolerance}
        for n in names:
            p = given_p.get(n, 0.0)
            path[n] = self.default_path[n] if p == 0.0 else float(p)
            g = given_g.get(n, 0.0)
            goal_tol[n] = self.default_goal[n] if g == 0.0 else float(g)
        gt = goal.goal_time_tolerance.to_sec()
        start = tr.header.stamp.to_sec()
        self.plan = dict(names=names, t=t, Q=Q, path=np.array([path[n] for n in names]),
                         goal=np.array([goal_tol[n] for n in names]),
                         goal_time=gt if gt != 0.0 else self.default_goal_time,
                         start=start if start > 0.0 else float(now))
        return SUCCESSFUL, ""

    @property
    def start_time(self) -> float:
        return self.plan["start"]

    def desired(self, t_from_start: float) -> np.ndarray:
        """Desired positions of the plan's joints ``t_from_start`` s after its start."""
        T, Q = self.plan["t"], self.plan["Q"]
        if t_from_start <= T[0]:
            return Q[0].copy()
        if t_from_start >= T[-1]:
            return Q[-1].copy()
        k = int(np.clip(np.searchsorted(T, t_from_start, side="right") - 1, 0, len(T) - 2))
        a = (t_from_start - T[k]) / (T[k + 1] - T[k])
        return Q[k] + a * (Q[k + 1] - Q[k])

    def update(self, now: float, q: dict, v: dict) -> Outcome:
        """Judge the arm at sim time ``now`` ({joint: position}, {joint: velocity})."""
        pl = self.plan
        names = pl["names"]
        t = now - pl["start"]
        actual = np.array([q[n] for n in names])
        des = self.desired(t)
        out = Outcome("active", desired=des, actual=actual, t=t)
        if t < 0:
            return out                      # waiting for header.stamp
        err = np.abs(des - actual)
        viol = (pl["path"] >= 0) & (err >= pl["path"])
        if np.any(viol):
            i = int(np.flatnonzero(viol)[0])
            out.state, out.error_code = "aborted", PATH_TOLERANCE_VIOLATED
            out.error_string = (f"{names[i]} is {err[i]:.4f} rad from the desired position "
                                f"(path tolerance {pl['path'][i]:.4f}) at t={t:.2f} s")
            self.plan = None
            return out
        if t < pl["t"][-1] + pl["goal_time"]:
            return out
        end_err = np.abs(pl["Q"][-1] - actual)
        gviol = (pl["goal"] > 0) & (end_err > pl["goal"])
        vmax = max(abs(v.get(n, 0.0)) for n in names)
        if np.any(gviol):
            i = int(np.flatnonzero(gviol)[0])
            out.state, out.error_code = "aborted", GOAL_TOLERANCE_VIOLATED
            out.error_string = (f"{names[i]} ended {end_err[i]:.4f} rad from the goal (goal tolerance "
                                f"{pl['goal'][i]:.4f}) {pl['goal_time']:.2f} s after the end")
        elif self.stopped_velocity > 0 and vmax > self.stopped_velocity:
            out.state, out.error_code = "aborted", GOAL_TOLERANCE_VIOLATED
            out.error_string = (f"still moving at {vmax:.3f} rad/s (stopped velocity tolerance "
                                f"{self.stopped_velocity:.3f}) at the end")
        else:
            out.state = "succeeded"
            out.error_string = (f"executed {len(pl['t'])} points over {pl['t'][-1]:.2f} s; "
                                f"final error {end_err.max():.4f} rad")
        self.plan = None
        return out

    def cancel(self):
        self.plan = None

    @property
    def active(self) -> bool:
        return self.plan is not None


def feedback_msg(names, out: Outcome, stamp):
    """FollowJointTrajectoryFeedback of one ``Outcome``."""
    import rospy
    fb = FollowJointTrajectoryFeedback()
    fb.header.stamp = stamp
    fb.joint_names = list(names)
    d = rospy.Duration.from_sec(max(out.t, 0.0))
    fb.desired.positions, fb.desired.time_from_start = list(map(float, out.desired)), d
    fb.actual.positions, fb.actual.time_from_start = list(map(float, out.actual)), d
    fb.error.positions, fb.error.time_from_start = list(map(float, out.desired - out.actual)), d
    return fb


class JointTrajectoryActionServer:
    """The core on actionlib for a node whose main loop owns the robot.

    ``robot`` gives ``time()``, ``joint_positions()``, ``joint_velocities()``,
    ``check(names, t, Q)`` (ValueError when the robot cannot follow),
    ``start(names, t, Q)``, ``stop(names)`` (hold where the joints are) and
    ``busy()`` (another motion owns the arm). Goals arrive in actionlib's
    thread and are handed to the loop through ``submit`` (a callable that runs
    a function in the loop); ``tick()`` runs in the loop."""

    def __init__(self, name: str, joint_names, robot, submit, feedback_rate: float = 50.0, **tolerances):
        import actionlib
        from tradedctl.msg import FollowJointTrajectoryAction
        self.core = FollowJointTrajectoryCore(joint_names, **tolerances)
        self.robot = robot
        self.submit = submit
        self.period = 1.0 / feedback_rate
        self._next_fb = 0.0
        self._started = False
        self.server = actionlib.SimpleActionServer(name, FollowJointTrajectoryAction, auto_start=False)
        self.server.register_goal_callback(self._on_goal)
        self.server.register_preempt_callback(lambda: None)   # tick() sees is_preempt_requested
        self.server.start()

    def _result(self, code, text):
        return FollowJointTrajectoryResult(error_code=code, error_string=text)

    def _on_goal(self):
        goal = self.server.accept_new_goal()   # a goal already running is preempted by actionlib
        self.submit(lambda: self._begin(goal))

    def _begin(self, goal):
        if self._started:                      # the arm was following the previous goal: stop it
            self.robot.stop(self.core.plan["names"] if self.core.plan else [])
            self._started = False
        self.core.cancel()
        if self.robot.busy():
            self.server.set_aborted(self._result(INVALID_GOAL, "busy: /sim/execute_trajectory owns the arm"),
                                    "busy")
            return
        q = self.robot.joint_positions()
        code, text = self.core.accept(goal, self.robot.time(), q, validate=self.robot.check)
        if code != SUCCESSFUL:
            self.server.set_aborted(self._result(code, text), text)

    def abort_for_reset(self):
        """The world is being reset: the running goal (if any) is aborted."""
        if self.core.active and self.server.is_active():
            self.server.set_aborted(self._result(INVALID_GOAL, "aborted by /sim/reset"), "reset")
        self.core.cancel()
        self._started = False

    def tick(self):
        import rospy
        if not self.core.active or not self.server.is_active():
            if self.core.active:               # actionlib dropped it (e.g. a newer goal is coming)
                self.core.cancel()
            return
        names = self.core.plan["names"]
        now = self.robot.time()
        if self.server.is_preempt_requested():
            self.robot.stop(names)
            self._started = False
            self.core.cancel()
            self.server.set_preempted(self._result(SUCCESSFUL, "preempted: the arm stopped"), "preempted")
            return
        if not self._started and now >= self.core.start_time:
            pl = self.core.plan
            self.robot.start(names, pl["t"], pl["Q"])
            self._started = True
        out = self.core.update(now, self.robot.joint_positions(), self.robot.joint_velocities())
        if out.state == "active":
            if now >= self._next_fb:
                self._next_fb = now + self.period
                self.server.publish_feedback(feedback_msg(names, out, rospy.Time.from_sec(now)))
            return
        self.server.publish_feedback(feedback_msg(names, out, rospy.Time.from_sec(now)))
        self._started = False
        if out.state == "succeeded":
            self.server.set_succeeded(self._result(SUCCESSFUL, out.error_string), out.error_string)
        else:
            self.robot.stop(names)
            self.server.set_aborted(self._result(out.error_code, out.error_string), out.error_string)
