"""The intent node's core (ros/intent_node.py) fed messages, no master: the one
goal rule over the objects the tracker still reports, bad input skipped."""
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
from tradedctl.ros.intent import frame_to_hand_msg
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
