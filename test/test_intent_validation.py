"""experiments.intent_validation (session 10): the validation figures the cross-family choices
are made on, through the test benchmark's own scoring (no ROS)."""
import numpy as np

from tradedctl.intent import dataset, models
from tradedctl.intent.hand import LeapMapping
from tradedctl.intent.layout import random_layout
from tradedctl.intent.predictor import predict_set
from tradedctl.intent.users_b import SimulatedUserB


def test_validation_figures_are_the_benchmarks_and_the_nll_is_the_true_objects():
    from tradedctl.experiments import intent_families, intent_validation
    m, meta = models.load("set")
    seqs = []
    for i, n in enumerate((2, 3, 5)):
        layout = random_layout(40 + i, n=n)
        ep = SimulatedUserB("normal", 3101 + i).episode(layout, layout.names[i % n], ("top", "right")[i % 2], seed=i)
        seqs.append(dataset.to_set_sequence(ep, LeapMapping(), "b"))
    r = intent_validation.evaluate(m, meta, seqs)
    bench, _ = intent_families.score(m, meta, seqs, "calibrated")
    for k in ("frame_object", "frame_direction", "decided", "both"):
        assert r[k] == bench[k]
    want = []
    for s in seqs:
        po, _ = predict_set(m, s, meta["temperature_object"], meta["temperature_direction"], meta["geometry"])
        want.append(-np.log(po[s.index >= s.onset, s.obj]))
    assert np.isclose(r["nll"], np.concatenate(want).mean()) and 0 < r["nll"] < np.log(5)
    assert r["episodes"] == 3


def test_the_extra_validation_persons_are_apart_from_every_other_split():
    u0, n, l0 = dataset.SPLITS["validation_extra"]
    persons = set(range(u0, u0 + n))
    layouts = {l0 + 1000 * i + j for i in range(n) for j in range(12)}
    for split, (v0, vn, w0) in dataset.SPLITS.items():
        if split == "validation_extra":
            continue
        assert not persons & set(range(v0, v0 + vn)), split
        assert not layouts & {w0 + 1000 * i + j for i in range(vn) for j in range(12)}, split
