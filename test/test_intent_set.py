"""The per-object set model, the calibrated goal rule, calibration, the node's object list (no ROS)."""
import numpy as np
import pytest
import torch

from tradedctl.intent import calibration, dataset, models
from tradedctl.intent.goal import CalibratedGoalRule, GoalRule, make_rule
from tradedctl.intent.hand import LeapMapping
from tradedctl.intent.layout import random_layout
from tradedctl.intent.predictor import IntentPredictor, predict_set
from tradedctl.intent.setmodel import IntentSet, N_HAND, N_OBJECT, goal_evidence, object_heights
from tradedctl.intent.users_b import SimulatedUserB
from tradedctl.ros.intent import TrackedObjects

torch.set_num_threads(1)


@pytest.mark.parametrize("committed,object_hand", [(False, "all"), (False, "transport"), (False, "no_speed"),
                                                    (True, None)])
def test_set_model_is_invariant_to_object_order(committed, object_hand):
    m = models.load("set")[0] if committed else IntentSet(16, object_hand).eval()
    rng = np.random.default_rng(0)
    h = torch.as_tensor(rng.normal(size=(4, N_HAND)), dtype=torch.float32)
    _assert_order_invariant(m, h, rng)
    # padding with masked objects changes nothing
    o, lo, ld, lp, ldp = _padded(m, h, rng)
    assert torch.allclose(lo, lp[:, :3], atol=1e-5) and torch.allclose(ld, ldp, atol=1e-5)


def _assert_order_invariant(m, h, rng, check=None):
    """m's logits for 1, 2, 5 and 7 random objects follow a permutation of the objects (the
    direction's do not move); ``check(o, lo, ld)`` looks further at each."""
    for n in (1, 2, 5, 7):
        o = torch.as_tensor(rng.normal(size=(4, n, N_OBJECT)), dtype=torch.float32)
        perm = torch.as_tensor(rng.permutation(n))
        with torch.no_grad():
            lo, ld = m(h, o)
            lo2, ld2 = m(h, o[:, perm])
        assert lo.shape == (4, n)
        assert torch.allclose(lo[:, perm], lo2, atol=1e-5) and torch.allclose(ld, ld2, atol=1e-5)
        if check is not None:
            check(o, lo, ld)


def _padded(m, h, rng):
    """3 random objects o, m's logits for them, and for them padded with 2 masked ones."""
    o = torch.as_tensor(rng.normal(size=(4, 3, N_OBJECT)), dtype=torch.float32)
    pad = torch.cat([o, torch.zeros(4, 2, N_OBJECT)], 1)
    mask = torch.tensor([[True] * 3 + [False] * 2] * 4)
    with torch.no_grad():
        lo, ld = m(h, o)
        lp, ldp = m(h, pad, mask)
    return o, lo, ld, lp, ldp


def _object_head_ignores(m, perturb, seed):
    """Random hand (6, N_HAND) and object (6, 4, N_OBJECT) features; ``perturb(h2, rng)`` changes
    a copy of the hand's in place: the object logits must not move, the direction logits must.
    Returns h, o and the unperturbed logits."""
    rng = np.random.default_rng(seed)
    h = torch.as_tensor(rng.normal(size=(6, N_HAND)), dtype=torch.float32)
    o = torch.as_tensor(rng.normal(size=(6, 4, N_OBJECT)), dtype=torch.float32)
    h2 = h.clone()
    perturb(h2, rng)
    with torch.no_grad():
        lo, ld = m(h, o)
        lo2, ld2 = m(h2, o)
    assert torch.allclose(lo, lo2, atol=1e-6)
    assert not torch.allclose(ld, ld2, atol=1e-4)
    return h, o, lo, ld


def test_transport_object_head_ignores_the_palm_posture(tmp_path):
    """object_hand="transport": the object scores do not move when only the palm's posture
    (normal, direction and their change) does; the direction head does read it. It
    survives a save / load."""
    from tradedctl.intent.setmodel import COL_POSTURE
    torch.manual_seed(0)
    m = IntentSet(16, "transport").eval()

    def posture(h2, rng):
        h2[:, COL_POSTURE] += torch.as_tensor(rng.normal(size=(6, 12)), dtype=torch.float32)
    h, o, lo, _ = _object_head_ignores(m, posture, seed=1)
    models.save(m, {}, tmp_path)
    m2, meta = models.load("set", tmp_path)
    assert meta["object_hand"] == "transport" and m2.object_hand == "transport"
    with torch.no_grad():
        assert torch.allclose(m2(h, o)[0], lo)


def test_no_speed_object_head_ignores_the_palm_speed_and_training_noise_is_training_only(tmp_path):
    """object_hand="no_speed" (session 8b): the object scores do not move when only the
    palm's lagged displacements do; the direction head does read them; it survives a save /
    load. Dropout and input noise act in training mode only: in eval mode a model with
    them gives the same numbers as the same weights without them (nothing to save)."""
    from tradedctl.intent.setmodel import COL_SPEED
    torch.manual_seed(0)
    m = IntentSet(16, "no_speed", dropout=0.3, input_noise=0.5).eval()

    def speed(h2, rng):
        h2[:, COL_SPEED] *= 3.0
    h, o, lo, ld = _object_head_ignores(m, speed, seed=2)
    models.save(m, {}, tmp_path)
    m2, meta = models.load("set", tmp_path)
    assert meta["object_hand"] == "no_speed" and m2.dropout == 0.0 and m2.input_noise == 0.0
    with torch.no_grad():
        assert torch.allclose(m2(h, o)[0], lo) and torch.allclose(m2(h, o)[1], ld)
        m.train()
        assert not torch.allclose(m(h, o)[0], lo, atol=1e-4)     # noisy in training


@pytest.mark.parametrize("n", [2, 7])
def test_set_streaming_equals_batch_any_number_of_objects(n):
    layout = random_layout(3, n=n)
    ep = SimulatedUserB("normal", 2203).episode(layout, layout.names[-1], "right", seed=5)
    p = IntentPredictor("set", goal_rule="calibrated")
    got = [r for r in (p.update(f, layout.as_dict()) for f in ep.frames) if r is not None]
    assert len(got) == sum(f.is_present for f in ep.frames)
    seq = dataset.to_set_sequence(ep, p.mapping)
    po, pd, net_obj = predict_set(p.model, seq, p.T_object, p.T_direction, p.geometry, net_obj=True)
    assert (net_obj is None) == (not p.geometry)
    assert np.allclose(po, [r.object_probabilities for r in got], atol=1e-4)
    assert np.allclose(pd, [r.direction_probabilities for r in got], atol=1e-4)
    assert np.allclose(seq.travel, [r.travel for r in got], atol=1e-6)
    assert got[-1].object_names == layout.names
    # the batch rule and the streaming rule agree on the first goal
    shown = goal_evidence(seq.hand, seq.objects, po.argmax(1), pd.argmax(1), heights=object_heights(seq.names),
                          net_obj=net_obj)
    j = calibration.first_fire(p.rule, po, pd, seq.travel, shown)
    first = next((i for i, r in enumerate(got) if r.goal_identified), None)
    assert j == first
    if j is not None:
        assert j + 1 >= p.rule.min_frames + p.rule.stable and seq.travel[j] >= p.rule.min_travel
        assert shown[j - p.rule.stable + 1:j + 1].all()       # the hand showed the direction throughout


def test_three_object_models_still_want_three():
    p = IntentPredictor("mlp", goal_rule="paper")
    ep = SimulatedUserB("normal", 1).episode(random_layout(1, n=5), random_layout(1, n=5).names[0], "top", seed=0)
    assert p.update(ep.frames[0], random_layout(1, n=5).as_dict()) is None and "3" in p.last_skip
    q = IntentPredictor("set")
    assert q.update(ep.frames[0], {}) is None and "no object" in q.last_skip
    assert q.update(ep.frames[0], {"cup": [0.6, -0.3, -0.15]}).object_names == ["cup"]


def test_calibrated_rule_waits_for_evidence_confidence_and_stability():
    r = CalibratedGoalRule(stable_frames=5, p_object=0.8, p_direction=0.9, min_frames=10, min_travel=0.05)
    # confident from the first frame, but neither enough frames nor travel yet
    assert not any(r.update((0, 1), 0.99, 0.99, 0.0) for _ in range(20))
    out = [r.update((0, 1), 0.99, 0.99, 0.06) for _ in range(5)]
    assert out == [False] * 4 + [True]
    r.reset()
    for _ in range(11):
        r.update((0, 1), 0.99, 0.5, 0.1)         # the direction is not confident: no count
    assert r.consecutive == 0
    assert not r.update((0, 1), 0.99, 0.95, 0.1) and r.consecutive == 1
    assert not r.update((1, 1), 0.99, 0.95, 0.1) and r.consecutive == 1    # a new pair starts over
    assert r.earliest_frames == 15
    r.reset()
    for _ in range(11):
        r.update((0, 1), 0.99, 0.99, 0.1, direction_ok=False)   # the hand does not show it yet
    assert r.consecutive == 0 and not r.identified
    assert CalibratedGoalRule(direction_gate=False).update((0, 1), 1, 1, 1, False) is False
    assert isinstance(make_rule("paper"), GoalRule) and make_rule("calibrated", p_object=0.7).p_object == 0.7
    with pytest.raises(ValueError):
        make_rule("greedy")
    with pytest.raises(ValueError):
        CalibratedGoalRule(p_object=1.5)


def test_vectorised_rule_equals_the_streaming_rule():
    rng = np.random.default_rng(1)
    for _ in range(100):
        n = int(rng.integers(30, 300))
        po = np.repeat(rng.dirichlet([0.3] * 4, size=n // 8 + 1), 8, axis=0)[:n]
        pd = np.repeat(rng.dirichlet([0.3] * 2, size=n // 5 + 1), 5, axis=0)[:n]
        tr = np.cumsum(rng.uniform(0, 0.001, n))
        r = CalibratedGoalRule(int(rng.integers(1, 20)), rng.uniform(0.3, 0.9), rng.uniform(0.5, 0.9),
                               int(rng.integers(0, 60)), rng.uniform(0, 0.08))
        pairs = list(zip(po.argmax(1).tolist(), pd.argmax(1).tolist()))
        shown = rng.random(n) < 0.8
        assert calibration.first_fire(r, po, pd, tr, shown) == r.first(pairs, po.max(1), pd.max(1), tr, shown)


def test_temperature_and_ece():
    rng = np.random.default_rng(2)
    y = rng.integers(0, 3, 4000)
    z = rng.normal(size=(4000, 3))
    z[np.arange(4000), y] += 1.0
    T = calibration.fit_temperature([3.0 * z], [y])          # over-confident logits -> T ~ 3
    assert 2.2 < T < 3.8
    p = calibration.softmax(3.0 * z)
    ok = p.argmax(1) == y
    assert calibration.ece(calibration.softmax(3.0 * z, T).max(1), ok) < calibration.ece(p.max(1), ok)


def test_tracked_objects_drop_out_and_new_scenes_replace():
    t = TrackedObjects(timeout=1.0)
    t.update({"cup": [0, 0, 0], "bowl": [1, 0, 0], "cube": [2, 0, 0]}, 0.0)
    t.update({"cup": [0, 0, 0], "bowl": [1, 0, 0]}, 0.5)          # the cube left the tracker output
    assert sorted(t.current(0.9)) == ["bowl", "cube", "cup"]
    assert sorted(t.current(1.2)) == ["bowl", "cup"]               # ... longer than the timeout
    assert sorted(t.current(3.0)) == ["bowl", "cup"]               # a silent tracker drops nothing more
    t.update({"jug": [0, 1, 0], "teapot": [1, 1, 0]}, 1.3)         # no name in common: a new scene
    assert sorted(t.current(1.3)) == ["jug", "teapot"]
    assert sorted(t.current(1.25)) == ["bowl", "cup"]             # a late frame of the old scene
    keep = TrackedObjects(timeout=1.0, keep_missing=True)
    keep.update({"cup": [0, 0, 0]}, 0.0)
    keep.update({"jug": [0, 1, 0]}, 5.0)
    assert sorted(keep.current(9.0)) == ["cup", "jug"]


def test_goal_geometry_is_per_object_and_fits_a_known_mixing():
    """The goal geometry (setmodel.goal_geometry) depends on each object's own features only, so
    object_logits is equivariant to the objects' order; progress is the share of the way
    covered to the nearer aim point; fit_geometry recovers the mixing it was drawn from."""
    from tradedctl.intent.calibration import fit_geometry
    from tradedctl.intent.setmodel import AIMS, GEOMETRY_TERMS, GEOMETRY_TERMS_S7, MAG, goal_geometry, object_logits
    rng = np.random.default_rng(0)
    o = rng.normal(size=(50, 4, N_OBJECT)).astype(np.float32)
    hand = rng.normal(size=(50, N_HAND)).astype(np.float32)
    perm = [2, 0, 3, 1]
    lo = rng.normal(size=(50, 4))
    # the session-8 default terms (approach headings: they read the hand) and session 7's
    for terms in (GEOMETRY_TERMS, GEOMETRY_TERMS_S7):
        g = goal_geometry(o, terms=terms, hand=hand)
        assert g.shape == (50, 4, len(terms))
        assert np.allclose(goal_geometry(o[:, perm], terms=terms, hand=hand), g[:, perm])
        geo = {"terms": list(terms), "net_scale": 0.5, "weights": [3.0, 1.0, -0.5, 0.7]}
        assert np.allclose(object_logits(lo[:, perm], o[:, perm], 2.0, geo, hand=hand),
                           object_logits(lo, o, 2.0, geo, hand=hand)[:, perm])
    # a session-7 model's metadata gives its mixing (no hand needed)
    assert np.allclose(object_logits(lo, o, 2.0, geo), 0.5 * lo + g @ np.array(geo["weights"]))
    with pytest.raises(ValueError):          # the default terms need the hand
        goal_geometry(o)
    # a model calibrated before the 1/6 s heading (session 6: three terms, no "terms" key or its three)
    old = {"net_scale": 0.5, "weights": [3.0, 1.0, -0.5]}
    want = 0.5 * lo + g[..., :3] @ np.array(old["weights"])
    assert np.allclose(object_logits(lo, o, 2.0, old), want)
    assert np.allclose(object_logits(lo, o, 2.0, dict(old, terms=list(GEOMETRY_TERMS_S7[:3]))), want)
    # each term is the one its name says: the 1/6 s heading is the larger cosine of columns 10-11
    assert np.allclose(goal_geometry(o, terms=("heading_sixth",))[..., 0], o[..., 10:12].max(-1))
    with pytest.raises(ValueError):
        object_logits(lo, o, 2.0, dict(old, terms=["progress", "no_such_term", "heading_half"]))
    with pytest.raises(ValueError):
        object_logits(lo, o, 2.0, dict(old, terms=list(GEOMETRY_TERMS_S7)))     # 4 terms, 3 weights
    assert np.allclose(object_logits(lo, o, 2.0, None), lo / 2.0)
    # the palm at an object's upper aim point: its progress share is d / (d + 5 cm)
    one = np.zeros((1, 1, N_OBJECT))
    q = np.array([0.3, 0.1, 0.0])
    one[0, 0, 4:7] = MAG * q                                  # reference -> object
    one[0, 0, 0:3] = -MAG * AIMS[0]                           # palm -> object: the palm at the aim
    d = np.linalg.norm(q + AIMS[0])
    assert np.isclose(goal_geometry(one, terms=("progress",))[0, 0, 0], d / (d + 0.05))
    # labels drawn from a known mixing: the fit comes back near it
    Z, G, Y = [], [], []
    for _ in range(40):
        lo_i, g_i = rng.normal(size=(60, 3)), rng.normal(size=(60, 3, 3))
        z = 0.7 * lo_i + g_i @ np.array([2.0, -1.0, 0.5])
        p = np.exp(z - z.max(1, keepdims=True))
        p /= p.sum(1, keepdims=True)
        Y.append(np.array([rng.choice(3, p=pi) for pi in p]))
        Z.append(lo_i); G.append(g_i)
    a, w = fit_geometry(Z, G, Y)
    assert abs(a - 0.7) < 0.15 and np.allclose(w, [2.0, -1.0, 0.5], atol=0.3)
    # the catalogue's grab points: the cube's top one 3 cm above its 4 cm, an unknown name the AIMS
    from tradedctl.intent.setmodel import grab_offsets
    g = grab_offsets(["cube", "no_such_thing"])
    assert np.allclose(g[0, 0], [0, 0, 0.07]) and g[0, 1, 1] < -0.035 and np.allclose(g[1], AIMS)


def test_with_a_goal_geometry_the_network_must_name_the_goal_object_too():
    """goal_evidence(net_obj=...): a frame whose mixed arg-max object is not the network's own
    first object does not show the goal."""
    from tradedctl.intent.setmodel import goal_evidence as ge
    layout = random_layout(3, n=3)
    seq = dataset.to_set_sequence(SimulatedUserB("normal", 2203).episode(layout, layout.names[0], "right", seed=5),
                                  LeapMapping())
    heights = object_heights(seq.names)
    base = ge(seq.hand, seq.objects, 0, 1, heights=heights)
    assert base[-1]
    assert np.array_equal(ge(seq.hand, seq.objects, 0, 1, heights=heights, net_obj=np.zeros(len(base), int)), base)
    assert not ge(seq.hand, seq.objects, 0, 1, heights=heights, net_obj=np.ones(len(base), int)).any()


def test_geometry_inputs_keep_the_order_invariance_and_survive_save_load(tmp_path):
    """A model trained with goal-geometry inputs (IntentSet(geometry_inputs=...), session 8):
    the terms are computed inside forward from the features, the hand's and the grab points, so
    the model is still invariant to the objects' order (the grab points permuted with them); the
    inputs survive a save / load, and a model saved before them (no ``geometry_inputs`` key)
    loads without. The approach headings: a palm moving straight at an object's pre-grasp point
    scores ~1 for it; the 1/2 s and 1/6 s ones need the hand."""
    from tradedctl.intent.setmodel import APPROACH_OUT, APPROACH_TERMS, MAG, goal_geometry, grab_offsets
    torch.manual_seed(0)
    terms = ("progress",) + APPROACH_TERMS
    m = IntentSet(16, geometry_inputs=terms).eval()
    rng = np.random.default_rng(3)
    names = ["cup", "jug", "cube", "bowl", "no_such_thing"]
    h = torch.as_tensor(rng.normal(size=(4, N_HAND)), dtype=torch.float32)
    o = torch.as_tensor(rng.normal(size=(4, 5, N_OBJECT)), dtype=torch.float32)
    off = grab_offsets(names)
    perm = rng.permutation(5)
    with torch.no_grad():
        lo, ld = m(h, o, offsets=off)
        lo2, ld2 = m(h, o[:, perm], offsets=off[perm])
        lo3, _ = m(h, o, offsets=None)
    assert torch.allclose(lo[:, perm], lo2, atol=1e-5) and torch.allclose(ld, ld2, atol=1e-5)
    assert not torch.allclose(lo, lo3, atol=1e-4)          # the grab points matter
    models.save(m, {}, tmp_path)
    m2, meta = models.load("set", tmp_path)
    assert tuple(meta["geometry_inputs"]) == terms and m2.geometry_inputs == terms
    with torch.no_grad():
        assert torch.allclose(m2(h, o, offsets=off)[0], lo)
    meta.pop("geometry_inputs")
    (tmp_path / "intent_set.json").write_text(__import__("json").dumps(meta))
    with pytest.raises(RuntimeError):                        # the weights want 6 more inputs
        models.load("set", tmp_path)
    assert models.load("set")[0].geometry_inputs == ()       # the committed model
    with pytest.raises(ValueError):
        IntentSet(16, geometry_inputs=("no_such_term",))
    # one object ahead of a palm heading for its top pre-grasp point (object features by hand)
    one = np.zeros((1, 1, N_OBJECT))
    goff = grab_offsets(["cube"])
    rest_to_obj = np.array([0.3, 0.0, -0.1])
    pre = rest_to_obj + goff[0, 0] + APPROACH_OUT[0]
    palm = 0.5 * pre                                          # half way there, in a straight line
    one[0, 0, 0:3], one[0, 0, 4:7] = MAG * (rest_to_obj - palm), MAG * rest_to_obj
    hand = np.zeros((1, N_HAND))
    hand[0, 3:6] = hand[0, 6:9] = MAG * 0.1 * pre / np.linalg.norm(pre)
    g = goal_geometry(one, goff, APPROACH_TERMS[:3], hand)
    assert np.all(g > 0.85), g
    assert np.isclose(goal_geometry(one, goff, ("grab_distance",))[0, 0, 0],
                      MAG * min(np.linalg.norm(rest_to_obj - palm + goff[0, k]) for k in range(2)))
    with pytest.raises(ValueError):
        goal_geometry(one, goff, ("approach_half",))


def test_geometry_input_model_streams_as_in_batch(tmp_path):
    """The streaming predictor gives a geometry-input model's batch numbers (the grab points
    passed in both paths)."""
    from tradedctl.intent.setmodel import APPROACH_TERMS
    torch.manual_seed(1)
    m = IntentSet(16, geometry_inputs=("progress",) + APPROACH_TERMS).eval()
    base = models.load("set")[1]
    models.save(m, {k: base[k] for k in ("temperature_object", "temperature_direction", "rule", "geometry",
                                         "mapping")}, tmp_path)
    layout = random_layout(4, n=4)
    ep = SimulatedUserB("normal", 2204).episode(layout, layout.names[1], "top", seed=2)
    p = IntentPredictor("set", goal_rule="calibrated", model_dir=tmp_path)
    got = [r for r in (p.update(f, layout.as_dict()) for f in ep.frames) if r is not None]
    seq = dataset.to_set_sequence(ep, p.mapping)
    po, pd = predict_set(p.model, seq, p.T_object, p.T_direction, p.geometry)
    assert np.allclose(po, [r.object_probabilities for r in got], atol=1e-4)
    assert np.allclose(pd, [r.direction_probabilities for r in got], atol=1e-4)


def test_training_regularisers_run_and_the_default_recipe_is_unchanged():
    """train_set.train with the session-8b options (AdamW weight decay, dropout, input noise,
    speed scaling of the lagged displacements) trains and returns an eval-mode model; with
    them off, two runs of the same seed give the same weights (no extra random numbers)."""
    from tradedctl.intent import train_set
    mapping = LeapMapping()
    layout = random_layout(3, n=3)
    seqs = [dataset.to_set_sequence(SimulatedUserB("normal", 2204).episode(layout, layout.names[i], "top", seed=i),
                                    mapping) for i in range(3)]
    kw = dict(epochs=1, hidden=8, stride=8, progress=False, patience=1)
    m1, _ = train_set.train(seqs, seqs[:1], **kw)
    m2, _ = train_set.train(seqs, seqs[:1], **kw)
    assert all(torch.equal(a, b) for a, b in zip(m1.state_dict().values(), m2.state_dict().values()))
    m3, info = train_set.train(seqs, seqs[:1], weight_decay=0.05, dropout=0.2, input_noise=0.2,
                               speed_scale=(0.5, 2.0), **kw)
    assert not m3.training and m3.dropout == 0.2 and len(info["history"]) == 1
    lo, ld = train_set.logits(m3, seqs[0])
    assert np.isfinite(lo).all() and np.isfinite(ld).all()
    assert not all(torch.equal(a, b) for a, b in zip(m1.state_dict().values(), m3.state_dict().values()))


def _members(k, hidden=16):
    out = []
    for s in range(k):
        torch.manual_seed(10 + s)
        out.append(IntentSet(hidden).eval())
    return out


@pytest.mark.parametrize("pool", ["logit", "prob"])
def test_ensemble_pools_its_members_is_order_invariant_and_survives_save_load(tmp_path, pool):
    """IntentSetEnsemble (session 9): the pooled logits are the members' mean log-softmax
    (``logit``) or the log of their mean probabilities (``prob``); the pool keeps the order
    invariance and the masking; saved and loaded as one model, while metadata without
    ``ensemble`` (the committed model's) still loads one IntentSet."""
    from tradedctl.intent.setmodel import IntentSetEnsemble
    mem = _members(3)
    e = IntentSetEnsemble(mem, pool).eval()
    rng = np.random.default_rng(3)
    h = torch.as_tensor(rng.normal(size=(4, N_HAND)), dtype=torch.float32)

    def pooled(o, lo, ld):
        with torch.no_grad():
            outs = [m(h, o) for m in mem]
        for head, got in ((0, lo), (1, ld)):
            p = torch.stack([torch.softmax(x[head], -1) for x in outs])
            want = torch.log(p).mean(0) if pool == "logit" else torch.log(p.mean(0))
            assert torch.allclose(torch.softmax(got, -1), torch.softmax(want, -1), atol=1e-5)
    _assert_order_invariant(e, h, rng, pooled)
    o, lo, ld, lp, ldp = _padded(e, h, rng)
    assert torch.allclose(torch.softmax(lo, -1), torch.softmax(lp, -1)[:, :3], atol=1e-5)
    assert torch.allclose(ld, ldp, atol=1e-5) and (lp[:, 3:] < -1e8).all()
    models.save(e, {"ensemble": {"init_seeds": [10, 11, 12]}}, tmp_path)
    e2, meta = models.load("set", tmp_path)
    assert isinstance(e2, IntentSetEnsemble) and len(e2.members) == 3 and e2.pool == pool and not e2.training
    assert meta["ensemble"] == {"init_seeds": [10, 11, 12], "members": 3, "pool": pool}
    with torch.no_grad():
        assert all(torch.equal(a, b) for a, b in zip(e(h, o), e2(h, o)))
    single = models.load("set")[0]
    assert isinstance(single, IntentSet) and not hasattr(single, "members")
    with pytest.raises(ValueError):
        IntentSetEnsemble([IntentSet(16), IntentSet(8)])
    with pytest.raises(ValueError):
        IntentSetEnsemble(mem, "median")


def test_ensemble_streams_as_in_batch(tmp_path):
    """The streaming predictor gives an ensemble's batch numbers (3 and 5 objects)."""
    from tradedctl.intent.setmodel import IntentSetEnsemble
    base = models.load("set")[1]
    models.save(IntentSetEnsemble(_members(2)), {k: base[k] for k in ("temperature_object", "temperature_direction",
                                                                       "rule", "geometry", "mapping")}, tmp_path)
    for n in (3, 5):
        layout = random_layout(5, n=n)
        ep = SimulatedUserB("normal", 2205).episode(layout, layout.names[0], "right", seed=3)
        p = IntentPredictor("set", goal_rule="calibrated", model_dir=tmp_path)
        assert len(p.model.members) == 2
        got = [r for r in (p.update(f, layout.as_dict()) for f in ep.frames) if r is not None]
        seq = dataset.to_set_sequence(ep, p.mapping)
        po, pd = predict_set(p.model, seq, p.T_object, p.T_direction, p.geometry)
        assert np.allclose(po, [r.object_probabilities for r in got], atol=1e-4)
        assert np.allclose(pd, [r.direction_probabilities for r in got], atol=1e-4)


def test_ensemble_from_trained_members_checks_their_data_and_recipe(tmp_path):
    """train_set._pooled (``--ensemble-from``): members of the same families, data seed and
    recipe pool into one ensemble carrying their recipe and seeds; a member trained on other
    data or with another recipe is refused."""
    from tradedctl.intent import train_set
    from tradedctl.intent.setmodel import IntentSetEnsemble
    recipe = {"epochs": 3, "lr": 1e-3, "dropout": 0.0}
    dirs = []
    for i, m in enumerate(_members(2)):
        d = tmp_path / f"m{i}"
        models.save(m, dict(recipe, families=["b"], seed=0, init_seed=i, episodes=10, best_epoch=0), d)
        dirs.append(d)
    e, info, n = train_set._pooled(dirs, ["b"], 0, "logit")
    assert isinstance(e, IntentSetEnsemble) and len(e.members) == 2 and n == 10
    assert info["ensemble"]["init_seeds"] == [0, 1] and info["lr"] == 1e-3
    with pytest.raises(SystemExit):
        train_set._pooled(dirs, ["a"], 0, "logit")
    with pytest.raises(SystemExit):
        train_set._pooled(dirs, ["b"], 1, "logit")
    models.save(_members(1)[0], dict(recipe, families=["b"], seed=0, init_seed=5, episodes=10, lr=2e-3),
                tmp_path / "m2")
    with pytest.raises(SystemExit):
        train_set._pooled(dirs + [tmp_path / "m2"], ["b"], 0, "logit")


def test_the_checkpoint_keeps_the_training_recipe(tmp_path):
    """train_set.train(ckpt=, ckpt_args=) saves the recipe with the checkpoint, which
    ``--finish`` then records (session 9: the shipped cross-family models' metadata said
    stride 4 for a --stride 8 run finished with --finish)."""
    from tradedctl.intent import train_set
    layout = random_layout(3, n=3)
    seqs = [dataset.to_set_sequence(SimulatedUserB("normal", 2204).episode(layout, layout.names[i], "top", seed=i),
                                    LeapMapping()) for i in range(2)]
    recipe = {"stride": 8, "epochs": 5, "init_seed": 3}
    train_set.train(seqs, seqs[:1], epochs=1, hidden=8, stride=8, progress=False, patience=1,
                    ckpt=tmp_path / "intent_set.ckpt", ckpt_args=recipe)
    ck = torch.load(tmp_path / "intent_set.ckpt", weights_only=False)
    assert ck["args"] == recipe and ck["best"] is not None and len(ck["hist"]) == 1


def _two_episodes_with_changes(layout, user):
    """Frames of two reaches (3 and 4 objects: one appears), the second after an episode gap, with a
    NaN frame, a picked object (not a candidate) and an object leaving the tracker's list inside
    them: [(frame, positions, candidates)]."""
    import dataclasses
    pos = layout.as_dict()
    three = {n: pos[n] for n in layout.names[:3]}
    ep1 = user.episode(layout, layout.names[0], "right", seed=4)
    ep2 = user.episode(layout, layout.names[2], "top", seed=5)
    items = [(f, three if i < len(ep1.frames) // 2 else pos, None) for i, f in enumerate(ep1.frames)]
    bad = dataclasses.replace(ep1.frames[len(ep1.frames) // 3], palm_velocity=np.full(3, np.nan))
    items.insert(len(items) // 3, (bad, pos, None))
    t0 = ep1.frames[-1].t + 1.0
    for i, f in enumerate(ep2.frames):
        g = dataclasses.replace(f, t=f.t + t0)
        if i < len(ep2.frames) // 3:
            items.append((g, pos, set(layout.names[1:])))                              # names[0] picked
        else:
            items.append((g, {n: pos[n] for n in layout.names[1:]}, None))             # and gone from the list
    return items


@pytest.mark.parametrize("ensemble", [False, True])
def test_bursts_give_the_frame_by_frame_answers(tmp_path, ensemble):
    """update_many (session 11: the intent node catching up on queued frames): bursts of 7 and 64
    frames give every frame the probabilities, pair, run and goal that update gives it frame by
    frame, through an episode gap, a NaN frame, a new object, a picked one and one leaving the
    list; the committed model and an ensemble (each member reads each frame alone)."""
    model_dir = None
    if ensemble:
        from tradedctl.intent.setmodel import IntentSetEnsemble
        base = models.load("set")[1]
        import copy
        net = models.load("set")[0]                    # two members: the committed net and a perturbed copy
        other = copy.deepcopy(net)
        torch.manual_seed(3)
        with torch.no_grad():
            for w in other.parameters():
                w.add_(0.01 * torch.randn_like(w))
        models.save(IntentSetEnsemble([net, other]), {k: base[k] for k in (
            "temperature_object", "temperature_direction", "rule", "geometry", "mapping")}, tmp_path)
        model_dir = tmp_path
    layout = random_layout(6, n=4)
    items = _two_episodes_with_changes(layout, SimulatedUserB("normal", 2207))
    ref = IntentPredictor("set", goal_rule="calibrated", model_dir=model_dir)
    want = [ref.update(*it) for it in items]
    want_skips = [ref.last_skip]
    assert sum(r is None for r in want) >= 2 and any(r is not None and r.goal_identified for r in want)
    assert not ensemble or ref.geometry           # the goal evidence's network agreement is exercised
    for burst in (7, 64):                       # 1: update itself, the reference
        p = IntentPredictor("set", goal_rule="calibrated", model_dir=model_dir)
        got, skips = [], []
        for k in range(0, len(items), burst):
            got += p.update_many(items[k:k + burst])
            skips += p.last_skips
        assert len(got) == len(want) and skips[-1] == want_skips[-1]
        for w, g in zip(want, got):
            assert (w is None) == (g is None)
            if w is None:
                continue
            assert g.object_names == w.object_names and (g.object_name, g.direction) == (w.object_name, w.direction)
            assert np.allclose(g.object_probabilities, w.object_probabilities, atol=1e-6, rtol=0)
            assert np.allclose(g.direction_probabilities, w.direction_probabilities, atol=1e-6, rtol=0)
            assert (g.consecutive, g.goal_identified, g.frame, g.travel) == (w.consecutive, w.goal_identified,
                                                                            w.frame, w.travel)
        assert [i for i, r in enumerate(got) if r is not None and r.goal_identified] == \
            [i for i, r in enumerate(want) if r is not None and r.goal_identified]
