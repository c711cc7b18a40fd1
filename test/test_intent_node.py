"""The intent node's core (ros/intent_node.py) fed messages, no master: the one
goal rule over the objects the tracker still reports, bad input skipped."""
import time

import numpy as np
import pytest
import rospy
import torch

from tradedctl.geometry import make_pose
from tradedctl.intent.layout import random_layout
from tradedctl.intent.predictor import load_config
from tradedctl.intent.users_b import SimulatedUserB
from tradedctl.msg import Hand
from tradedctl.ros.frames import constant_frames
from tradedctl.ros.intent import frame_to_hand_msg, hand_msg_to_frame
from tradedctl.ros.intent_node import IntentCore
from tradedctl.ros.sim import objects_state_msg

torch.set_num_threads(1)


def _objects(layout, names, t):
    poses = {n: make_pose(t=layout.as_dict()[n]) for n in names}
    return objects_state_msg(poses, {}, np.eye(4), "base", rospy.Time.from_sec(t))


def _core(model, **over):
    out, warned = [], []
    core = IntentCore(dict(load_config(), model=model, **over), constant_frames(), out.append,
                      log=warned.append)
    return core, out, warned


@pytest.mark.parametrize("model", ["set", "mlp"])
def test_a_picked_object_the_tracker_no_longer_reports_is_never_the_goal(model):
    layout = random_layout(4, n=3)
    target = layout.names[0]
    ep = SimulatedUserB("normal", 77).episode(layout, target, "top", seed=3)
    core, out, _ = _core(model, goal_rule="paper", consecutive_frames=5, ignored_frames=10)
    core.on_objects(_objects(layout, layout.names, 100.0))
    left = [n for n in layout.names if n != target]
    core.on_objects(_objects(layout, left, 101.5))      # the target was picked: no longer tracked
    for f in ep.frames:
        core.on_hand(frame_to_hand_msg(f, rospy.Time.from_sec(102.0 + f.t)))
    assert out and all(m.object_name in left for m in out)
    assert any(m.goal_identified for m in out)
    # the 3-object model keeps the picked object as input, the set model drops it
    assert (target in out[-1].object_names) == (model == "mlp")


def test_the_same_reach_with_everything_on_the_table_finds_its_target():
    layout = random_layout(4, n=3)
    ep = SimulatedUserB("normal", 77).episode(layout, layout.names[0], "top", seed=3)
    core, out, _ = _core("set")
    core.on_objects(_objects(layout, layout.names, 100.0))
    for f in ep.frames:
        core.on_objects(_objects(layout, layout.names, 100.0 + f.t)) if f.t % 0.1 < 0.006 else None
        core.on_hand(frame_to_hand_msg(f, rospy.Time.from_sec(100.0 + f.t)))
    goals = [m for m in out if m.goal_identified]
    assert goals and (goals[0].object_name, goals[0].direction) == (layout.names[0], "top")


def test_bad_input_is_skipped_and_counted_once_per_reason():
    core, out, warned = _core("set")
    h = Hand()
    h.header.stamp = rospy.Time.from_sec(1.0)
    h.is_present = True
    h.palm_velocity = [float("nan")] * 3
    core.on_hand(h)
    core.on_hand(h)
    assert out == [] and len(warned) == 1 and "skipped" in warned[0]
    bad = _objects(random_layout(4, n=3), random_layout(4, n=3).names, 1.0)
    bad.objects_state[0].pose.header.frame_id = "nowhere"     # unknown frame: that object is left out
    core.on_objects(bad)
    assert len(core.tracked.current(1.0)) == 2
    with pytest.raises(ValueError):
        IntentCore(dict(load_config(), calibrated={"stable": 3}), constant_frames(), out.append)


def test_a_respawned_3_object_core_starts_with_the_layout_it_kept():
    layout = random_layout(4, n=3)
    kept = []
    core = IntentCore(dict(load_config(), model="mlp"), constant_frames(), lambda m: None,
                      keep_layout=kept.append)
    core.on_objects(_objects(layout, layout.names, 100.0))
    assert kept and sorted(kept[-1]) == sorted(layout.names)
    core.on_objects(_objects(layout, layout.names[1:], 101.0))      # nothing new: not told again
    assert len(kept) == 1
    # the respawned node: the tracker reports only the two left, the kept layout gives the third
    again = IntentCore(dict(load_config(), model="mlp", known_objects=kept[-1]), constant_frames(), lambda m: None)
    again.on_objects(_objects(layout, layout.names[1:], 200.0))
    assert sorted(again.tracked.current(200.0)) == sorted(layout.names)


class _Diag:
    """What the core tells /diagnostics (ros.health.NodeDiagnostics' calls), recorded."""

    def __init__(self):
        self.counts, self.values, self.errors = {}, {}, []

    def tick(self, name):
        pass

    def error(self, message):
        self.errors.append(message)

    def count(self, key, n=1):
        self.counts[key] = self.counts.get(key, 0) + n

    def value(self, key, text):
        self.values[key] = text


def _reach_msgs(n_objects=3, seed=3):
    """A reach as the node gets it: ("hand", Hand) and, every 0.1 s, ("objects", ObjectsState)."""
    layout = random_layout(4, n=n_objects)
    ep = SimulatedUserB("normal", 77).episode(layout, layout.names[0], "top", seed=seed)
    out = [("objects", _objects(layout, layout.names, 100.0))]
    for f in ep.frames:
        if f.t % 0.1 < 0.006:
            out.append(("objects", _objects(layout, layout.names, 100.0 + f.t)))
        out.append(("hand", frame_to_hand_msg(f, rospy.Time.from_sec(100.0 + f.t))))
    return out


def _feed(core, events, on_hand=None):
    for kind, m in events:
        core.on_objects(m) if kind == "objects" else (on_hand or core.on_hand)(m)


def _same(a, b):
    assert [m.header.stamp for m in a] == [m.header.stamp for m in b]
    for x, y in zip(a, b):
        assert (x.object_names, x.object_name, x.direction, x.consecutive, x.goal_identified) == \
            (y.object_names, y.object_name, y.direction, y.consecutive, y.goal_identified)
        assert np.allclose(x.object_probabilities, y.object_probabilities, atol=1e-6, rtol=0)
        assert np.allclose(x.direction_probabilities, y.direction_probabilities, atol=1e-6, rtol=0)


def test_queued_frames_answered_in_bursts_get_the_frame_by_frame_intents():
    """Session 11: frames queued and answered 7 or 64 at a time (a node that fell behind) get the
    Intents of frames answered one by one, in order, each saying how old its frame was."""
    events = _reach_msgs()
    core, want, _ = _core("set")
    _feed(core, events)
    assert any(m.goal_identified for m in want)
    for burst in (7, 64):
        clock, got, ages, told, n = [0.0], [], [], [], [0]
        core = IntentCore(dict(load_config(), model="set"), constant_frames(), got.append, clock=lambda: clock[0],
                          on_age=lambda m, a: told.append(a))

        def queue(m):
            clock[0] += 1.0 / 180                               # a frame arrives every 1/180 s
            n[0] += 1
            k = len(told)
            out = core.submit(hand_msg_to_frame(m), m.header, answer=n[0] % burst == 0)
            assert len(told) - k == len(out)                    # one age per Intent published
            ages.extend((len(out), round(a * 180)) for a in told[k:])
        _feed(core, events, queue)
        core.drain()
        _same(want, got)
        # a burst's first frame waited burst - 1 frames for it to be answered, its last none
        full = [a for k, a in ages if k == burst]
        assert full and full[:burst] == list(range(burst - 1, -1, -1))


def test_a_worker_answers_every_queued_frame_in_order():
    events = _reach_msgs(n_objects=5, seed=4)
    core, want, _ = _core("set")
    _feed(core, events)
    got = []
    core = IntentCore(dict(load_config(), model="set", max_queue=10 ** 6), constant_frames(), got.append,
                      threaded=True)
    try:
        _feed(core, events)             # far faster than it answers: the queue grows, is taken in batches
        deadline = time.monotonic() + 120.0
        while len(got) < len(want) and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        core.close()
    assert want and any(m.goal_identified for m in want)
    _same(want, got)
    assert core.dropped == 0


def test_past_max_queue_the_oldest_frames_are_dropped_counted_and_logged():
    layout = random_layout(4, n=3)
    msgs = [frame_to_hand_msg(f, rospy.Time.from_sec(100.0 + f.t))
            for f in SimulatedUserB("normal", 77).episode(layout, layout.names[0], "top", seed=3).frames]
    diag, out, logged = _Diag(), [], []
    core = IntentCore(dict(load_config(), model="set", max_queue=50, max_batch=20), constant_frames(), out.append,
                      diag, log=logged.append)
    core.on_objects(_objects(layout, layout.names, 100.0))
    for m in msgs[:120]:
        core.submit(hand_msg_to_frame(m), m.header, answer=False)
    core.drain()
    present = [m for m in msgs[70:120] if m.is_present]
    assert [m.header.stamp for m in out] == [m.header.stamp for m in present]      # the newest 50, in order
    assert core.dropped == 70 and diag.counts["frames dropped (behind)"] == 70
    drops = [s for s in logged if "dropped" in s]
    assert len(drops) == 1 and "1 so far" in drops[0]             # logged, then throttled
    assert "frames queued" in diag.values and "frame age ms (median / max, last 180)" in diag.values
