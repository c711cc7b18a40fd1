"""The bad-call and bad-frame probe of ``python -m tradedctl.experiments.probe``
(issue 15): a hostile but fair user of a running system (``launch/probe.launch``:
sim, object_initializer, particle and gaussian trackers, intent, planner,
traded_control; no user).

Each case is one bad call (a service request, an action goal) or a burst of
bad messages on a topic. For each it records the answer (``success`` and
``message``, or the exception), whether the call hung (no answer within
``HANG_S`` wall s), whether any node died or restarted (pings: a refused
connection, or a pid that changed, a crash hidden by respawn; a ping that
timed out is not counted), and, for a call that was refused,
whether the state it was refused from changed: the arm's, the head's and
the gripper's joints (``/joint_states``), the sim objects' poses, and the
trackers' tracked objects (``track_status`` names). Writes ``~out`` (JSON).
"""
from __future__ import annotations

import json
import math
import sys
import threading
import time

import numpy as np
import rospy
from geometry_msgs.msg import Pose, PoseStamped
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tradedctl.msg import Hand, Intent, ObjectOri, ObjectState, ObjectsState, TrackStatus
from tradedctl.ros.traded_control import ping
from tradedctl.scene import baxter
from tradedctl.srv import (ExecuteTrajectory, FindObjects, PlanGrasp, RunMultiObjectTracker, RunObjectTracker,
                           SetObjectPose)

HANG_S = 20.0
EXEC_HANG_S = 180.0     # a call that moves the arm (sim time may run at a tenth of real time here)
NODES = ["sim", "object_initializer", "particle_tracker", "gaussian_tracker", "intent", "planner", "traded_control"]
ARM = baxter.arm_joint_names("right")
TRACKERS = ("particle_tracker", "gaussian_tracker")


class Snapshot:
    def __init__(self):
        self.joints, self.objects, self.tracked = {}, {}, {t: None for t in TRACKERS}
        self.lock = threading.Lock()
        rospy.Subscriber("/joint_states", JointState, self._j, queue_size=2)
        rospy.Subscriber("/sim/objects_state_base", ObjectsState, self._o, queue_size=2)
        for t in TRACKERS:
            rospy.Subscriber(f"/{t}/track_status", TrackStatus, self._t, callback_args=t, queue_size=2)

    def _j(self, m):
        with self.lock:
            self.joints.update(zip(m.name, m.position))

    def _o(self, m):
        with self.lock:
            self.objects = {o.name: (o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z)
                            for o in m.objects_state}

    def _t(self, m, t):
        with self.lock:
            self.tracked[t] = tuple(sorted(m.names))

    def take(self, settle: float = 60.0):
        """The state, once the arm has been still for 1 s (at most ``settle`` s)."""
        end = time.time() + settle
        time.sleep(0.3)
        while time.time() < end:
            with self.lock:
                a = dict(self.joints)
            time.sleep(1.0)
            with self.lock:
                b = dict(self.joints)
            if all(abs(b.get(n, 0.0) - v) < 1e-3 for n, v in a.items()):
                break
        with self.lock:
            return {"joints": dict(self.joints), "objects": dict(self.objects), "tracked": dict(self.tracked)}


def changed(a, b) -> list:
    out = []
    for n, v in a["joints"].items():
        if n in b["joints"] and abs(b["joints"][n] - v) > 2e-3:
            out.append(f"joint {n} {v:.3f} -> {b['joints'][n]:.3f}")
    for n, p in a["objects"].items():
        q = b["objects"].get(n)
        if q is None or max(abs(x - y) for x, y in zip(p, q)) > 5e-3:
            out.append(f"object {n} moved")
    for t, names in a["tracked"].items():
        if names is not None and b["tracked"].get(t) is not None and b["tracked"][t] != names:
            out.append(f"{t} tracks {b['tracked'][t]} (was {names})")
    return out


def call(name, srv, *args, timeout=HANG_S):
    box = {}

    def run():
        try:
            rospy.wait_for_service(name, timeout=5.0)
            box["r"] = rospy.ServiceProxy(name, srv)(*args)
        except Exception as e:  # noqa: BLE001
            box["e"] = f"{type(e).__name__}: {e}"
    th = threading.Thread(target=run, daemon=True)
    t0 = time.monotonic()
    th.start()
    th.join(timeout)
    dt = time.monotonic() - t0
    if th.is_alive():
        return {"hang": True, "answer": f"no answer within {timeout:.0f} s", "refused": True, "s": dt}
    if "e" in box:
        return {"hang": False, "answer": box["e"][:300], "refused": True, "s": dt}
    r = box["r"]
    ok = bool(getattr(r, "success", True))
    return {"hang": False, "answer": f"success={ok}: {getattr(r, 'message', '')}"[:300], "refused": not ok, "s": dt}


# -- builders --------------------------------------------------------------------
def traj(names, times, positions, vel=None):
    m = JointTrajectory(joint_names=list(names))
    for k, (t, q) in enumerate(zip(times, positions)):
        p = JointTrajectoryPoint(positions=list(q))
        if vel is not None:
            p.velocities = list(vel[k])
        p.time_from_start = rospy.Duration.from_sec(t) if math.isfinite(t) and t < 1e8 else rospy.Duration(int(1e8))
        m.points.append(p)
    return m


def obj_state(name="cup", mesh="cup.obj", frame="head_camera", pos=(0.0, 0.0, 1.0), quat=(0, 0, 0, 1)):
    s = ObjectState(name=name, ori=ObjectOri(package="tradedctl", directory="meshes", name=mesh))
    s.pose = PoseStamped()
    s.pose.header.frame_id = frame
    s.pose.pose.position.x, s.pose.pose.position.y, s.pose.pose.position.z = pos
    (s.pose.pose.orientation.x, s.pose.pose.orientation.y, s.pose.pose.orientation.z,
     s.pose.pose.orientation.w) = quat
    return s


def depth_img(h=480, w=640, enc="32FC1", fill=1.0, data=None, bigendian=0, step=None, frame="head_camera"):
    m = Image(height=h, width=w, encoding=enc, is_bigendian=bigendian)
    m.header.stamp = rospy.Time.now()
    m.header.frame_id = frame
    bpp = {"32FC1": 4, "16UC1": 2, "rgb8": 3, "8UC1": 1}.get(enc, 4)
    m.step = step if step is not None else w * bpp
    if data is None:
        arr = np.full((h, w), fill, dtype=np.float32 if enc == "32FC1" else np.uint16)
        data = arr.tobytes()
    m.data = data
    return m


def cases(cur):
    """(category, description, kind, fn) of every case; ``cur`` the arm's current joints."""
    q = [cur.get(n, 0.0) for n in ARM]
    q2 = list(np.array(q) + 0.05)
    E = ExecuteTrajectory
    out = []
    add = lambda cat, desc, fn, kind="call": out.append((cat, desc, kind, fn))
    # sim: execute_trajectory
    X = "/sim/execute_trajectory"
    add("sim trajectory", "one point at t = 1e5 s", lambda: call(X, E, traj(ARM, [1e5], [q2])))
    add("sim trajectory", "duration 61 s (cap 60)", lambda: call(X, E, traj(ARM, [61.0], [q2])))
    add("sim trajectory", "no points", lambda: call(X, E, traj(ARM, [], [])))
    add("sim trajectory", "no joint names", lambda: call(X, E, traj([], [1.0], [[]])))
    add("sim trajectory", "unknown joint", lambda: call(X, E, traj(["nope"] + ARM[1:], [1.0], [q2])))
    add("sim trajectory", "duplicate joint", lambda: call(X, E, traj([ARM[0]] * 7, [1.0], [q2])))
    add("sim trajectory", "NaN position", lambda: call(X, E, traj(ARM, [1.0], [[float("nan")] + q2[1:]])))
    add("sim trajectory", "inf position", lambda: call(X, E, traj(ARM, [1.0], [[float("inf")] + q2[1:]])))
    add("sim trajectory", "beyond joint limits (s0 = 10 rad)", lambda: call(X, E, traj(ARM, [1.0], [[10.0] + q2[1:]])))
    add("sim trajectory", "positions shorter than names", lambda: call(X, E, traj(ARM, [1.0], [q2[:3]])))
    add("sim trajectory", "positions longer than names", lambda: call(X, E, traj(ARM, [1.0], [q2 + [0.0]])))
    add("sim trajectory", "times going back", lambda: call(X, E, traj(ARM, [2.0, 1.0], [q2, q])))
    add("sim trajectory", "two points at the same time", lambda: call(X, E, traj(ARM, [1.0, 1.0], [q2, q])))
    add("sim trajectory", "negative time", lambda: call(X, E, traj(ARM, [-1.0], [q2])))
    add("sim trajectory", "head_pan joint", lambda: call(X, E, traj(["head_pan"], [1.0], [[0.5]])))
    add("sim trajectory", "head_pan with the arm", lambda: call(X, E, traj(ARM + ["head_pan"], [1.0], [q2 + [0.5]])))
    add("sim trajectory", "left and right arms mixed with a bad joint",
        lambda: call(X, E, traj(ARM + ["left_nope"], [1.0], [q2 + [0.0]])))
    add("sim trajectory", "velocities of the wrong length",
        lambda: call(X, E, traj(ARM, [1.0], [q2], vel=[[0.0]])))
    add("sim trajectory", "NaN velocity", lambda: call(X, E, traj(ARM, [1.0], [q2], vel=[[float("nan")] * 7])))
    add("sim trajectory", "10000 points", lambda: call(X, E, traj(ARM, list(np.linspace(0.01, 1e5, 10000)),
                                                                   [q2] * 10000)))
    add("sim trajectory", "jump of 3 rad in 1 ms", lambda: call(X, E, traj(ARM, [0.001], [[q[0] + 3.0] + q[1:]])))
    add("sim trajectory", "empty joint name", lambda: call(X, E, traj([""] + ARM[1:], [1.0], [q2])))
    # sim: other services
    add("sim gripper", "set_gripper close then open (valid; not a refusal)",
        lambda: (call("/sim/set_gripper", SetBool, True), call("/sim/set_gripper", SetBool, False))[1], "valid")
    # planner
    P = "/planner/plan"
    for o, d, mo, ex, desc in [("teapot", "top", "grasp", False, "unknown object"),
                               ("", "top", "grasp", False, "empty object name"),
                               ("cup", "left", "grasp", False, "unknown direction"),
                               ("cup", "", "grasp", False, "empty direction"),
                               ("cup", "top", "throw", False, "unknown motion"),
                               ("cup", "top", "", False, "empty motion"),
                               ("x" * 10000, "top", "grasp", False, "10 kB object name"),
                               ("cup\x00", "top", "grasp", False, "NUL in the name"),
                               ("CUP", "top", "grasp", False, "wrong case"),
                               ("cup", "top", "retrieve", False, "retrieve with an empty gripper"),
                               ("cup", "top", "retrieve", True, "retrieve with an empty gripper, execute"),
                               ("teapot", "top", "grasp", True, "unknown object, execute"),
                               ("cup", "left", "grasp", True, "unknown direction, execute"),
                               ("bowl", "top", "throw", True, "unknown motion, execute")]:
        add("planner", desc, lambda o=o, d=d, mo=mo, ex=ex: call(P, PlanGrasp, o, d, mo, ex,
                                                                 timeout=EXEC_HANG_S if ex else HANG_S))
    # object_initializer
    F = "/object_initializer/find_objects"
    for names, desc in [(["cup", "cup"], "duplicate names"), (["teapot"], "unknown name"), ([""], "empty name"),
                        (["cup", "teapot"], "one unknown among known"), (["x" * 5000], "5 kB name"),
                        (["cup"] * 50, "50 names"), (["Cup"], "wrong case"), ([" cup"], "leading space"),
                        (["cup\n"], "newline in name"), (["cup", "cube", "bowl", "jug", "mug", "can", "box", "nope"],
                                                         "eight names, one unknown")]:
        add("find_objects", desc, lambda names=names: call(F, FindObjects, names))
    # trackers
    for t in TRACKERS:
        TO, RO = f"/{t}/track_objects", f"/{t}/run_object_tracker"
        for objs, desc in [([obj_state(mesh="nope.obj", name="nope")], "unknown mesh"),
                           ([obj_state(name="")], "empty name"),
                           ([obj_state(pos=(float("nan"), 0, 1))], "NaN position"),
                           ([obj_state(pos=(float("inf"), 0, 1))], "inf position"),
                           ([obj_state(quat=(0, 0, 0, 0))], "zero quaternion"),
                           ([obj_state(quat=(float("nan"), 0, 0, 1))], "NaN quaternion"),
                           ([obj_state(frame="base_link_nope")], "unknown frame"),
                           ([obj_state(name=f"cup{i}") for i in range(8)], "8 objects (cap 7)"),
                           ([obj_state(name=f"cup{i}") for i in range(100)], "100 objects"),
                           ([obj_state(), obj_state()], "the same name twice"),
                           ([obj_state(mesh="../../etc/passwd")], "mesh path escaping the package"),
                           ([obj_state(pos=(0.0, 0.0, -1.0))], "behind the camera")]:
            add(f"{t} track_objects", desc, lambda TO=TO, objs=objs: call(TO, RunMultiObjectTracker, objs))
        for o, desc in [(obj_state(mesh="nope.obj", name="nope"), "unknown mesh"),
                        (obj_state(pos=(float("nan"), 0, 1)), "NaN position"),
                        (obj_state(quat=(0, 0, 0, 0)), "zero quaternion"),
                        (obj_state(name=""), "empty name")]:
            add(f"{t} run_object_tracker", desc, lambda RO=RO, o=o: call(RO, RunObjectTracker, o))
    # bad frames: depth into both trackers and the initialiser (a burst of 5 each)
    D = rospy.Publisher("/camera/depth/image", Image, queue_size=10)
    CI = rospy.Publisher("/camera/depth/camera_info", CameraInfo, queue_size=10)
    HP = rospy.Publisher("/hand", Hand, queue_size=10)
    IP = rospy.Publisher("/intent", Intent, queue_size=10)
    KP = rospy.Publisher("/hand_replay/key", String, queue_size=10)
    OP = {t: rospy.Publisher(f"/{t}/objects_state", ObjectsState, queue_size=10) for t in ("particle_tracker",)}

    def burst(pub, make, n=5):
        def run():
            for _ in range(n):
                pub.publish(make())
                time.sleep(0.05)
            time.sleep(1.0)
            return {"hang": False, "answer": "published (no answer expected)", "refused": True, "s": 0.0}
        return run
    for desc, make in [
            ("32FC1 data shorter than height x step", lambda: depth_img(data=b"\x00" * 1000)),
            ("height 0", lambda: depth_img(h=0, w=0, data=b"")),
            ("encoding rgb8", lambda: depth_img(enc="rgb8", data=b"\x00" * (480 * 640 * 3))),
            ("encoding nonsense", lambda: depth_img(enc="banana")),
            ("all NaN", lambda: depth_img(fill=float("nan"))),
            ("all inf", lambda: depth_img(fill=float("inf"))),
            ("all 1e30 m", lambda: depth_img(fill=1e30)),
            ("all negative", lambda: depth_img(fill=-1.0)),
            ("all zero", lambda: depth_img(fill=0.0)),
            ("big-endian flag on little-endian data", lambda: depth_img(bigendian=1)),
            ("wrong step", lambda: depth_img(step=17)),
            ("wrong size 100 x 100", lambda: depth_img(h=100, w=100)),
            ("16UC1 all 65535 mm", lambda: depth_img(enc="16UC1", fill=65535)),
            ("unknown frame id", lambda: depth_img(frame="nowhere")),
            ("a depth 0.3 m nearer everywhere (a jump)", lambda: depth_img(fill=0.7))]:
        add("depth frames", desc, burst(D, make), "topic")
    for desc, make in [("K all zero", lambda: CameraInfo(height=480, width=640, K=[0.0] * 9)),
                       ("K with NaN", lambda: CameraInfo(height=480, width=640, K=[float("nan")] * 9)),
                       ("size 0", lambda: CameraInfo(height=0, width=0, K=[500, 0, 320, 0, 500, 240, 0, 0, 1]))]:
        add("camera_info", desc, burst(CI, make), "topic")

    def hand(**kw):
        m = Hand(is_present=True)
        m.header.stamp = rospy.Time.now()
        for k, v in kw.items():
            setattr(m, k, v)
        return m
    from geometry_msgs.msg import Point
    for desc, make in [("NaN palm centre", lambda: hand(palm_center=Point(float("nan"), 0.0, 0.0))),
                       ("palm velocity of length 2", lambda: hand(palm_velocity=[0.0, 0.1])),
                       ("inf velocity", lambda: hand(palm_velocity=[float("inf")] * 3)),
                       ("stamp 0", lambda: Hand(is_present=True)),
                       ("stamp in 2100", lambda: (lambda m: (setattr(m.header, "stamp", rospy.Time(4102444800)), m)[1])(
                           Hand(is_present=True)))]:
        add("hand frames", desc, burst(HP, make), "topic")
    for desc, make in [("names and probabilities of different lengths",
                        lambda: Intent(object_names=["cup", "cube"], object_probabilities=[1.0],
                                       directions=["top"], direction_probabilities=[1.0])),
                       ("NaN probabilities", lambda: Intent(object_names=["cup"], object_probabilities=[float("nan")],
                                                            directions=["top"], direction_probabilities=[1.0])),
                       ("empty lists", lambda: Intent())]:
        add("intent messages", desc, burst(IP, make), "topic")
    for desc, k in [("unknown key", "jump"), ("end without start", "end"), ("empty key", ""),
                    ("start with an unknown object", "start teapot top"), ("10 kB key", "start " + "x" * 10000)]:
        add("key presses", desc, burst(KP, lambda k=k: String(k), n=1), "topic")
    for desc, make in [("pose with NaN", lambda: ObjectsState(objects_state=[obj_state(pos=(float("nan"), 0, 1))])),
                       ("unknown frame", lambda: ObjectsState(objects_state=[obj_state(frame="nowhere")])),
                       ("unknown object", lambda: ObjectsState(objects_state=[obj_state(name="teapot",
                                                                                        mesh="teapot.obj")]))]:
        add("objects_state into planner and intent", desc, burst(OP["particle_tracker"], make), "topic")
    # last: a set_object_pose the sim accepts would move an object for every case after it
    late = lambda cat, desc, fn, kind="call": out.append((cat, desc, kind, fn))
    SP = "/sim/set_object_pose"
    pose = lambda x, y, z, qw=1.0, qx=0.0: Pose(position=type(Pose().position)(x, y, z),
                                                orientation=type(Pose().orientation)(qx, 0, 0, qw))
    late("sim set_object_pose", "unknown object", lambda: call(SP, SetObjectPose, "teapot", pose(0.6, -0.3, -0.1)))
    late("sim set_object_pose", "empty name", lambda: call(SP, SetObjectPose, "", pose(0.6, -0.3, -0.1)))
    late("sim set_object_pose", "NaN position", lambda: call(SP, SetObjectPose, "cup", pose(float("nan"), 0, 0)))
    late("sim set_object_pose", "inf position", lambda: call(SP, SetObjectPose, "cup", pose(float("inf"), 0, 0)))
    late("sim set_object_pose", "zero quaternion", lambda: call(SP, SetObjectPose, "cup", pose(0.6, -0.3, -0.1, 0.0)))
    late("sim set_object_pose", "NaN quaternion",
        lambda: call(SP, SetObjectPose, "cup", pose(0.6, -0.3, -0.1, float("nan"))))
    late("sim set_object_pose", "position 1e30", lambda: call(SP, SetObjectPose, "cup", pose(1e30, 0, 0)))
    late("sim set_object_pose", "quaternion of norm 2", lambda: call(SP, SetObjectPose, "cup",
                                                                   pose(0.6, -0.3, -0.1, 2.0)))
    return out


def pids():
    import rosgraph
    master = rosgraph.get_master_uri()
    out = {}
    for n in NODES:
        kind, v = ping(master, rospy.get_name(), "/" + n, 5.0)
        out[n] = v if kind == "ok" else ("dead" if kind == "refused" else "no answer")
    return out


def crashed_nodes(before: dict, now: dict) -> list:
    """Nodes whose process died (refused) or was replaced (another pid: respawned); a ping
    that timed out on a loaded machine is not a crash (the pid is compared next time)."""
    return [n for n in NODES if now.get(n) == "dead"
            or (isinstance(now.get(n), int) and isinstance(before.get(n), int) and now[n] != before[n])]


def main(out_path: str):
    rospy.init_node("probe", disable_signals=True)
    snap = Snapshot()
    deadline = time.time() + 300
    while time.time() < deadline and (not snap.joints or not all(isinstance(v, int) for v in pids().values())):
        time.sleep(1.0)
    time.sleep(5.0)
    results = []
    before_pids = pids()
    cs = cases(snap.take()["joints"])
    for i, (cat, desc, kind, fn) in enumerate(cs):
        s0 = snap.take()
        try:
            r = fn()
        except Exception as e:  # noqa: BLE001 - a probe bug, recorded
            r = {"hang": False, "answer": f"probe error: {type(e).__name__}: {e}", "refused": True, "s": 0.0}
        s1 = snap.take()
        now = pids()
        crashed = crashed_nodes(before_pids, now)
        before_pids = {n: (now[n] if isinstance(now.get(n), int) else before_pids.get(n)) for n in NODES}
        ch = changed(s0, s1) if r["refused"] and kind != "valid" else []
        results.append({"category": cat, "case": desc, "kind": kind, **r, "crashed": crashed, "state_changed": ch})
        print(f"[{i + 1}/{len(cs)}] {cat}: {desc}: {r['answer'][:120]}"
              + (f" CRASH {crashed}" if crashed else "") + (f" CHANGED {ch}" if ch else ""), flush=True)
        with open(out_path, "w") as f:
            json.dump(results, f)
    rospy.signal_shutdown("probe done")


if __name__ == "__main__":
    main(sys.argv[1])
