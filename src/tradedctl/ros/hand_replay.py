"""The ``hand_replay`` node's core: demonstrations (``intent.sources``, or a bag)
played as ``/hand`` frames with ``/hand_replay/key`` presses, on injected I/O
(publishers, clock, the latest status and scene), so pytest drives it with a
fake clock and no master.

Modes:

* :meth:`HandReplay.replay`: every demonstration of a source, ``pause`` s apart
  (longer than the intent node's ``episode_gap``, which starts its next episode).
* :meth:`HandReplay.teleop`: with ``traded_control``: before each demonstration
  wait until its status says ``waiting`` (objects perceived, robot idle), then
  ``pause`` s, then the person looks at the table (the sim's ground truth: a
  person sees it, the robot does not) and reaches for the next object of its
  order still there; press start, play, press end until the status shows the
  demonstration ended.
* :meth:`HandReplay.teleop_once`: one recorded demonstration (a bag) in teleop mode.

Key presses are not latched: a restarted ``traded_control`` must not replay an
old one. So in teleop mode the first press waits (``key_wait`` s at most)
until someone listens on the key topic, and ``end`` is repeated until
acknowledged; :meth:`HandReplay.replay` does not wait (the intent node needs
no key).
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable, Optional

from tradedctl.geometry import make_pose
from tradedctl.intent.sources import Demonstration, retimed


@dataclass
class ReplayIO:
    """What the core needs from ROS (the script fills it in)."""
    now: Callable[[], float]                      # sim time, s
    sleep: Callable[[float], None]
    shutdown: Callable[[], bool]
    publish_hand: Callable[[object, float, str], None]   # (HandFrame, stamp s, frame_id)
    publish_key: Callable[[str], None]
    key_listeners: Callable[[], int] = lambda: 1
    log: Callable[[str], None] = lambda s: None


class Latest:
    """The latest value of a topic (set by its callback), and waiting for one."""

    def __init__(self, io: ReplayIO):
        self.io, self.value = io, None
        self._lock = threading.Lock()

    def set(self, value):
        with self._lock:
            self.value = value

    def get(self):
        with self._lock:
            return self.value

    def wait(self, pred=lambda v: True, timeout: float = 120.0, poll: float = 0.05):
        deadline = self.io.now() + timeout
        while not self.io.shutdown() and self.io.now() < deadline:
            v = self.get()
            if v is not None and pred(v):
                return v
            self.io.sleep(poll)
        return None


def status_fields(msg) -> dict:
    """A TradedControlStatus as a dict of its fields (header left out)."""
    return {k: getattr(msg, k) for k in msg.__slots__ if k != "header"}


def demonstration_ended(s: dict) -> bool:
    """Does traded_control's status show the demonstration ended? Late plans only
    once it ended; Early may move before, so there the end shows in ``message``."""
    return (s.get("phase") in ("waiting", "done") or "demonstration ended" in s.get("message", "")
            or (s.get("mode") == "late" and s.get("phase") != "demonstrating"))


def on_table_names(scene: dict) -> set:
    """Names of a {name: base position} scene that lie on the table top."""
    from tradedctl.control.pick import on_table
    return {n for n, p in (scene or {}).items() if on_table(make_pose(t=p))}


class HandReplay:
    def __init__(self, io: ReplayIO, status: Optional[Latest] = None, scene: Optional[Latest] = None,
                 key_wait: float = 30.0):
        self.io, self.status, self.scene, self.key_wait = io, status, scene, float(key_wait)
        self._listened = False

    # -- playing --------------------------------------------------------------
    def play(self, demo: Demonstration) -> bool:
        """Publish the frames at their times from now (sim time); False on shutdown."""
        start = self.io.now()
        for f in demo.frames:
            wait = start + f.t - self.io.now()
            if wait > 0:
                self.io.sleep(wait)
            if self.io.shutdown():
                return False
            self.io.publish_hand(f, start + f.t, demo.frame_id)
        return True

    def press(self, key: str, wait: bool = True):
        if wait and not self._listened:       # not latched: the first press waits for a listener
            end = self.io.now() + self.key_wait
            while self.io.key_listeners() == 0 and self.io.now() < end and not self.io.shutdown():
                self.io.sleep(0.1)
            self._listened = True
        self.io.publish_key(key)

    def wait_listeners(self, count: Callable[[], int], timeout: float):
        """Up to ``timeout`` s (0: no wait) until ``count()`` (the /hand listeners) is > 0."""
        end = self.io.now() + timeout
        while timeout > 0 and count() == 0 and self.io.now() < end and not self.io.shutdown():
            self.io.sleep(0.1)

    def run(self, g, hand_listeners: Callable[[], int] = lambda: 1):
        """The node's mode from its parameters (``g(name, default)``, names without
        ``~``): a bag, a teleop user, or simulated users. ValueError for bad ones."""
        self.io.sleep(float(g("delay", 1.0)))
        teleop = bool(g("teleop", False))
        self.wait_listeners(hand_listeners, float(g("wait_for_subscribers", 0.0)))
        if g("bag", ""):
            demo = bag_demonstration(g("bag", ""), g("bag_topic", "/hand"), float(g("rate", 1.0)))
            return self.teleop_once(demo) if teleop else self.play(demo)
        if teleop:
            from tradedctl.intent.layout import Layout
            from tradedctl.intent.sources import TeleopUserSource
            first = self.scene.wait(lambda s: len(s) == 3)
            if first is None:
                raise ValueError(f"no scene of three objects on {g('scene_topic', '/sim/objects_state')}")
            n = int(g("episodes", 3))
            return self.teleop(TeleopUserSource(g("user", "normal"), int(g("seed", 0)), Layout.from_dict(first), n,
                                                str(g("family", "a"))),
                               n, float(g("pause", 0.5)), int(g("extra_demonstrations", 5)))
        return self.replay(user_source(g), float(g("pause", 1.0)))

    # -- modes ----------------------------------------------------------------
    def replay(self, source, pause: float = 1.0) -> int:
        """Every demonstration of ``source``; returns how many were played."""
        n = 0
        for demo in source:
            self.press(demo.key, wait=False)
            if not self.play(demo):
                return n
            self.press("end", wait=False)
            n += 1
            self.io.sleep(pause)
        return n

    def wait_for_turn(self, timeout: float = 300.0) -> bool:
        """Until traded_control waits for a demonstration (False: it is done, or never waited)."""
        s = self.status.wait(lambda s: s.get("phase") in ("waiting", "done"), timeout=timeout)
        if s is None:
            self.io.log("traded_control is not waiting for a demonstration; stopping")
            return False
        return s.get("phase") == "waiting"

    def demonstrate(self, demo: Demonstration) -> bool:
        self.press(demo.key)
        if not self.play(demo):
            return False
        return self.end_demonstration()

    def end_demonstration(self, timeout: float = 10.0) -> bool:
        """Press end, and again until the status shows the demonstration ended."""
        for _ in range(max(1, int(timeout))):
            self.press("end")
            if self.status.wait(demonstration_ended, timeout=1.0) is not None:
                return True
        self.io.log("traded_control did not see the end of the demonstration")
        return False

    def teleop(self, source, episodes: int = 3, pause: float = 0.5, extra: int = 5) -> int:
        """A traded-control episode with ``source`` (a ``TeleopUserSource``); returns
        the demonstrations played. A demonstration that traded_control lost to a fault
        is asked for again (it waits once more): up to ``extra`` more than ``episodes``."""
        n = 0
        for k in range(episodes + extra):
            if not self.wait_for_turn():
                return n
            self.io.sleep(pause)
            scene = self.scene.get() or {}
            demo = source.next(k, {n: scene[n] for n in on_table_names(scene)})   # where they are now
            if demo is None:
                self.io.log("nothing left on the table")
                return n
            self.demonstrate(demo)
            n += 1
        self.status.wait(lambda s: s.get("phase") == "done", timeout=300.0)   # keep the key topic up
        return n

    def teleop_once(self, demo: Demonstration) -> bool:
        """One recorded demonstration once traded_control waits for one."""
        if not self.wait_for_turn():
            return False
        self.io.log("traded_control is waiting; the recording is the demonstration")
        ok = self.demonstrate(demo)
        self.status.wait(lambda s: s.get("phase") == "done", timeout=300.0)
        return ok


def user_source(g):
    """The simulated users' source from the node's parameters (``g(name, default)``):
    ``user``, ``family``, ``seed``, ``mapping``, ``object_positions`` or
    ``layout_seed``, ``targets`` ("object:direction"), ``episodes``."""
    from tradedctl.intent.families import make_user
    from tradedctl.intent.hand import LeapMapping
    from tradedctl.intent.layout import Layout, random_layout
    from tradedctl.intent.sources import UserSource
    from tradedctl.ros.intent import positions_from_param
    user = make_user(g("family", "a"), g("user", "normal"), int(g("seed", 0)),
                     mapping=LeapMapping.from_dict(g("mapping", {}) or {}))
    pos = g("object_positions", None)
    layout = Layout.from_dict(positions_from_param(pos)) if pos is not None else random_layout(int(g("layout_seed", 21)))
    targets = []
    for t in g("targets", []) or []:
        parts = str(t).split(":")
        if len(parts) != 2:
            raise ValueError(f"target {t!r} is not object:direction")
        targets.append(tuple(parts))
    return UserSource(user, layout, targets, int(g("episodes", 1)), int(g("seed", 0)))


def bag_demonstration(path: str, topic: str = "/hand", rate: float = 1.0) -> Demonstration:
    """The hand frames of ``topic`` in a bag (tradedctl/Hand, or leap_motion/Human: its
    right hand) as one recorded demonstration, times divided by ``rate``.
    ValueError when the topic holds no hand messages."""
    from dataclasses import replace

    import rosbag
    from tradedctl.ros.leap import hand_fields_to_frame, human_to_frame
    frames, frame_id = [], ""
    with rosbag.Bag(path) as bag:
        for _, m, t in bag.read_messages(topics=[topic]):
            if hasattr(m, "right_hand"):        # played at the recorded times, as both kinds
                frames.append(replace(human_to_frame(m), t=t.to_sec()))
            elif hasattr(m, "palm_center"):
                frames.append(hand_fields_to_frame(m, t.to_sec()))
            else:
                raise ValueError(f"{topic} in {path} is not a hand topic ({m._type})")
            frame_id = frame_id or getattr(m.header, "frame_id", "")
    if not frames:
        raise ValueError(f"no messages on {topic} in {path}")
    return Demonstration("start", retimed(frames, rate), frame_id or "leap_hands")
