"""The one goal rule (issue 14, item 3): the intent side's rule, configured in
config/intent.yaml, restricted to the objects still on the table; the
traded-control machine only acts on its ``goal_identified`` (no ROS)."""
import numpy as np
import pytest
import torch

from tradedctl.intent.goal import CalibratedGoalRule, GoalRule
from tradedctl.intent.layout import random_layout
from tradedctl.intent.predictor import IntentPredictor, load_config
from tradedctl.intent.users_b import SimulatedUserB
from tradedctl.ros.intent import TrackedObjects

torch.set_num_threads(1)


def test_config_intent_yaml_is_the_one_place_that_configures_the_rule():
    cfg = load_config()
    p = IntentPredictor.from_params(cfg, model="set")
    assert isinstance(p.rule, CalibratedGoalRule) and cfg["goal_rule"] == "calibrated"
    q = IntentPredictor.from_params(dict(cfg, consecutive_frames=7, ignored_frames=11), model="mlp",
                                    goal_rule="paper")
    assert isinstance(q.rule, GoalRule) and (q.rule.t, q.rule.k) == (7, 11)
    r = IntentPredictor.from_params(dict(cfg, calibrated={"stable_frames": 5, "p_object": 0.5}), model="set")
    assert (r.rule.stable, r.rule.p_object) == (5, 0.5)
    with pytest.raises(ValueError, match="stable_frame"):
        IntentPredictor.from_params(dict(cfg, calibrated={"stable_frame": 5}), model="set")


def _episode(target="cup"):
    layout = random_layout(4, n=3)
    target = layout.names[0]
    return layout, target, SimulatedUserB("normal", 77).episode(layout, target, "top", seed=3)


@pytest.mark.parametrize("kind", ["mlp", "set"])
def test_the_goal_is_never_an_object_off_the_table(kind):
    layout, target, ep = _episode()
    p = IntentPredictor(kind, consecutive_frames=5, ignored_frames=10, goal_rule="paper")
    left = set(layout.names) - {target}
    got = [r for r in (p.update(f, layout.as_dict(), left) for f in ep.frames) if r is not None]
    assert got and all(r.object_name in left for r in got)
    i = got[-1].object_names.index(target)
    assert all(r.object_probabilities[i] == 0 and abs(sum(r.object_probabilities) - 1) < 1e-9 for r in got)
    assert any(r.goal_identified for r in got)          # the rule still runs on the objects left
    # without a restriction the reach toward the target is identified as the target
    p.reset()
    free = [r for r in (p.update(f, layout.as_dict()) for f in ep.frames) if r is not None]
    assert free[-1].object_name == target and free[-1].goal_identified
    assert p.update(ep.frames[-1], layout.as_dict(), set()) is None and "candidate" in p.last_skip


def test_an_object_dropping_out_keeps_the_episodes_evidence():
    layout, target, ep = _episode()
    p = IntentPredictor("set", goal_rule="calibrated")
    pos = layout.as_dict()
    other = next(n for n in layout.names if n != target)
    frames = [f for f in ep.frames if f.is_present]
    i = 0
    while not p.rule.evidence:          # until the minimum evidence (frames, palm travel) is seen
        p.update(frames[i], pos)
        i += 1
    n = p.rule.frames
    pos.pop(other)                      # the tracker stops reporting a picked object
    r = p.update(frames[i], pos)
    assert r.frame == n + 1 and p.rule.evidence and p.rule.consecutive <= 1 and other not in r.object_names


def test_tracked_objects_on_table_drops_what_the_tracker_no_longer_reports():
    t = TrackedObjects(timeout=1.0, keep_missing=True)
    t.update({"cup": [0.6, -0.3, -0.15], "cube": [0.6, -0.1, -0.15]}, 0.0)
    t.update({"cup": [0.6, -0.3, 0.10], "cube": [0.6, -0.1, -0.15]}, 0.5)     # lifted in the gripper
    t.update({"cube": [0.61, -0.1, -0.15]}, 1.6)
    assert set(t.current(2.0)) == {"cup", "cube"}          # a 3-object model keeps its input ...
    assert t.on_table(2.0) == {"cube"}                      # but the goal is not the cup
    assert np.allclose(t.current(2.0)["cup"], [0.6, -0.3, -0.15])    # ... where it stood on the table
    assert np.allclose(t.current(2.0)["cube"], [0.61, -0.1, -0.15])  # a tracked one where it is now
