"""The ``object_initializer`` node's core beyond the find itself
(``ros.initializer.InitializerCore``): starting the trackers once
(``auto_start``) and finding lost objects again (``reinit_lost``), on injected
calls (the tracker services, the clock, sleep) so pytest drives it with no
master.

* :meth:`InitializerNodeCore.auto_start`: once a frame has arrived, find
  ``names`` (empty = all), up to ``tries`` times a second apart, then call
  ``track_objects`` of every tracker with what was found.
* :meth:`InitializerNodeCore.on_status`: a tracker's ``track_status``; an object
  flagged lost is found again by name and replaced through that tracker's
  ``run_object_tracker``, each object at most every ``reinit_period`` s, the wait
  doubling after each miss up to ``reinit_max_period`` (``ReinitPolicy``), one
  re-find at a time (in a thread of its own: the status callback never waits).
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

from tradedctl.perception.initializer import ReinitPolicy
from tradedctl.ros.initializer import InitializerCore


@dataclass
class TrackerCalls:
    """The tracker services, as the script makes them: each returns (ok, message)
    and never raises (a service that is not up is ``(False, why)``)."""
    track_objects: Callable[[str, list, float], tuple]      # (tracker, found objects, wait s)
    run_object_tracker: Callable[[str, object], tuple]      # (tracker, one found object)


def ros_tracker_calls() -> TrackerCalls:
    """The tracker services through rospy (``/<tracker>/track_objects``, ``run_object_tracker``)."""
    import rospy
    from tradedctl.srv import RunMultiObjectTracker, RunObjectTracker

    def call(srv, cls, arg, wait=0.0):
        try:
            if wait > 0:
                rospy.wait_for_service(srv, timeout=wait)
            r = rospy.ServiceProxy(srv, cls)(arg)
            return bool(r.success), r.message
        except (rospy.ROSException, rospy.ServiceException) as e:
            return False, f"not called: {e}"
    return TrackerCalls(lambda t, objs, w: call(f"/{t}/track_objects", RunMultiObjectTracker, objs, w),
                        lambda t, obj: call(f"/{t}/run_object_tracker", RunObjectTracker, obj))


def parse_names(names) -> list:
    """``~names``: a list, or "cup, cube" / "[cup, cube]" given as a plain string."""
    if isinstance(names, str):
        return [n for n in names.strip("[]").replace(",", " ").split() if n]
    return [str(n) for n in (names or [])]


def make_core(g, request_rgb=None) -> InitializerCore:
    """The find core from the node's parameters (``g(name, default)``, no ``~``):
    ``weights``, ``score_threshold``, ``shape_labels``, ``use_up``, ``upright``, ``max_pair_dt``,
    ``objects/{package,directory}``, ``frame_check``, ``base_frame``, ``tf_timeout``.
    The camera pose comes from tf; without it the constant head pose, logged."""
    import rospy
    from tradedctl.perception.detector import Detector
    from tradedctl.perception.frame_check import FrameCheckParams
    from tradedctl.perception.initializer import ObjectInitializer
    from tradedctl.ros.frames import TfFrames
    det = Detector.load(g("weights", "") or None, score_threshold=float(g("score_threshold", 0.5)))
    init = ObjectInitializer(det, use_up=bool(g("use_up", True)), mesh_kwargs={"upright": bool(g("upright", True))},
                             shape_labels=bool(g("shape_labels", True)))
    base = g("base_frame", "base")
    frames = TfFrames(base=base, timeout=float(g("tf_timeout", 0.5)), node="object_initializer")

    def camera_pose(frame_id, stamp):
        """T_base_camera from tf (at the image stamp, else the latest); None without it."""
        if not frame_id:
            return None
        T = frames.lookup(frame_id, stamp)
        if T is None:
            rospy.logwarn_throttle(10.0, "object_initializer: no tf %s -> %s; using the constant head camera pose",
                                   base, frame_id)
        return T
    objects = g("objects", {}) or {}
    core = InitializerCore(init, max_pair_dt=float(g("max_pair_dt", 0.5)),
                           package=objects.get("package", "tradedctl"), directory=objects.get("directory", "meshes"),
                           frame_check=FrameCheckParams.from_params(g("frame_check", {})), camera_pose=camera_pose)
    core.request_rgb = request_rgb
    return core


def rgb_requester(service: str):
    """A callable asking the camera for a fresh RGB frame before a detection (the
    sim renders RGB on request); None for ''. A camera without the service
    streams RGB: nothing to ask, and the call is quietly skipped."""
    if not service:
        return None
    import rospy
    from std_srvs.srv import Trigger

    def request_rgb():
        try:
            rospy.wait_for_service(service, timeout=1.0)
            if rospy.ServiceProxy(service, Trigger)().success:
                rospy.sleep(0.05)   # the frame's message reaches on_rgb
        except (rospy.ROSException, rospy.ServiceException):
            pass
    return request_rgb


class CameraTopics:
    """The initializer's camera topics (RGB, depth, camera_info), subscribed only while a
    find (or the auto start's wait for the camera) holds them open.

    Why: the node needs one RGB-D pair per find, a few times an episode, but subscribed
    all along it received every 640x480 depth frame (30 Hz, 1.2 MB each: ~0.1-0.2 CPU s
    per sim s), and its RGB subscription kept the sim rendering RGB at ``rgb_rate`` (the
    sim renders periodic RGB only while someone listens). Opening clears the kept frames,
    so a find never pairs a frame from before its subscription.

    ``subscribe(topic, which, callback)`` -> a handle with ``unregister()`` and
    ``get_num_connections()`` (``which``: 'rgb' | 'depth' | 'info'); injected so pytest
    runs it with no master. ``wait(pred)`` polls ``pred`` up to ``timeout`` wall s."""

    def __init__(self, core, subscribe: Callable, topics: dict, timeout: float = 5.0,
                 sleep: Callable[[float], None] = None, now: Callable[[], float] = None):
        import time
        self.core, self.subscribe, self.topics, self.timeout = core, subscribe, dict(topics), float(timeout)
        self.sleep, self.now = sleep or time.sleep, now or time.monotonic
        self.lock = threading.Lock()
        self.users, self.subs = 0, []
        self.opened = 0              # subscriptions made (for tests and diagnostics)

    def open(self):
        with self.lock:
            self.users += 1
            if self.users == 1:
                self.core.forget_frames()
                cb = {"rgb": self.core.on_rgb, "depth": self.core.on_depth, "info": self.core.on_info}
                self.subs = [self.subscribe(t, k, cb[k]) for k, t in self.topics.items()]
                self.opened += 1

    def close(self):
        with self.lock:
            self.users = max(0, self.users - 1)
            if self.users == 0:
                subs, self.subs = self.subs, []
                for s in subs:
                    try:
                        s.unregister()
                    except Exception:   # noqa: BLE001 - a topic closed at shutdown
                        pass

    def is_open(self) -> bool:
        with self.lock:
            return self.users > 0

    def connected(self) -> bool:
        """Every topic has a publisher connected."""
        with self.lock:
            subs = list(self.subs)
        return bool(subs) and all(s.get_num_connections() > 0 for s in subs)

    def wait(self, pred: Callable[[], bool]) -> bool:
        end = self.now() + self.timeout
        while not pred():
            if self.now() >= end:
                return False
            self.sleep(0.01)
        return True


class InitializerNodeCore:
    def __init__(self, core, calls: TrackerCalls, now: Callable[[], float], sleep: Callable[[float], None],
                 shutdown: Callable[[], bool] = lambda: False, log: Callable[[str], None] = lambda s: None,
                 warn: Callable[[str], None] = lambda s: None, policy: Optional[ReinitPolicy] = None,
                 threaded: bool = True, quiet: Callable[[str], None] = None):
        """``quiet``: the repeated "not found again" lines (the script throttles them)."""
        self.core, self.calls, self.now, self.sleep, self.shutdown = core, calls, now, sleep, shutdown
        self.log, self.warn, self.quiet = log, warn, quiet or log
        self.policy = policy or ReinitPolicy()
        self.threaded = threaded
        self.busy = threading.Lock()
        self.last_status = {}         # tracker -> its last TrackStatus

    def serve_find(self, names, diag=None):
        """The ``find_objects`` service: the core's answer, logged and counted."""
        resp, _ = self.core.find(names)
        (self.log if resp.success else self.warn)(f"find_objects {list(names) or 'all'}: {resp.message}")
        if diag is not None:
            diag.count("finds ok" if resp.success else "finds failed")
            if not resp.success:
                diag.error(f"find_objects {list(names) or 'all'}: {resp.message}")
        return resp

    # -- auto start ------------------------------------------------------------------
    def auto_start(self, names, trackers: Sequence[str], wait: float = 20.0, tries: int = 10) -> list:
        """Find, then start every tracker; returns the (tracker, ok, message) of each call.
        It first waits for the camera: a frame, or with on-demand subscriptions (the core's
        ``source``, held open meanwhile) depth and camera_info (RGB may come on request only)."""
        names = parse_names(names)
        src = getattr(self.core, "source", None)
        if src is not None:
            src.open()
        try:
            ready = self.core.have_camera if src is not None else self.core.have_frame
            while not self.shutdown() and not ready():
                self.sleep(0.2)
            resp = None
            for _ in range(max(1, int(tries))):
                resp, _ = self.core.find(names)
                if resp.success:
                    break
                self.warn(f"auto_start: {resp.message}; retrying")
                self.sleep(1.0)
        finally:
            if src is not None:
                src.close()
        if resp is None or not resp.found_objects:
            self.warn("auto_start found nothing, no tracker started")
            return []
        self.log(f"auto_start: {resp.message}")
        out = []
        for t in trackers:
            ok, msg = self.calls.track_objects(t.strip("/"), list(resp.found_objects), wait)
            (self.log if ok else self.warn)(f"/{t.strip('/')}/track_objects: {msg}")
            out.append((t.strip("/"), ok, msg))
        return out

    def auto_start_once(self, g, trackers, set_param: Callable[[str, object], None]):
        """``~auto_start`` unless a first run of this node did it already (``~auto_started``,
        set once a tracker started): a respawned node must not re-track the layout, the
        supervisor tracks what is left on the table. Call in a thread of its own."""
        if g("auto_started", False):
            self.log("restarted; auto_start already done, not repeated")
            return []
        res = self.auto_start(g("names", []), trackers, float(g("tracker_wait", 20.0)), int(g("auto_start_tries", 10)))
        if any(ok for _, ok, _ in res):
            set_param("auto_started", True)
        return res

    # -- lost objects ----------------------------------------------------------------
    def on_status(self, msg, tracker: str):
        """A TrackStatus of ``tracker``: schedule the re-find of lost objects that are due."""
        tracker = tracker.strip("/")
        self.last_status[tracker] = msg
        now = self.now()
        lost = [n for n, l in zip(msg.names, msg.lost) if l]
        for n in set(msg.names) - set(lost):
            self.policy.recovered((tracker, n))
        due = [n for n in lost if self.policy.due((tracker, n), now)]
        if due and self.busy.acquire(blocking=False):
            if self.threaded:
                threading.Thread(target=self.reinit, args=(tracker, due), daemon=True).start()
            else:
                self.reinit(tracker, due)

    def still_lost(self, tracker: str, name: str) -> bool:
        st = self.last_status.get(tracker)
        return st is not None and name in st.names and bool(st.lost[list(st.names).index(name)])

    def reinit(self, tracker: str, names):
        """Find each of ``names`` again and replace it in ``tracker`` (call holding ``busy``)."""
        try:
            for n in names:
                resp, _ = self.core.find([n])
                ok = bool(resp.success and resp.found_objects)
                self.policy.tried((tracker, n), self.now(), ok)
                if not ok:
                    self.quiet(f"lost {n} of {tracker} not found again ({resp.message}); retrying")
                    continue
                if not self.still_lost(tracker, n):
                    continue      # replaced or no longer tracked meanwhile (e.g. a new track_objects)
                ok, msg = self.calls.run_object_tracker(tracker, resp.found_objects[0])
                (self.log if ok else self.warn)(f"lost {n} found again, /{tracker}/run_object_tracker: {msg}")
        finally:
            self.busy.release()
