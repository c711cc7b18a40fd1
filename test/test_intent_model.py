"""Goal rule, the committed models, the streaming predictor and its bad-input handling (no ROS)."""
import subprocess
import sys

import numpy as np
import pytest
import torch

from tradedctl.intent import dataset, models
from tradedctl.intent.goal import GoalRule
from tradedctl.intent.hand import HandFrame, LeapMapping
from tradedctl.intent.layout import Layout
from tradedctl.intent.predictor import IntentPredictor, predict_sequence
from tradedctl.intent.users import SimulatedUser

torch.set_num_threads(1)
POS = {"cube": [0.56, -0.08, -0.15], "cup": [0.64, -0.32, -0.15], "bowl": [0.58, -0.58, -0.15]}
LAYOUT = Layout.from_dict({k: np.array(v) for k, v in POS.items()})


def test_goal_rule_ignores_k_then_needs_t_consecutive():
    r = GoalRule(consecutive_frames=5, ignored_frames=10)
    assert not any(r.update((1, 0)) for _ in range(10))
    assert r.consecutive == 0
    out = [r.update((1, 0)) for _ in range(5)]
    assert out == [False] * 4 + [True] and r.consecutive == 5
    assert not r.update((2, 0)) and r.consecutive == 1
    r.reset()
    assert r.frames == 0 and not r.identified
    assert r.earliest_frames == 15
    assert r.first([(1, 0)] * 20) == 14 and r.first([(1, 0)] * 14) is None
    with pytest.raises(ValueError):
        GoalRule(0, 3)


def test_paper_mlp_shape_and_committed_weights_are_small():
    m, meta = models.load("mlp")
    linears = [l for l in m.body if isinstance(l, torch.nn.Linear)]
    assert [l.out_features for l in linears] == [64, 64, 64]
    assert m.obj.out_features == 3 and m.dir.out_features == 2
    assert meta["episodes"] >= 350
    for k in models.MODEL_KINDS:
        assert models.paths(k)[0].stat().st_size < 1_000_000


@pytest.mark.parametrize("kind", models.THREE_OBJECT_KINDS)
def test_streaming_equals_batch_and_finds_the_goal(kind):
    ep = SimulatedUser("normal", 203).episode(LAYOUT, "cup", "top", seed=5)
    p = IntentPredictor(kind, goal_rule="paper")
    res = [p.update(f, POS) for f in ep.frames]
    got = [r for r in res if r is not None]
    assert len(got) == sum(f.is_present for f in ep.frames)
    seq = dataset.to_sequence(ep, p.mapping)
    po, _ = predict_sequence(p.model, seq.X)
    assert np.allclose(po, np.array([r.object_probabilities for r in got]), atol=1e-4)
    goals = [r for r in got if r.goal_identified]
    assert goals and (goals[0].object_name, goals[0].direction) == ("cup", "top")
    assert goals[0].frame >= 300 + 80 and goals[0].consecutive == 80
    assert got[-1].object_names == ["cube", "cup", "bowl"]


def test_bad_input_is_skipped_or_resets():
    p = IntentPredictor("mlp", consecutive_frames=3, ignored_frames=2, goal_rule="paper")
    f = SimulatedUser("normal", 1).episode(LAYOUT, "bowl", "right", seed=1).frames
    assert p.update(HandFrame(t=0.0, is_present=False), POS) is None and "is_present" in p.last_skip
    bad = HandFrame(t=0.0, palm_center=np.array([np.nan, 0.2, 0.0]))
    assert p.update(bad, POS) is None and "NaN" in p.last_skip
    assert p.update(f[0], {"cube": POS["cube"], "cup": POS["cup"]}) is None and "3" in p.last_skip
    assert p.update(f[0], dict(POS, cup=[np.nan, 0, 0])) is None
    assert p.update(f[0], {"a": "xyz", "b": 1, "c": None}) is None
    r = [p.update(fr, POS) for fr in f[:20] if fr.is_present]
    assert r[-1].frame == len(r)
    back = HandFrame(**{**f[5].__dict__})            # time goes backwards -> new episode
    assert p.update(back, POS).frame == 1
    later = HandFrame(**{**f[6].__dict__, "t": f[6].t + 5.0})  # a long gap -> new episode
    assert p.update(later, POS).frame == 1
    other = dict(POS)
    other["jug"] = other.pop("bowl")
    assert p.update(HandFrame(**{**f[7].__dict__, "t": f[6].t + 5.01}), other).frame == 1


def test_experiment_quick_prints_result(tmp_path):
    out = subprocess.run([sys.executable, "-m", "tradedctl.experiments.intent", "--quick", "--out",
                          str(tmp_path)], capture_output=True, text=True, timeout=300,
                         env={**__import__("os").environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    assert lines[-1].startswith("RESULT ")
    assert "paper" in lines[1] and "79.4" in lines[1]
    kv = dict(x.split("=") for x in lines[-1].split()[1:])
    for k in ("object_acc", "direction_acc", "object_ceiling", "direction_ceiling", "object_acc_moving",
              "direction_acc_moving", "object_100_at", "direction_final"):
        float(kv[k])
    assert float(kv["object_acc_moving"]) > 60 and float(kv["direction_final"]) > 60
    assert float(kv["object_acc"]) <= float(kv["object_ceiling"]) + 1e-6 or float(kv["object_acc"]) < 100
    assert (tmp_path / "intent_accuracy.png").stat().st_size > 1000


def test_gru_heading_inputs_read_zero_at_rest_and_the_distance_moved():
    m, _ = models.load("gru")
    palm0 = np.array([0.0, 0.2, 0.0])
    aim = LeapMapping().to_leap(np.asarray(POS["cup"]))
    step = (aim - palm0) / np.linalg.norm(aim - palm0)
    frames = [HandFrame(t=i / 180.0, palm_center=palm0 + (0.0 if i < 40 else 0.0005 * (i - 40)) * step)
              for i in range(140)]
    from tradedctl.intent.features import features
    X = torch.as_tensor(features(frames, LAYOUT.positions, LeapMapping()))[None]
    with torch.no_grad():
        inp, _ = m._inputs(X, None)
    head = inp[0, :, -m.N_HEADING:].numpy()
    assert np.abs(head[:40]).max() < 1e-5                  # at rest: no heading, nothing moved
    moved_base = np.linalg.norm(LeapMapping().to_base(frames[-1].palm_center) - LeapMapping().to_base(palm0))
    assert head[-1, 6] == pytest.approx(moved_base * m.MAG[0], rel=1e-3)
    assert np.all(np.abs(head[-1, :6]) <= 1.0) and head[-1, :6].max() > 0.5
