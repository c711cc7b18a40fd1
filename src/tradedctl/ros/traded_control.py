"""ROS side of traded control: the pick ports (``control/ports.py``) over
topics and services, and the ``traded_control`` node's core.

Ports: the planner is ``/planner/plan`` (PlanGrasp, ``execute: false``); the
robot is Baxter's FollowJointTrajectory action ``execute_action`` (or, with
it empty, ``/sim/execute_trajectory``) and ``/sim/set_gripper``; perception is
the tracker's ``objects_state`` (read), ``/object_initializer/find_objects``
and ``<tracker>/track_objects``. Every call has a timeout (a trajectory's: its
duration plus ``execute_margin``), and none is made while the node's lock is
held: the pick runs in a worker thread through ``TradedControl.run_pick``,
which takes the lock only to update the supervisor.

Intent: ``/intent``; the goal is its ``goal_identified`` (the intent node's
goal rule, config/intent.yaml), restricted to the objects not yet picked
(``control.pick.restrict``); an estimate stamped before the demonstration's
start key (a lagging intent node) is skipped.

Status: ``/traded_control/status`` (TradedControlStatus, latched). ``message``
holds the supervisor's log lines of the last event; ``unavailable`` the
services whose last call did not answer. Result file: strict JSON (``null``
for a value that is not a number).
"""
from __future__ import annotations

import json
import threading
from dataclasses import asdict

import numpy as np
import rospy
from std_srvs.srv import SetBool

from tradedctl.control.episode import new_timeline, record
from tradedctl.control.pick import TradedControl
from tradedctl.control.ports import Found, Gripper, IntentEstimate, Plan
from tradedctl.control.supervisor import Phase, Supervisor
from tradedctl.msg import TradedControlStatus
from tradedctl.params import check_params, strict_json
from tradedctl.ros.calls import Caller
from tradedctl.ros.frames import TfFrames
from tradedctl.ros.planning import objects_state_to_poses
from tradedctl.srv import ExecuteTrajectory, FindObjects, PlanGrasp, RunMultiObjectTracker

#: The node's parameters and their defaults; any other private parameter is an error.
PARAMS = {
    "mode": "early", "n_picks": 3, "hand_timeout": 1.0,
    "key_topic": "/hand_replay/key", "hand_topic": "/hand", "objects_topic": "",
    "planner_service": "/planner/plan", "execute_service": "/sim/execute_trajectory",
    "execute_action": "/robot/limb/right/follow_joint_trajectory",
    "gripper_service": "/sim/set_gripper", "find_objects_service": "/object_initializer/find_objects",
    "tracker_ns": "/particle_tracker", "service_timeout": 30.0, "execute_margin": 30.0,
    "result_file": "", "exit_when_done": False, "user": "", "seed": "",
}


#: s: an /intent stamped this long before the demonstration's start key is the last
#: demonstration's (a lagging intent node), never this one's goal.
STALE_INTENT = 0.25


class RosPlanner:
    def __init__(self, call: Caller, service: str):
        self.call, self.service = call, service

    def plan(self, object_name, direction, motion) -> Plan:
        r, err = self.call(self.service, PlanGrasp, object_name, direction, motion, False)
        if err or not len(r.trajectory.points):
            return Plan(False, err or "empty trajectory", float(r.planning_time) if r is not None else 0.0)
        return Plan(True, r.message, float(r.planning_time), r.trajectory,
                    r.trajectory.points[-1].time_from_start.to_sec())


class RosRobot:
    """Arm motions through Baxter's FollowJointTrajectory action ``execute_action`` (the sim's
    or a real robot's), or, with an empty action name, through ``execute_service``."""

    def __init__(self, call: Caller, execute_service: str, gripper_service: str, margin: float = 30.0,
                 execute_action: str = ""):
        self.call, self.exec_name, self.grip_name, self.margin = call, execute_service, gripper_service, margin
        self.action = None
        if execute_action:
            from tradedctl.ros.trajectory_client import ActionExecutor
            self.action = ActionExecutor(execute_action, result_margin=margin)

    def execute(self, plan: Plan):
        if self.action is not None:
            return self.action.run(plan.trajectory)
        r, err = self.call(self.exec_name, ExecuteTrajectory, plan.trajectory,
                           timeout=plan.duration + self.margin)
        return not err, err or r.message

    def gripper(self, closed: bool) -> Gripper:
        r, err = self.call(self.grip_name, SetBool, bool(closed))
        if err:
            return Gripper(False, err)
        holding = None
        if closed:      # the sim's answer: "right gripper closed, holding cup" / ", nothing grasped"
            holding = False if "nothing grasped" in r.message else (True if "holding" in r.message else None)
        return Gripper(True, r.message, holding)


class RosPerception:
    """The tracker's ObjectsState (kept by ``on_objects``), find_objects, track_objects."""

    def __init__(self, call: Caller, find_service: str, tracker_ns: str):
        self.call, self.find_name = call, find_service
        self.track_name = tracker_ns.rstrip("/") + "/track_objects"
        self.frames = TfFrames(node="traded_control")
        self.msg = None
        self._found = {}         # name -> ObjectState of the last find
        self._lock = threading.Lock()

    def on_objects(self, msg):
        with self._lock:
            self.msg = msg

    def ready(self) -> bool:
        with self._lock:
            return self.msg is not None and bool(self.msg.objects_state)

    def objects(self) -> dict:
        with self._lock:
            msg = self.msg
        return objects_state_to_poses(msg, self.frames)[0] if msg is not None else {}

    def find(self, names) -> Found:
        r, err = self.call(self.find_name, FindObjects, list(names))
        if r is None:
            self._found = {}
            return Found({}, err)
        fake = type("M", (), {"objects_state": list(r.found_objects)})
        self._found = {o.name: o for o in r.found_objects}
        return Found(objects_state_to_poses(fake, self.frames)[0], err)

    def track(self, names) -> str:
        if not names:
            return ""
        with self._lock:
            current = {o.name: o for o in (self.msg.objects_state if self.msg is not None else [])}
        objs = [self._found.get(n, current.get(n)) for n in names]
        missing = [n for n, o in zip(names, objs) if o is None]
        if missing:
            return f"no pose to track {', '.join(missing)} from"
        _, err = self.call(self.track_name, RunMultiObjectTracker, objs)
        if not err:
            with self._lock:
                self.msg = None       # wait for the restarted tracker's own estimates
        return err


class RosClock:
    def now(self) -> float:
        return rospy.get_time()


def status_msg(sv: Supervisor, phase: str, message: str, unavailable, stamp=None) -> TradedControlStatus:
    p = sv.picks[-1] if sv.picks else None
    m = TradedControlStatus(mode=sv.mode.value, phase=phase, pick=p.index if p else 0, picks_total=sv.n_picks,
                            object_name=(p.object_name or "") if p else "", direction=(p.direction or "") if p else "",
                            message=message, unavailable=sorted(unavailable))
    if stamp is not None:
        m.header.stamp = stamp
    return m


class TradedControlNode:
    """The node: subscribers and a timer feed ``TradedControl``; picks run in a worker."""

    def __init__(self, params: dict):
        P = check_params(params, PARAMS, "traded_control")
        self.P = P
        self.lock = threading.RLock()
        from tradedctl.ros.health import NodeDiagnostics
        self.diag = NodeDiagnostics()
        self.diag.expect_input("intent", required=False)       # only while the user demonstrates
        self.diag.expect_input("objects", max_age=5.0)
        self.diag.expect_input("hand", required=False)
        self.call = Caller(float(P["service_timeout"]), health=self.diag)
        self.perception = RosPerception(self.call, P["find_objects_service"], P["tracker_ns"])
        self.tc = TradedControl(
            Supervisor(mode=P["mode"], n_picks=int(P["n_picks"]), hand_timeout=float(P["hand_timeout"])),
            self.perception,
            RosPlanner(self.call, P["planner_service"]),
            RosRobot(self.call, P["execute_service"], P["gripper_service"], float(P["execute_margin"]),
                     P["execute_action"]),
            RosClock(), lock=self.lock, log=lambda s: rospy.loginfo("traded_control: %s", s))
        self.sv = self.tc.sv
        self.timeline = new_timeline()
        self.speed = None
        self.in_demo = False
        self.demo_start = None     # when the demonstration began: older /intent belongs to the last one
        self.last_intent = None
        self.finished = False      # the result is being (or has been) written
        self.written = False       # ... and is written: only now the status says 'done'
        self._logged = 0
        self._message = ""

    # -- inputs ----------------------------------------------------------------
    def on_hand(self, msg):
        self.diag.tick("hand")
        v = np.asarray(msg.palm_velocity, dtype=float)
        self.speed = float(np.linalg.norm(v)) if msg.is_present and v.size == 3 and np.all(np.isfinite(v)) else None

    def on_key(self, data: str):
        parts = data.split()
        now = rospy.get_time()
        cmd = None
        if parts and parts[0] == "start":
            with self.lock:
                self.in_demo = True
                self.demo_start = now
                self.last_intent = now
            self.tc.demo_started(now, *(parts[1:3] if len(parts) >= 3 else (None, None)))
        elif parts and parts[0] == "end":
            with self.lock:
                self.in_demo = False
                record(self.timeline, None, None)
            cmd = self.tc.demo_ended(now)
        else:
            rospy.logwarn_throttle(5, "traded_control: unknown key %r", data)
            return
        self.dispatch(cmd)
        self.step()

    def on_intent(self, msg):
        self.diag.tick("intent")
        now = rospy.get_time()
        with self.lock:
            if self.in_demo:
                record(self.timeline, now, self.speed, msg.object_names, msg.object_probabilities,
                       msg.direction_probabilities)
            if self.sv.phase != Phase.DEMONSTRATING:
                return
            stamp = msg.header.stamp.to_sec()
            if stamp and self.demo_start is not None and stamp < self.demo_start - STALE_INTENT:
                self.diag.count("intent of the last demonstration skipped")
                return             # a lagging intent node's estimate of the demonstration before
            try:
                cmd = self.tc.intent(now, IntentEstimate.of(msg))
            except ValueError as e:
                rospy.logwarn_throttle(5, "traded_control: intent skipped: %s", e)
                self.diag.error(f"intent skipped: {e}")
                return
            self.last_intent = now
        self.dispatch(cmd)
        if cmd is not None:
            self.step()

    def on_timer(self):
        now = rospy.get_time()
        with self.lock:
            since = self.last_intent
            lost = (self.sv.phase == Phase.DEMONSTRATING and since is not None
                    and now - since >= self.sv.hand_timeout)
        if lost:                            # no intent: the hand is gone
            self.tc.hand_absent(since, now)
        self.step()

    # -- the robot -----------------------------------------------------------------
    def dispatch(self, cmd):
        if cmd is None:
            return
        rospy.loginfo("traded_control: decided %s/%s (pick %d)", cmd.object_name, cmd.direction, cmd.pick_index)
        threading.Thread(target=self._pick, args=(cmd,), daemon=True).start()

    def _pick(self, cmd):
        try:
            self.tc.run_pick(cmd)
        except Exception as e:      # never leave the supervisor waiting on a dead worker
            rospy.logerr("traded_control: pick %d raised %s", cmd.pick_index, e)
            with self.lock:
                self.sv.plan_finished(rospy.get_time(), False, f"internal error: {e}")
                self.sv.execution_finished(rospy.get_time(), False, f"internal error: {e}")
        self.step()

    # -- output ----------------------------------------------------------------------
    def step(self):
        """Publish the status; write the result once the episode is done."""
        with self.lock:
            done = self.sv.phase == Phase.DONE and not self.finished
            if done:
                self.finished = True
        if done:
            self.finish()
            with self.lock:
                self.written = True
        self.publish_status()
        if done and self.P["exit_when_done"]:
            rospy.signal_shutdown("episode done")

    def status(self) -> TradedControlStatus:
        with self.lock:
            new = self.sv.log[self._logged:]
            self._logged = len(self.sv.log)
            for line in new:
                rospy.loginfo("traded_control: %s", line)
            if new:
                self._message = "; ".join(new)
            phase = self.sv.phase.value
            if self.sv.phase == Phase.DONE and not self.written:
                phase = Phase.EXECUTING.value      # 'done' only once the result is written
            if phase == Phase.WAITING.value and not self.perception.ready():
                phase = "initialising"             # no perceived objects yet: not ready for the user
            return status_msg(self.sv, phase, self._message, self.call.unavailable, rospy.Time.now())

    def publish_status(self):
        self.status_pub.publish(self.status())

    def result(self) -> dict:
        with self.lock:
            s = self.sv.summary()
            s.update(mode=self.sv.mode.value, order=[p.object_name for p in self.sv.picks],
                     user_order=[p.true_object for p in self.sv.picks],
                     picks_ok=[bool(p.success) for p in self.sv.picks])
            return strict_json({"summary": s, "user": self.P["user"], "seed": self.P["seed"], "log": self.sv.log,
                                "picks": [asdict(p) for p in self.sv.picks], "timeline": self.timeline})

    def finish(self):
        d = self.result()
        s = d["summary"]
        rospy.loginfo("traded_control: episode done: %s", json.dumps(s))
        f = lambda k: float("nan") if s[k] is None else s[k]
        print("TABLE III row (%s mode): time until execution %.2f s, episode duration %.2f s, "
              "object prediction %.2f, direction prediction %.2f, picks failed %d/%d"
              % (s["mode"], f("until_execution"), f("duration"), f("object_accuracy"),
                 f("direction_accuracy"), s["failed"], s["picks"]), flush=True)
        if self.P["result_file"]:
            with open(self.P["result_file"], "w") as fh:
                json.dump(d, fh, allow_nan=False)
