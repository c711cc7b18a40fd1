"""hand_replay's core (ros/hand_replay.py) and the hand-frame providers
(intent/sources.py) on a fake clock and fake publishers: no master."""
from pathlib import Path

import numpy as np
import pytest

from tradedctl.intent.hand import HandFrame
from tradedctl.intent.layout import Layout, random_layout
from tradedctl.intent.sources import Demonstration, TeleopUserSource, UserSource, retimed
from tradedctl.intent.users import SimulatedUser
from tradedctl.ros.hand_replay import (HandReplay, Latest, ReplayIO, bag_demonstration, demonstration_ended,
                                       on_table_names, user_source)

BAGS = Path(__file__).parent / "bags"


class Fake:
    """A sim clock that sleeping advances, and the node's outputs, timed."""

    def __init__(self, listeners_from=0.0):
        self.t, self.hands, self.keys = 100.0, [], []
        self.listeners_from = listeners_from
        self.on_key = lambda k: None
        self.io = ReplayIO(lambda: self.t, self.sleep, lambda: False, self.hand, self.key,
                           lambda: int(self.t >= self.listeners_from))

    def sleep(self, dt):
        self.t += max(dt, 1e-3)

    def hand(self, f, stamp, frame_id):
        self.hands.append((stamp, f, frame_id))

    def key(self, k):
        self.keys.append((self.t, k))
        self.on_key(k)


def _frames(n=5, dt=0.1, t0=3.0):
    return [HandFrame(t=t0 + i * dt) for i in range(n)]


def test_play_publishes_each_frame_at_its_time_from_now():
    f = Fake()
    core = HandReplay(f.io)
    demo = Demonstration("start", retimed(_frames(), rate=2.0), "leap_hands")
    assert [round(x.t, 6) for x in demo.frames] == [0.0, 0.05, 0.1, 0.15, 0.2]
    assert core.play(demo)
    stamps = [s for s, _, _ in f.hands]
    assert stamps == pytest.approx([100.0, 100.05, 100.1, 100.15, 100.2])
    assert all(f.t >= s for s in stamps) and {fid for _, _, fid in f.hands} == {"leap_hands"}
    with pytest.raises(ValueError):
        retimed(_frames(), rate=0.0)


def test_replay_presses_start_and_end_around_each_demonstration_without_waiting_for_listeners():
    f = Fake(listeners_from=1e9)                 # nobody listens to the key: replay does not wait
    layout = random_layout(21)
    src = UserSource(SimulatedUser("normal", 0), layout, [(layout.names[0], "top"), (layout.names[1], "right")],
                     episodes=3)
    n = HandReplay(f.io).replay(src, pause=1.0)
    assert n == 3
    keys = [k for _, k in f.keys]
    assert keys == [f"start {layout.names[0]} top", "end", f"start {layout.names[1]} right", "end",
                    f"start {layout.names[0]} top", "end"]
    starts = [t for t, k in f.keys if k.startswith("start")]
    assert starts[0] == pytest.approx(100.0) and np.all(np.diff(starts) > 1.0)   # a pause between
    with pytest.raises(ValueError):
        UserSource(SimulatedUser("normal", 0), layout, [(layout.names[0], "sideways")])


def test_user_source_from_params_matches_the_old_random_targets():
    params = {"seed": 4, "episodes": 2, "layout_seed": 21}
    src = user_source(lambda k, d=None: params.get(k, d))
    rng = np.random.default_rng(4)
    names = random_layout(21).names
    want = [f"start {names[rng.integers(3)]} {('top', 'right')[rng.integers(2)]}" for _ in range(2)]
    assert [d.key for d in src] == want
    with pytest.raises(ValueError, match="object:direction"):
        user_source(lambda k, d=None: {"targets": ["cup-top"]}.get(k, d))


class FakeTradedControl:
    """Status like traded_control's: waiting -> demonstrating on start, the pick
    removes the reached object from the table, waiting again on end."""

    def __init__(self, fake, status, scene):
        self.fake, self.status, self.scene = fake, status, scene
        self.status.set({"phase": "waiting", "mode": "early", "message": ""})
        fake.on_key = self.key

    def key(self, k):
        if k.startswith("start"):
            self.target = k.split()[1]
            self.status.set({"phase": "demonstrating", "mode": "early", "message": ""})
        elif k == "end":
            self.scene.set({n: p for n, p in self.scene.get().items() if n != self.target})
            left = len(self.scene.get())
            self.status.set({"phase": "waiting" if left else "done", "mode": "early", "message": ""})


def test_teleop_reaches_for_the_next_object_still_on_the_table_and_waits_for_a_listener():
    f = Fake(listeners_from=102.0)
    status, scene = Latest(f.io), Latest(f.io)
    scene.set({"cup": (0.6, -0.3, -0.14), "cube": (0.65, -0.1, -0.13), "bowl": (0.6, -0.5, -0.14),
               "jug": (0.45, -0.95, -0.9)})        # the jug lies on the floor: not on the table
    FakeTradedControl(f, status, scene)
    layout = random_layout(3, names=["bowl", "cube", "cup"])
    src = TeleopUserSource("normal", 0, layout, n_picks=3)
    n = HandReplay(f.io, status, scene).teleop(src, episodes=3, pause=0.5)
    assert n == 3
    starts = [(t, k) for t, k in f.keys if k.startswith("start")]
    assert starts[0][0] >= 102.0                    # the first press waited for traded_control to listen
    assert [k.split()[1] for _, k in starts] == src.order         # the order of the in-process episode
    assert [k.split()[2] for _, k in starts] == src.directions
    assert on_table_names(scene.get()) == set()


def test_teleop_stops_when_traded_control_is_not_waiting():
    f = Fake()
    status = Latest(f.io)
    status.set({"phase": "initialising"})
    core = HandReplay(f.io, status, Latest(f.io))
    assert core.teleop(None, episodes=1) == 0 and f.keys == []


def test_demonstration_ended():
    assert demonstration_ended({"phase": "waiting"}) and demonstration_ended({"phase": "done"})
    assert demonstration_ended({"phase": "executing", "message": "pick 0: demonstration ended"})
    assert demonstration_ended({"phase": "planning", "mode": "late"})
    assert not demonstration_ended({"phase": "executing", "mode": "early", "message": ""})


@pytest.mark.parametrize("bag,topic", [("intent_cup_top_hand.bag", "/hand"),
                                       ("intent_cup_top_leap.bag", "/leap_motion/leap_device")])
def test_a_bag_is_one_recorded_demonstration(bag, topic):
    demo = bag_demonstration(str(BAGS / bag), topic)
    assert demo.key == "start" and demo.target is None and len(demo.frames) > 100
    t = np.array([fr.t for fr in demo.frames])
    assert t[0] == 0.0 and np.all(np.diff(t) >= 0) and 1.0 < t[-1] < 30.0
    with pytest.raises(ValueError, match="no messages"):
        bag_demonstration(str(BAGS / bag), "/nothing")


def test_run_picks_the_mode_from_the_parameters():
    f = Fake()
    names = random_layout(21).names
    params = {"delay": 0.5, "episodes": 2, "targets": [f"{names[1]}:right"], "pause": 0.7}
    assert HandReplay(f.io).run(lambda k, d=None: params.get(k, d)) == 2
    assert [k for _, k in f.keys] == [f"start {names[1]} right", "end"] * 2 and f.keys[0][0] == pytest.approx(100.5)
    f2 = Fake()
    bag = {"bag": str(BAGS / "intent_cup_top_hand.bag"), "delay": 0.0}
    assert HandReplay(f2.io).run(lambda k, d=None: bag.get(k, d)) is True and len(f2.hands) > 100 and f2.keys == []


@pytest.mark.parametrize("family", ["a", "b"])
def test_teleop_user_reaches_for_where_the_target_is_now(family):
    """A failed grasp can push an object away; the person then reaches for where it is now
    (given positions), not where it stood at the start (given names only)."""
    from tradedctl.intent.hand import LeapMapping, stack_frames
    layout = random_layout(3, names=["bowl", "cube", "cup"])
    moved = layout.as_dict()
    target = TeleopUserSource("normal", 4, layout, 3, family).order[0]
    moved[target] = moved[target] + np.array([-0.15, -0.25, 0.0])
    m = LeapMapping()

    def end(on_table):
        demo = TeleopUserSource("normal", 4, layout, 3, family).next(0, on_table)
        assert demo.target[0] == target
        return m.to_base(stack_frames(demo.frames).palm)[-30:].mean(0), demo.target[1]
    (stale, d), (now, _) = end(list(moved)), end(moved)
    grab = lambda lay: lay.grab_point(target, d)[:2]
    assert np.linalg.norm(stale[:2] - grab(layout)) < 0.05
    assert np.linalg.norm(now[:2] - grab(Layout.from_dict(moved))) < 0.05
    assert np.linalg.norm(now[:2] - stale[:2]) > 0.2
