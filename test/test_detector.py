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


def test_depth_features_are_shape_not_distance():
    # a plane facing the camera: no relief, normal along -z (x, y components 0), at any distance
    for z in (0.8, 1.6):
        f = D.depth_features(np.full((60, 80), z, np.float32))
        assert f.shape == (3, 60, 80) and np.abs(f).max() < 1e-4
    # a plane sloping away to the right: its normal points left (nx < 0), relief 0 inside
    u = np.arange(80, dtype=np.float32)
    d = np.tile(1.0 + 0.004 * u, (60, 1))
    f = D.depth_features(d)
    assert (f[1, 10:50, 10:70] < -0.05).all() and np.abs(f[2, 10:50, 10:70]).max() < 1e-3
    # a box on the plane stands out in the relief (nearer: negative); no depth: zeros
    d = np.ones((240, 320), np.float32)
    d[114:126, 154:166] = 0.96
    d[:5] = np.nan
    f = D.depth_features(d)
    assert f[0, 120, 160] < -0.3 and abs(f[0, 120, 20]) < 0.05 and not f[:, :5].any()
    # the same scene at twice the resolution gives the same features (fixed angular scale)
    d2 = np.kron(d, np.ones((2, 2), np.float32))
    f2 = D.depth_features(d2)
    assert abs(f2[0, 240, 320] - f[0, 120, 160]) < 0.1


def test_rgbd_model_starts_as_the_rgb_model():
    """expand_input: the depth channels start at zero weight, so fine-tuning an RGB model into an
    RGB-D one starts from exactly the RGB model's detections."""
    torch.manual_seed(0)
    cfg = {"min_size": 60, "max_size": 80}
    m3 = D.build_model(cfg).eval()
    m6 = D.build_model(dict(cfg, in_channels=6)).eval()
    m6.load_state_dict(D.expand_input(m3.state_dict(), 6))
    rgb = np.random.default_rng(0).integers(0, 255, (60, 80, 3), dtype=np.uint8)
    depth = np.random.default_rng(1).uniform(0.8, 1.2, (60, 80)).astype(np.float32)
    d3 = D.Detector(m3, score_threshold=0.0)
    d6 = D.Detector(m6, score_threshold=0.0)
    assert d6.uses_depth and not d3.uses_depth
    with torch.no_grad():
        x = torch.from_numpy(rgb).permute(2, 0, 1).float() / 255
        o3 = m3.backbone(m3.transform([x])[0].tensors)
        x6 = torch.cat([x, torch.from_numpy(D.depth_features(depth))])
        o6 = m6.backbone(m6.transform([x6])[0].tensors)
    for k in o3:
        assert torch.allclose(o3[k], o6[k], atol=1e-5)
    with pytest.raises(ValueError, match="depth"):
        d6.detect(rgb)
    with pytest.raises(ValueError, match="differ"):
        d6.detect(rgb, depth[:30])


def test_augment_rgbd_flips_the_normal_and_keeps_depth_channels_out_of_colour_changes():
    rgb, seg = synthetic(1)
    img = torch.from_numpy(rgb[0]).permute(2, 0, 1).float() / 255
    extra = torch.zeros(3, 60, 80)
    extra[1] = 0.5          # every normal points right
    x = torch.cat([img, extra])
    t = D.targets_from_seg(seg[0])
    p = {"p_flip": 1.0, "p_affine": 0.0, "p_blur": 0.0, "p_sharpen": 0.0, "p_colour": 1.0,
         "p_contrast": 1.0, "p_gain": 1.0, "p_texture": 1.0}
    y, t2 = A.augment(x, t["masks"], t["labels"], np.random.default_rng(0), p)
    assert y.shape == x.shape
    assert torch.allclose(y[4], torch.full((60, 80), -0.5)) and not y[3].any() and not y[5].any()
    assert torch.equal(t2["masks"], torch.flip(t["masks"], dims=[-1]))


def test_training_colours_never_reach_the_held_out_hues():
    import colorsys
    from tradedctl.perception import dataset as DS
    rng = np.random.default_rng(0)
    lo, hi = DS.HELDOUT_HUE
    for _ in range(300):
        for rgba in DS.random_appearance(rng, "train")["object_rgba"].values():
            h, s_, v = colorsys.rgb_to_hsv(*rgba[:3])
            assert s_ < 0.13 or not (lo <= h <= hi), (h, s_)
        for rgba in DS.random_appearance(rng, "heldout")["object_rgba"].values():
            h, s_, v = colorsys.rgb_to_hsv(*rgba[:3])
            assert DS.HELDOUT_TEST_HUE[0] - 1e-6 <= h <= DS.HELDOUT_TEST_HUE[1] + 1e-6 and s_ >= 0.4 - 1e-6
    sw = DS.random_appearance(rng, "swap")["object_rgba"]
    from tradedctl.scene.catalogue import CATALOGUE
    assert all(sw[n] != CATALOGUE[n].rgba for n in sw) and sorted(sw.values()) == sorted(
        c.rgba for c in CATALOGUE.values())


@pytest.fixture(scope="module")
def shipped():
    if not D.RGBD_WEIGHTS.is_file():
        pytest.skip("no shipped RGB-D weights")
    return D.Detector.load(D.RGBD_WEIGHTS)


def test_shipped_weights_name_objects_by_shape(shipped):
    """Pins the shipped RGB-D detector's behaviour on two fixed scenes of all seven objects, rendered
    here (half resolution, the head camera): in the catalogue's colours and painted in hues held
    out of its training, at least 6 of the 7 objects are found, none under a wrong name."""
    from tradedctl.perception.dataset import random_appearance
    from tradedctl.scene.camera import CameraModel
    from tradedctl.scene.catalogue import OBJECT_NAMES
    from tradedctl.sim.world import World
    w = World(seed=0, camera=CameraModel().scaled(2))
    try:
        for seed, app in ((5, "catalogue"), (6, "heldout")):
            w.set_scene(list(OBJECT_NAMES), seed=seed)
            w.set_appearance(**random_appearance(np.random.default_rng(seed), app))
            f = w.render()
            c = D.match_detections(shipped.detect(f.rgb, f.depth), f.seg)
            assert c["gt"] == 7 and c["wrong"] == 0 and c["correct"] >= 6, (app, c)
            assert c["false_pos"] <= 1, (app, c)
    finally:
        w.close()


def test_occluding_placement_puts_objects_in_front_of_each_other():
    """The partial-occlusion test set's placement: seeded, footprints apart, every object after the
    first nearer the camera (on the table) than some object placed before it."""
    from tradedctl.perception.dataset import occluding_placement
    from tradedctl.scene.camera import HEAD_CAMERA_EYE
    from tradedctl.scene.scenes import footprint, polygon_distance
    from tradedctl.geometry import rot_z  # noqa: F401  (the poses are rot_z yaws)
    eye = np.asarray(HEAD_CAMERA_EYE)
    names = ["cube", "jug", "cup", "teapot"]
    a = occluding_placement(names, np.random.default_rng(3), eye)
    b = occluding_placement(names, np.random.default_rng(3), eye)
    assert list(a) == list(b) and all(np.allclose(a[n], b[n]) for n in a)
    assert len(a) >= 2 and list(a)[0] == "cube"
    polys = {n: footprint(n) @ T[:2, :2].T + T[:2, 3] for n, T in a.items()}
    ks = list(a)
    for i, n in enumerate(ks):
        assert np.allclose(a[n][:3, 2], [0, 0, 1])                      # upright
        for m in ks[:i]:
            assert polygon_distance(polys[n], polys[m]) >= 0.005 - 1e-9
        if i:
            d = lambda k: np.linalg.norm(a[k][:2, 3] - eye[:2])     # noqa: E731
            assert any(d(n) < d(m) for m in ks[:i]), n


def test_cheap_occlusion_renders_screen_arm_poses_by_rays(tmp_path):
    """``--cheap`` occlusion renders (session 5): the arm poses screened by rays are within the joint
    limits, the home segmentation comes back with them, and a rendered set holds depth, poses and
    only the objects it placed; the placement's pruning keeps every draw (same seed, same scene)."""
    import json as _json
    from tradedctl.perception import dataset as DS
    from tradedctl.scene import baxter
    from tradedctl.scene.camera import CameraModel
    from tradedctl.sim.world import World
    w = World(seed=0, camera=CameraModel().scaled(2))
    try:
        w.set_object_poses(DS.occluding_placement(["jug", "cup", "cube"], np.random.default_rng(1),
                                                  w.camera.T_base_camera[:3, 3]), settle=0.02)
        home = w.joint_positions()
        poses, seg = DS.rays_arm_pose(w, list(w.bodies), np.random.default_rng(2), tries=8, keep=2)
        assert len(poses) == 2 and seg.shape == (240, 320)
        assert np.array_equal(seg, np.asarray(w.render().seg))          # arms home again
        assert all(abs(w.joint_positions()[n] - home[n]) < 1e-9 for n in home)
        for q in poses:
            for arm in ("left", "right"):
                lo, hi, _ = baxter.joint_limits(arm)
                v = np.array([q[n] for n in baxter.arm_joint_names(arm)])
                assert np.all(v >= np.asarray(lo) - 1e-9) and np.all(v <= np.asarray(hi) + 1e-9)
    finally:
        w.close()
    out = DS.generate(tmp_path / "occ", 3, 77, p_arms=1.0, appearance="train", camera="head",
                      occlude=True, region="table", cheap=True, arm_tries=6, progress=False)
    meta = _json.loads((out / "meta.json").read_text())
    assert meta["cheap"] is True and meta["arm_tries"] == 6
    seg, depth, poses = DS.load_shards(out, ("seg", "depth", "poses"))
    assert seg.shape == (3, 240, 320) and depth.shape == seg.shape
    for i in range(3):
        placed = {k + 1 for k in range(7) if np.isfinite(poses[i, k]).all()}
        seen = {int(c) for c in np.unique(seg[i]) if c}
        assert len(placed) >= 2 and seen <= placed, (placed, seen)


def test_ensemble_merges_raw_detections_best_first():
    from tradedctl.perception.detector import Detection, Ensemble

    class Fake:
        def __init__(self, dets, uses_depth):
            self.dets, self.uses_depth, self.got = dets, uses_depth, None

        def raw(self, rgb, depth=None):
            self.got = depth
            return list(self.dets)

    m = np.zeros((4, 4), bool)
    a = Fake([Detection(1, "cube", 0.6, np.zeros(4), m), Detection(2, "sphere", 0.3, np.zeros(4), m)], True)
    b = Fake([Detection(1, "cube", 0.9, np.zeros(4), m), Detection(3, "lego_toy", 0.7, np.zeros(4), m)], False)
    e = Ensemble([a, b], score_threshold=0.5)
    depth = np.ones((4, 4), np.float32)
    raw = e.raw(np.zeros((4, 4, 3), np.uint8), depth)
    assert [d.score for d in raw] == [0.9, 0.7, 0.6, 0.3]
    assert a.got is depth and b.got is None and e.uses_depth
    assert [(d.label, d.score) for d in e.detect(np.zeros((4, 4, 3), np.uint8), depth)] == [(1, 0.9), (3, 0.7)]


def test_train_on_several_sets_with_shares_and_own_validation_sets(tmp_path):
    """``--data a:share[:start],b:share`` draws each set's share of images per epoch (a share
    below 1 a subset, above 1 repeats); ``--val-data`` validates on sets of their own and keeps
    every set's figures in the exported history."""
    rgb, seg = synthetic(12, seed=1)
    write_shards(tmp_path / "a", rgb, seg)
    rgb2, seg2 = synthetic(4, seed=2)
    write_shards(tmp_path / "b", rgb2, seg2)
    write_shards(tmp_path / "v", *synthetic(3, seed=3))
    cfg = {"min_size": 60, "max_size": 80}
    # a: images 2..11 (10) at share 0.4 -> 4 an epoch; b: 4 images at share 2 -> 8: 12 an epoch, 3 steps
    model, state = TD.train(f"{tmp_path / 'a'}:0.4:2,{tmp_path / 'b'}:2", tmp_path / "run", epochs=1, batch=4,
                            seed=0, export=tmp_path / "w.pt", progress=False, config=cfg,
                            val_data=f"{tmp_path / 'v'},{tmp_path / 'a'}:0:2", paste=0.5)
    assert state["epoch"] == 1 and state["step"] == 3
    info = json.loads((tmp_path / "w.json").read_text())
    assert info["train_images"] == 14 and info["epoch_images"] == 12 and info["val_images"] == 5
    h = state["history"][-1]
    # --val-first: the starting weights are validated first and set the score to beat
    _, st2 = TD.train(f"{tmp_path / 'a'}:0.4:2", tmp_path / "run2", epochs=1, batch=4, seed=0,
                      progress=False, config=cfg, val_data=str(tmp_path / "v"), val_first=True)
    assert len(st2["history"]) == 2 and st2["history"][0]["loss"] is None and st2["history"][0]["step"] == 0
    assert set(h["val_sets"]) == {str(tmp_path / "v"), f"{tmp_path / 'a'}:0:2"}
    assert h["val_sets"][str(tmp_path / "v")]["gt"] == 9


def test_table_region_places_objects_nearer_the_robot():
    """``--region table`` (issue 17): the scenes and the occlusion placement use the whole table
    front, nearer the robot than the scenes' region, and stay on the table."""
    from tradedctl.perception.dataset import REGIONS, occluding_placement, region_ranges
    from tradedctl.scene import workspace
    from tradedctl.scene.camera import HEAD_CAMERA_EYE
    from tradedctl.scene.scenes import footprint, place
    (x0, x1), (y0, y1) = region_ranges("table")
    assert region_ranges("placement") == (workspace.PLACEMENT_X, workspace.PLACEMENT_Y)
    assert x0 < workspace.PLACEMENT_X[0] and y0 < workspace.PLACEMENT_Y[0]
    with pytest.raises(ValueError):
        region_ranges("floor")
    edge = workspace.TABLE_CENTER[0] - workspace.TABLE_SIZE[0] / 2
    xs = []
    for s in range(6):
        p = place(["cube", "cup", "bowl"], s, *REGIONS["table"], gap=0.01)
        xs += [T[0, 3] for T in p.values()]
        o = occluding_placement(["cube", "jug", "cup"], np.random.default_rng(s),
                                np.asarray(HEAD_CAMERA_EYE), region="table", first=(0.62, -0.3))
        for n, T in o.items():
            poly = footprint(n) @ T[:2, :2].T + T[:2, 3]
            assert poly[:, 0].min() >= edge - 1e-9, n
        assert np.all(np.abs(next(iter(o.values()))[:2, 3] - (0.62, -0.3)) <= 0.05 + 1e-9)
    assert min(xs) < workspace.PLACEMENT_X[0]


def test_tilted_cameras_draw_the_pitch_nearer_the_test_conditions():
    """``--camera tilted`` (session 7): random cameras pitched 20-60 deg, most of them 25-40 deg;
    ``random`` keeps its 10-60 deg draws."""
    from tradedctl.perception.dataset import random_camera_pose

    def pitches(mode):
        rng = np.random.default_rng(3)
        return np.array([np.degrees(np.arcsin(-random_camera_pose(rng, mode)[2, 2])) for _ in range(300)])
    p = pitches("tilted")
    assert p.min() >= 20.0 - 1e-6 and p.max() <= 60.0 + 1e-6
    assert np.mean((p >= 25.0) & (p <= 40.0)) > 0.6
    r = pitches("random")
    assert r.min() < 20.0 and np.mean((r >= 25.0) & (r <= 40.0)) < 0.45
    with pytest.raises(ValueError):
        random_camera_pose(np.random.default_rng(0), "sideways")


def test_paste_occluder_hides_part_of_an_object_and_keeps_depth_in_front():
    """Copy-paste occlusion: a class the image lacks is pasted over part of one of its objects;
    the segmentation names the pasted pixels, the hidden object keeps the rest, and the pasted
    depth lies in front of the object it hides."""
    from tradedctl.perception.dataset import paste_occluder
    h, w = 60, 80
    rgb = np.full((h, w, 3), 90, np.uint8)
    seg = np.zeros((h, w), np.uint8)
    seg[20:40, 30:50] = 3
    rgb[seg == 3] = (200, 0, 0)
    depth = np.full((h, w), 1.2, np.float32)
    depth[seg == 3] = 1.0
    srgb = np.full((h, w, 3), 50, np.uint8)
    sseg = np.zeros((h, w), np.uint8)
    sseg[5:17, 5:17] = 5
    srgb[sseg == 5] = (0, 0, 250)
    sdep = np.full((h, w), 0.9, np.float32)
    r2, s2, d2 = paste_occluder(rgb, seg, depth, srgb, sseg, sdep, np.random.default_rng(0))
    hidden = 1 - np.count_nonzero(s2 == 3) / 400
    assert 0.03 <= hidden <= 0.9
    assert np.count_nonzero(s2 == 5) >= 40 and np.all(r2[s2 == 5] == (0, 0, 250))
    assert np.all(d2[(s2 == 5) & (seg == 3)] < 1.0)
    assert np.array_equal(seg, np.where(seg == 3, 3, 0))      # inputs untouched
    # nothing to paste: the image already has every class the source has
    r3, s3, _ = paste_occluder(rgb, seg, depth, srgb, np.where(sseg == 5, 3, 0).astype(np.uint8), sdep,
                               np.random.default_rng(0))
    assert s3 is seg
