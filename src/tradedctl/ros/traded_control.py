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
services whose last call did not answer and the nodes that are down.
Result file: strict JSON (``null`` for a value that is not a number).

Who is alive (issue 15): a monitor thread pings every node of ``~watch_nodes``
(the master's ``lookupNode``, then the node's own ``getPid``, each with a
timeout: a refused connection is a dead process, a changed pid a restart)
and judges the freshness of ``/intent`` (while the user demonstrates and the
hand is in view), the tracker's ``objects_state`` and ``track_status`` (while
it tracks something) and ``/joint_states``, all through
``tradedctl.health.Liveness``. Its verdict goes to the supervisor (phase
``recovering``, the dead node named) and to the pick machine (the
``Recovery`` port: interrupted steps wait and are retried). A tracker that
restarted (another pid) is given the objects still on the table again; one
alive but silent is only reported (it may be rejecting bad frames).
"""
from __future__ import annotations

import json
import socket
import threading
import time
import xmlrpc.client
from dataclasses import asdict

import numpy as np
import rospy
from std_srvs.srv import SetBool

from tradedctl.control.episode import new_timeline, record
from tradedctl.control.pick import TradedControl
from tradedctl.control.ports import Found, Gripper, IntentEstimate, Plan
from tradedctl.control.supervisor import RECOVERING, Phase, Supervisor
from tradedctl.health import Liveness
from tradedctl.scene.catalogue import OBJECT_NAMES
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
    "watch_nodes": ["/intent", "/planner", "/object_initializer"], "joint_states_topic": "/joint_states",
    "ping_period": 0.3, "ping_timeout": 2.0, "objects_max_age": 3.0, "intent_max_age": 1.5,
    "joint_states_max_age": 3.0, "resume_timeout": 120.0, "fault_grace": 2.0,
}


class _Transport(xmlrpc.client.Transport):
    """XML-RPC with a timeout (a hung node must not hang the monitor)."""

    def __init__(self, timeout: float):
        super().__init__()
        self.timeout = timeout

    def make_connection(self, host):
        conn = super().make_connection(host)
        conn.timeout = self.timeout
        return conn


def ping(master_uri: str, caller: str, node: str, timeout: float):
    """('ok', pid) | ('refused', why) | ('timeout', why): is ``node`` alive now?"""
    try:
        code, msg, uri = xmlrpc.client.ServerProxy(master_uri, transport=_Transport(timeout)).lookupNode(caller, node)
        if code != 1:
            return "refused", "not registered with the master"
        code, msg, pid = xmlrpc.client.ServerProxy(uri, transport=_Transport(timeout)).getPid(caller)
        return ("ok", int(pid)) if code == 1 else ("refused", msg)
    except (socket.timeout, TimeoutError):
        return "timeout", f"no answer to a ping within {timeout:g} s"
    except ConnectionRefusedError:
        return "refused", "connection refused: the process is gone"
    except (ConnectionError, OSError) as e:
        return "refused", f"{type(e).__name__}: {e}"
    except Exception as e:     # a malformed answer: count it as no answer
        return "timeout", f"ping failed: {type(e).__name__}"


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

    def retract(self, speed: float = 0.3):
        """To Baxter's ``neutral`` arm pose (the pose an episode starts from) in joint space,
        at most ``speed`` rad/s: a known pose to re-perceive from after a pick is undone. Not
        collision-checked (the planner may be what is down)."""
        from tradedctl.ros.planning import trajectory_msg
        from tradedctl.scene import baxter
        names = baxter.arm_joint_names("right")
        q = self.joints() if self.joints is not None else {}
        if any(n not in q for n in names):
            return False, "no joint state to retract from"
        cur = np.array([q[n] for n in names])
        goal = baxter.named_pose("neutral", "right")
        # a smooth (cosine) profile, sampled densely with its velocities, so the robot follows it
        # within the action's path tolerance; peak speed ``speed`` rad/s on the joint moving most
        dur = float(max(2.0, np.pi / 2 * np.max(np.abs(goal - cur)) / speed))
        t = np.linspace(0.0, dur, 40)
        s = (1 - np.cos(np.pi * t / dur)) / 2
        ds = np.pi / (2 * dur) * np.sin(np.pi * t / dur)
        traj = trajectory_msg(names, t, cur + s[:, None] * (goal - cur), ds[:, None] * (goal - cur)[None, :])
        return self.execute(Plan(True, "retract", 0.0, traj, dur))

    def back_out(self, plan: Plan):
        """The plan's JointTrajectory backwards: points in reverse order, times mirrored,
        velocities negated (its end is where the arm is)."""
        from tradedctl.ros.planning import trajectory_msg
        tr = plan.trajectory
        if tr is None or not tr.points:
            return False, "no trajectory to back out along"
        pts = tr.points[::-1]
        T = tr.points[-1].time_from_start.to_sec()
        vel = [[-v for v in p.velocities] for p in pts] if all(p.velocities for p in pts) else None
        back = trajectory_msg(tr.joint_names, [T - p.time_from_start.to_sec() for p in pts],
                              [p.positions for p in pts], vel)
        return self.execute(Plan(True, "back out", 0.0, back, T))

    joints = None      # () -> {joint: position}, set by the node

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
        self.tracking = True     # the tracker is expected to publish (auto_start tracks the layout)
        self.on_track = lambda names: None     # told after each successful track_objects

    def on_objects(self, msg):
        with self._lock:
            self.msg = msg

    def wait_ready(self, timeout: float) -> bool:
        """Until the tracker publishes estimates again (after a track_objects), at most ``timeout`` s."""
        end = time.monotonic() + timeout
        while not self.ready() and time.monotonic() < end and not rospy.is_shutdown():
            time.sleep(0.05)
        return self.ready()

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
            self.tracking = bool(names)
            self.on_track(names)
        return err


class RosClock:
    def now(self) -> float:
        return rospy.get_time()


class RosRecovery:
    """The pick machine's Recovery port: the monitor's verdict, and time passing."""

    def __init__(self, node):
        self.node = node

    def down(self) -> dict:
        return self.node.down_now()

    def dead(self) -> dict:
        with self.node.live_lock:
            return {n: w for n, w in self.node.live.dead().items() if n in self.node._down}

    def wait(self, seconds: float) -> None:
        time.sleep(seconds)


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
        self.robot = RosRobot(self.call, P["execute_service"], P["gripper_service"], float(P["execute_margin"]),
                              P["execute_action"])
        self.robot.joints = self.joints_now
        self._joints, self._joints_lock = {}, threading.Lock()
        self.tracker_node = "/" + P["tracker_ns"].strip("/")
        self.objects_topic = P["objects_topic"] or self.tracker_node + "/objects_state"
        self.live = Liveness()
        self.live_lock = threading.Lock()
        self._down = {}
        self._seen_ready = False
        for n in list(P["watch_nodes"]) + [self.tracker_node]:
            self.live.depend(n.strip("/"))
        tracker = self.tracker_node.strip("/")
        self.live.watch(self.objects_topic, tracker, float(P["objects_max_age"]))
        self.live.watch(self.tracker_node + "/track_status", tracker, float(P["objects_max_age"]))
        self.live.watch("/intent", "intent", float(P["intent_max_age"]), needs="hand present")
        self.live.watch(P["joint_states_topic"], "sim", float(P["joint_states_max_age"]))
        self.live.answered("sim", 0.0)       # the sim is required: it is not pinged (its topic is watched)
        self.live.enable("/intent", False)
        for t in (self.objects_topic, self.tracker_node + "/track_status"):
            self.live.enable(t, False)      # expected from the first estimates on (auto_start takes a while)
        self._objects_seen = False
        self.perception.on_track = self._on_track
        self.tc = TradedControl(
            Supervisor(mode=P["mode"], n_picks=int(P["n_picks"]), hand_timeout=float(P["hand_timeout"])),
            self.perception,
            RosPlanner(self.call, P["planner_service"]), self.robot,
            RosClock(), lock=self.lock, log=lambda s: rospy.loginfo("traded_control: %s", s),
            recovery=RosRecovery(self), resume_timeout=float(P["resume_timeout"]),
            fault_grace=float(P["fault_grace"]),
            needs={"plan": {"planner", tracker}, "find": {"object_initializer"}, "track": {tracker}})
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
        self.last_hand_present = None
        self._resyncing = False

    # -- who is alive ------------------------------------------------------------
    def joints_now(self) -> dict:
        with self._joints_lock:
            return dict(self._joints)

    def on_joints(self, msg):
        self.tick(self.P["joint_states_topic"])
        if len(msg.name) == len(msg.position):
            with self._joints_lock:
                self._joints.update(zip(msg.name, map(float, msg.position)))

    def on_objects(self, msg):
        self.diag.tick("objects")
        if not self._objects_seen:
            self._objects_seen = True
            self._on_track([o.name for o in msg.objects_state])
        self.tick(self.objects_topic)
        self.perception.on_objects(msg)
        self.tc.remember(o.name for o in msg.objects_state if o.name in OBJECT_NAMES)

    def tick(self, topic: str):
        with self.live_lock:
            self.live.tick(topic, rospy.get_time())

    def _on_track(self, names):
        with self.live_lock:
            for t in (self.objects_topic, self.tracker_node + "/track_status"):
                self.live.enable(t, bool(names), restart=True)

    def down_now(self) -> dict:
        with self.live_lock:
            return dict(self._down)

    def monitor(self):
        """The monitor thread: ping the watched nodes, judge the watched topics, tell the
        supervisor, give a restarted tracker its objects (module docstring)."""
        import rosgraph
        master, me = rosgraph.get_master_uri(), rospy.get_name()
        period, timeout = float(self.P["ping_period"]), float(self.P["ping_timeout"])
        while not rospy.is_shutdown():
            t0 = time.monotonic()
            for node in sorted(self.live.nodes):
                if node == "sim":
                    continue
                kind, v = ping(master, me, "/" + node, timeout)
                with self.live_lock:
                    now = rospy.get_time()
                    if kind == "ok":
                        self.live.answered(node, now, v)
                    elif kind == "refused":
                        self.live.refused(node, now, v)
                    else:
                        self.live.no_answer(node, now, v)
            self.check_health()
            time.sleep(max(0.0, period - (time.monotonic() - t0)))

    def check_health(self):
        now = rospy.get_time()
        with self.lock:
            demo = self.sv.phase == Phase.DEMONSTRATING
            done = self.sv.phase == Phase.DONE
        with self.live_lock:
            self.live.enable("/intent", demo)
            down = self.live.down(now)
            restarted = self.live.restarts()
        if not self._seen_ready:       # start-up: nodes not started yet are not faults
            self._seen_ready = self.perception.ready()
            down = {n: w for n, w in down.items() if "not started yet" not in w}
        with self.live_lock:
            self._down = down
        changed = False
        with self.lock:
            if down != self.sv.down and not done:
                self.sv.health(now, down)
                changed = True
        tracker = self.tracker_node.strip("/")
        if tracker in restarted and not done:
            rospy.logwarn("traded_control: %s restarted (empty): finding and tracking the objects again",
                          self.tracker_node)
            self.tc.resync_needed = True
        # a tracker alive but silent is not re-initialised: it may be rejecting bad frames (the
        # probe's), and tracking it anew from what a find sees could drop objects it still tracks
        if (self.tc.resync_needed and not self.tc.busy and not self._resyncing and not done
                and not self.tc._needed_dead()):
            self._resyncing = True
            threading.Thread(target=self._resync, daemon=True).start()
        if changed:
            self.publish_status()

    def _resync(self):
        try:
            self.tc.resync()
        except Exception as e:
            rospy.logerr("traded_control: resync raised %s", e)
        finally:
            self._resyncing = False
        self.publish_status()

    # -- inputs ----------------------------------------------------------------
    def on_hand(self, msg):
        self.diag.tick("hand")
        if msg.is_present:
            self.tick("hand present")
            self.last_hand_present = rospy.get_time()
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
        self.tick("/intent")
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
            hand = self.last_hand_present
            lost = (self.sv.phase == Phase.DEMONSTRATING and since is not None
                    and now - since >= self.sv.hand_timeout
                    # no intent while hand frames with a hand keep coming is the intent node's fault
                    and (hand is None or now - hand >= self.sv.hand_timeout))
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
            phase = self.sv.display_phase
            if self.sv.phase == Phase.DONE and not self.written:
                phase = Phase.EXECUTING.value      # 'done' only once the result is written
            if phase == Phase.WAITING.value and (not self.perception.ready() or self.tc.resync_needed):
                phase = "initialising"             # no perceived objects yet: not ready for the user
            down = dict(self.sv.down)
            message = self._message
            if phase == RECOVERING:
                message = "recovering: " + "; ".join(down[n] for n in sorted(down)) + \
                    (f" (pick: {self.tc.stage})" if self.tc.stage else "") + f" | {self._message}"
            return status_msg(self.sv, phase, message, set(self.call.unavailable) | set(down), rospy.Time.now())

    def publish_status(self):
        self.status_pub.publish(self.status())

    def result(self) -> dict:
        with self.lock:
            s = self.sv.summary()
            s.update(mode=self.sv.mode.value, order=[p.object_name for p in self.sv.picks],
                     user_order=[p.true_object for p in self.sv.picks],
                     picks_ok=[bool(p.success) for p in self.sv.picks])
            return strict_json({"summary": s, "user": self.P["user"], "seed": self.P["seed"], "log": self.sv.log,
                                "picks": [asdict(p) for p in self.sv.picks], "timeline": self.timeline,
                                "interrupted": [asdict(p) for p in self.sv.interrupted]})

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
