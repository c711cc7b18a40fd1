"""hand_replay's teleoperation mode: a simulated user working with the robot.

The user sees the real scene (the sim's ground truth on ``~scene_topic``: a
person looks at the table, the robot does not get this), waits until
``traded_control`` is waiting for a demonstration (``~status_topic``), picks
an object still on the table, then presses start, reaches (180 Hz ``/hand``
frames in sim time) and presses end. The choices (order, directions) and the
person come from ``~seed`` the same way as in the in-process experiment
(``tradedctl.control.episode``): ``episode_user`` and ``user_choices`` are
that one rule.

A bag (``~bag``) in teleop mode is one demonstration (``teleop_bag``): once
traded_control waits for one, start before the first frame, end after the last.
"""
from __future__ import annotations

import rospy
from std_msgs.msg import String

from tradedctl.control.episode import episode_user, user_choices
from tradedctl.intent.layout import Layout
from tradedctl.msg import ObjectsState, TradedControlStatus
from tradedctl.ros.intent import frame_to_hand_msg, objects_state_to_positions
from tradedctl.scene.workspace import TABLE_TOP_Z


class _Latest:
    def __init__(self, topic, cls, conv=lambda m: m):
        self.msg = None
        self.conv = conv
        rospy.Subscriber(topic, cls, self._cb, queue_size=2)

    def _cb(self, m):
        try:
            self.msg = self.conv(m)
        except ValueError as e:
            rospy.logwarn_throttle(5, "hand_replay: %s", e)

    def wait(self, pred=lambda m: True, timeout: float = 120.0):
        deadline = rospy.get_time() + timeout
        while not rospy.is_shutdown() and rospy.get_time() < deadline:
            if self.msg is not None and pred(self.msg):
                return self.msg
            rospy.sleep(0.05)
        return None


def teleop_users(pub, key):
    kind, seed = rospy.get_param("~user", "normal"), int(rospy.get_param("~seed", 0))
    n_eps = int(rospy.get_param("~episodes", 3))
    scene = _Latest(rospy.get_param("~scene_topic", "/sim/objects_state"), ObjectsState,
                    objects_state_to_positions)
    status = _status()
    first = scene.wait(lambda m: len(m) == 3)
    if first is None:
        rospy.logerr("hand_replay: no scene of three objects on %s", rospy.get_param("~scene_topic", "/sim/objects_state"))
        return
    layout = Layout.from_dict(first)
    user = episode_user(kind, seed)
    order, dirs = user_choices(sorted(first), seed)
    rospy.loginfo("hand_replay: teleop with a %s user, layout %s, order %s", kind, layout.names, order)
    extra = int(rospy.get_param("~extra_demonstrations", 5))
    for k in range(n_eps + extra):      # a demonstration lost to a fault is asked for again
        if not wait_for_turn(status):
            return
        rospy.sleep(float(rospy.get_param("~pause", 0.5)))
        on_table = {n for n, p in (scene.msg or {}).items() if abs(p[2] - TABLE_TOP_Z) < 0.05}
        remaining = [n for n in order if n in on_table]
        if not remaining:
            rospy.loginfo("hand_replay: nothing left on the table")
            return
        target, direction = remaining[0], str(dirs[k % len(dirs)])
        ep = user.episode(layout, target, direction)
        demonstrate(key, status, f"start {target} {direction}", lambda: play_frames(pub, ep.frames))
    status.wait(lambda s: s.get("phase") == "done", timeout=300.0)   # keep the key topic up until the end


def teleop_bag(key, play):
    """One recorded demonstration: wait until traded_control waits for one (its
    objects are perceived), press start, ``play()`` the bag, press end."""
    status = _status()
    if wait_for_turn(status):
        rospy.loginfo("hand_replay: traded_control is waiting; the bag is the demonstration")
        demonstrate(key, status, "start", play)
        status.wait(lambda s: s.get("phase") == "done", timeout=300.0)


def _status():
    """traded_control's TradedControlStatus, as a dict of its fields."""
    return _Latest(rospy.get_param("~status_topic", "/traded_control/status"), TradedControlStatus,
                   lambda m: {k: getattr(m, k) for k in m.__slots__ if k != "header"})


def wait_for_turn(status, timeout: float = 300.0) -> bool:
    """Until traded_control's status says ``waiting``: before that it is still
    initialising (no perceived objects) or busy with the last pick, and a
    demonstration would be lost."""
    s = status.wait(lambda s: s.get("phase") in ("waiting", "done"), timeout=timeout)
    if s is None:
        rospy.logwarn("hand_replay: traded_control is not waiting for a demonstration; stopping")
        return False
    return s.get("phase") == "waiting"


def play_frames(pub, frames):
    """Publish a simulated episode's frames at their times from now (sim time)."""
    start = rospy.get_time()
    for f in frames:
        wait = start + f.t - rospy.get_time()
        if wait > 0:
            rospy.sleep(wait)
        if rospy.is_shutdown():
            return
        pub.publish(frame_to_hand_msg(f, rospy.Time.from_sec(start + f.t)))


def demonstrate(key, status, start_key: str, play):
    key.publish(String(start_key))
    play()
    if not rospy.is_shutdown():
        end_demonstration(key, status)


def end_demonstration(key, status, timeout: float = 10.0):
    """Press end, and again until traded_control's status shows the demonstration
    ended (a key press must not be lost, e.g. when this node exits next)."""
    # Late plans only once the demonstration ended; Early may move before it
    # ends, so there the end shows in the message (the log lines of that event)
    ended = lambda s: (s.get("phase") in ("waiting", "done") or "demonstration ended" in s.get("message", "")
                       or (s.get("mode") == "late" and s.get("phase") != "demonstrating"))
    for _ in range(int(timeout)):
        key.publish(String("end"))
        if status.wait(ended, timeout=1.0) is not None:
            return True
    rospy.logwarn("hand_replay: traded_control did not see the end of the demonstration")
    return False
