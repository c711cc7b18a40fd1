"""Detector, augmentation and training code on tiny synthetic data (no sim)."""
import json

import numpy as np
import pytest
import torch

from tradedctl.perception import augment as A
from tradedctl.perception import detector as D
from tradedctl.perception import train_detector as TD


def synthetic(n=12, seed=0, h=60, w=80):
    rng = np.random.default_rng(seed)
    rgb = np.full((n, h, w, 3), 90, np.uint8)
    seg = np.zeros((n, h, w), np.uint8)
    colours = {1: (220, 20, 20), 2: (20, 60, 230), 5: (20, 190, 60)}
    for i in range(n):
        for c, col in colours.items():
            y, x = rng.integers(2, h - 14), rng.integers(2, w - 14)
            rgb[i, y:y + 10, x:x + 10] = col
            seg[i, y:y + 10, x:x + 10] = c
    return rgb, seg


def write_shards(root, rgb, seg):
    root.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(root / "shard_00000.npz", rgb=rgb, seg=seg)


def test_targets_and_matching():
    rgb, seg = synthetic(1)
    t = D.targets_from_seg(seg[0])
    assert sorted(t["labels"].tolist()) == [1, 2, 5]
    assert t["masks"].shape == (3, 60, 80) and (t["boxes"][:, 2] > t["boxes"][:, 0]).all()
    m1 = seg[0] == 1
    dets = [D.Detection(1, "cube", 0.9, np.zeros(4), m1),
            D.Detection(2, "sphere", 0.8, np.zeros(4), seg[0] == 5),   # wrong class
            D.Detection(3, "lego_toy", 0.7, np.zeros(4), np.zeros_like(m1))]  # matches nothing
    c = D.match_detections(dets, seg[0], min_pixels=5)
    assert c.pop("pairs") == [(1, 1), (2, 0), (5, 2)]
    assert c == {"gt": 3, "classified": 2, "correct": 1, "wrong": 1, "false_pos": 1}
    r = D.detection_rates([c])
    assert r["detection_rate"] == pytest.approx(200 / 3) and r["error_rate"] == pytest.approx(50)


def test_augment_keeps_masks_and_boxes_consistent():
    rgb, seg = synthetic(1)
    img = torch.from_numpy(rgb[0]).permute(2, 0, 1).float() / 255
    t = D.targets_from_seg(seg[0])
    for k in range(10):
        im2, t2 = A.augment(img, t["masks"], t["labels"], np.random.default_rng(k))
        assert im2.shape == img.shape and float(im2.min()) >= 0 and float(im2.max()) <= 1
        for m, b in zip(t2["masks"], t2["boxes"]):
            ys, xs = torch.nonzero(m, as_tuple=True)
            assert b.tolist() == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
    # seeded
    a1 = A.augment(img, t["masks"], t["labels"], np.random.default_rng(3))[0]
    a2 = A.augment(img, t["masks"], t["labels"], np.random.default_rng(3))[0]
    assert torch.equal(a1, a2)


def test_train_resume_export_load(tmp_path):
    rgb, seg = synthetic(12)
    write_shards(tmp_path / "data", rgb, seg)
    cfg = {"min_size": 60, "max_size": 80}
    model, state = TD.train(tmp_path / "data", tmp_path / "run", epochs=1, batch=4, seed=0,
                            n_val=2, export=tmp_path / "w.pt", progress=False, config=cfg)
    assert state["epoch"] == 1 and state["step"] == 3
    assert (tmp_path / "run" / "last.pt").is_file() and (tmp_path / "w.pt").is_file()
    info = json.loads((tmp_path / "w.json").read_text())
    assert info["seed"] == 0 and info["train_images"] + info["val_images"] == 12
    # resume continues the schedule
    _, state2 = TD.train(tmp_path / "data", tmp_path / "run", epochs=2, batch=4, seed=0, n_val=2,
                         resume=True, progress=False, config=cfg)
    assert state2["epoch"] == 2 and state2["step"] == 6
    det = D.Detector.load(tmp_path / "w.pt", score_threshold=0.0)
    out = det.detect(rgb[0])
    assert isinstance(out, list)
    for d in out:
        assert d.mask.shape == (60, 80) and 1 <= d.label <= 7
    with pytest.raises(ValueError):
        det.detect(np.zeros((60, 80)))
    with pytest.raises(FileNotFoundError):
        D.Detector.load(tmp_path / "missing.pt")


def test_shipped_weights_load_if_present():
    if not D.DEFAULT_WEIGHTS.is_file():
        pytest.skip("no shipped weights yet")
    det = D.Detector.load()
    assert det.detect(np.zeros((240, 320, 3), np.uint8)) is not None
