"""Shape evidence names the objects when the paint lies (perception.shape_labels)."""
import numpy as np
import open3d as o3d
import pytest
import trimesh

from tradedctl import geometry as G
from tradedctl.perception import shape_labels as S
from tradedctl.perception.detector import Detection
from tradedctl.scene.camera import CameraModel, camera_pose, HEAD_CAMERA_TARGET
from tradedctl.scene.catalogue import OBJECT_NAMES, load_mesh

# the seven objects upright on a table, apart, around the head camera's target
SPOTS = [(-0.20, -0.18), (0.0, -0.18), (0.20, -0.18), (-0.22, 0.10), (0.02, 0.12), (0.24, 0.12),
         (0.0, 0.36)]


def _scene(pitch_deg, yaw_seed=0, noise_seed=None, names=OBJECT_NAMES, extra=(), table_size=(1.6, 1.6),
           spots=None, floor=False):
    """A raycast RGB-D scene: ``names`` upright on a table around the head camera's target (at
    ``spots``, default SPOTS), ``extra`` meshes (base frame, segmented as background), with
    ``floor`` a floor 0.7 m below the table. Returns (camera, depth, class-id segmentation, up axis
    in the camera frame)."""
    cam = CameraModel().scaled(2)
    T_bc = camera_pose(pitch_deg, 1.1)
    cam = cam.with_pose(T_bc)
    rng = np.random.default_rng(yaw_seed)
    scene = o3d.t.geometry.RaycastingScene()
    tgt = np.asarray(HEAD_CAMERA_TARGET, float)
    table = trimesh.creation.box((table_size[0], table_size[1], 0.02))
    table.apply_translation([tgt[0], tgt[1], tgt[2] - 0.01])
    ground = trimesh.creation.box((6.0, 6.0, 0.02))
    ground.apply_translation([tgt[0], tgt[1], tgt[2] - 0.71])
    ids = {}
    for g in [table] + ([ground] if floor else []) + list(extra):
        ids[scene.add_triangles(np.asarray(g.vertices, np.float32), np.asarray(g.faces, np.uint32))] = 0
    spots = SPOTS if spots is None else spots
    for k, name in enumerate(OBJECT_NAMES):
        if name not in names:
            continue
        m = load_mesh(name).copy()
        m.apply_transform(G.make_pose(G.rot_z(rng.uniform(0, 2 * np.pi))))
        m.apply_translation([tgt[0] + spots[k][0], tgt[1] + spots[k][1], tgt[2] - m.bounds[0, 2]])
        ids[scene.add_triangles(np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32))] = k + 1
    d = cam.rays().reshape(-1, 3)
    d_base = d @ T_bc[:3, :3].T
    o = np.broadcast_to(T_bc[:3, 3], d_base.shape)
    hit = scene.cast_rays(o3d.core.Tensor(np.hstack([o, d_base]).astype(np.float32)))
    t = hit["t_hit"].numpy()
    gid = hit["geometry_ids"].numpy()
    depth = np.where(np.isfinite(t), t, np.nan).reshape(cam.height, cam.width).astype(np.float32)
    seg = np.array([ids.get(int(g), 0) if np.isfinite(tt) else 0 for g, tt in zip(gid, t)]).reshape(depth.shape)
    if noise_seed is not None:
        depth = cam.add_noise(depth, np.random.default_rng(noise_seed))
    up = T_bc[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    return cam, depth, seg, up


def _lying_detections(seg):
    """Every object detected with its true mask but confidently named as the next object in the
    catalogue (score 0.9), its own name a weak second guess (0.1)."""
    out = []
    for c in range(1, 8):
        m = seg == c
        ys, xs = np.nonzero(m)
        box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
        wrong = c % 7 + 1
        out.append(Detection(wrong, OBJECT_NAMES[wrong - 1], 0.9, box, m))
        out.append(Detection(c, OBJECT_NAMES[c - 1], 0.1, box, m))
    return out


@pytest.mark.parametrize("pitch,noise", [(58.5, None), (35.0, 3), (60.0, 4)])
def test_shape_overrules_a_confident_wrong_name(pitch, noise):
    cam, depth, seg, up = _scene(pitch, yaw_seed=int(pitch), noise_seed=noise)
    assert all((seg == c).sum() > 30 for c in range(1, 8))
    dets = S.label_by_shape(_lying_detections(seg), depth, cam, up, score_threshold=0.5)
    named = {d.name: d for d in dets}
    assert sorted(named) == sorted(OBJECT_NAMES)
    for c, name in enumerate(OBJECT_NAMES, 1):
        assert S._iou(named[name].mask, seg == c) > 0.99, f"{name} given to another object"


def test_without_the_up_axis_the_detector_names_stand():
    cam, depth, seg, up = _scene(58.5)
    dets = S.label_by_shape(_lying_detections(seg), depth, cam, None, score_threshold=0.5)
    for d in dets:
        true = int(np.bincount(seg[d.mask]).argmax())
        assert d.label == true % 7 + 1


def test_shape_evidence_of_sphere_and_cube():
    cam, depth, seg, up = _scene(58.5, noise_seed=1)
    other = seg > 0
    ev = {n: S.describe(seg == c, depth, cam, up, others=other & (seg != c))
          for c, n in enumerate(OBJECT_NAMES, 1)}
    for n in ("cube", "sphere"):
        assert abs(ev[n].top - 0.04) < 0.01
    assert abs(ev["jug"].top - 0.18) < 0.02 and abs(ev["cup"].top - 0.10) < 0.02
    assert ev["sphere"].roundness < ev["cube"].roundness
    ll_s, ll_c = S.shape_loglik(ev["sphere"]), S.shape_loglik(ev["cube"])
    i_s, i_c = OBJECT_NAMES.index("sphere"), OBJECT_NAMES.index("cube")
    assert ll_s[i_s] > ll_s[i_c] + 2 and ll_c[i_c] > ll_c[i_s] + 2


def test_regions_merge_names_of_one_object_and_need_objectness():
    m = np.zeros((20, 20), bool)
    m[5:10, 5:10] = True
    box = np.array([5, 5, 10, 10], float)
    regs = S.regions([Detection(1, "cube", 0.8, box, m), Detection(2, "sphere", 0.3, box, m),
                      Detection(3, "lego_toy", 0.3, box, np.roll(m, 8, axis=1))], 0.5)
    assert len(regs) == 1
    assert regs[0].scores[0] == pytest.approx(0.8) and regs[0].scores[1] == pytest.approx(0.3)
    # unsure of the name, sure of the object: cube 0.45 + sphere 0.37 + lego 0.2 is one region
    regs = S.regions([Detection(1, "cube", 0.45, box, m), Detection(2, "sphere", 0.37, box, m),
                      Detection(3, "lego_toy", 0.2, box, m), Detection(4, "teapot", 0.3, box, ~m)], 0.5)
    assert len(regs) == 1 and regs[0].objectness == pytest.approx(1.0) and regs[0].best == pytest.approx(0.45)


def test_an_unsure_region_takes_only_a_name_left_free():
    """Named after the confident regions, never with a name one of them took, and dropped when
    it lies on a confident region (a part of that object)."""
    cam, depth, seg, up = _scene(45.0)
    dets = []
    for c, name in ((1, "cube"), (2, "sphere")):                 # confident and right
        mm = seg == c
        ys, xs = np.nonzero(mm)
        dets.append(Detection(c, name, 0.9, np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float), mm))
    mm = seg == 3                                                 # the lego, unsure: cube 0.3 + lego 0.25
    ys, xs = np.nonzero(mm)
    b = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
    dets += [Detection(1, "cube", 0.3, b, mm), Detection(3, "lego_toy", 0.25, b, mm)]
    part = seg == 1                                               # a part of the cube, seen again
    rows = np.nonzero(part)[0]
    part[: int(np.percentile(rows, 67))] = False                 # its lowest third: IoU < 0.5
    ys, xs = np.nonzero(part)
    dets += [Detection(4, "teapot", 0.3, np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float), part),
             Detection(5, "cup", 0.3, np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float), part)]
    # the scene holds all seven objects: the depth residual (session 10) would find the four nobody
    # detected; this test is about the unsure regions, so it is off here
    from tradedctl.perception import residual as R
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(R, "RESIDUAL", 0)
        out = S.label_by_shape(dets, depth, cam, up, 0.5)
    names = sorted(d.name for d in out)
    assert names == ["cube", "lego_toy", "sphere"], names


def test_a_confident_name_outweighs_a_misread_shape_but_not_a_clear_one():
    """The score floor (session 5): a detection of score 0.99 keeps its name against shape evidence
    that prefers another class by 4.2 (a table misread at pitch 30, seen on the validation set),
    and loses it where the shape rules its class out (the cap sum of two terms, 12)."""
    m = np.zeros((4, 4), bool)
    sc = np.zeros(7)
    sc[OBJECT_NAMES.index("sphere")] = 0.99
    reg = S.Region(m, np.zeros(4), sc, 0.99)
    ll = np.full(7, -6.0)
    ll[OBJECT_NAMES.index("sphere")], ll[OBJECT_NAMES.index("lego_toy")] = -6.6, -2.4
    assert S.assign([reg], [ll]) == {0: OBJECT_NAMES.index("sphere") + 1}
    ll[OBJECT_NAMES.index("sphere")] = -2.4 - 2 * S.CAP
    assert S.assign([reg], [ll]) == {0: OBJECT_NAMES.index("lego_toy") + 1}
    # the old floor (0.02) let the misread shape win
    ll[OBJECT_NAMES.index("sphere")] = -6.6
    assert S.assign([reg], [ll], floor=0.02) == {0: OBJECT_NAMES.index("lego_toy") + 1}


def test_a_false_region_does_not_push_a_clear_one_off_its_name():
    """Session 6 (issue 17), seen on the validation set of seed 5301: a teapot detected at 1.00
    whose shape fits, and a false detection (teapot 0.59, no other class fits it). Made to name
    both, the assignment gave the teapot's name to the false region and called the teapot a
    cup; with the unnamed option (``drop``) the false region is left out instead."""
    m = np.zeros((4, 4), bool)
    t, cup = OBJECT_NAMES.index("teapot"), OBJECT_NAMES.index("cup")
    sa, sb = np.zeros(7), np.zeros(7)
    sa[t], sb[t] = 1.0, 0.59
    a, b = S.Region(m, np.zeros(4), sa, 1.0), S.Region(m, np.zeros(4), sb, 0.59)
    la, lb = np.full(7, -12.0), np.full(7, -12.0)
    la[t], la[cup] = -0.6, -1.1
    lb[t] = -1.6
    assert S.assign([a, b], [la, lb]) == {0: cup + 1, 1: t + 1}
    assert S.assign([a, b], [la, lb], drop=S.DROP) == {0: t + 1}
    # alone, a poorly fitting region keeps its best name
    assert S.assign([b], [lb], drop=S.DROP) == {0: t + 1}


def test_a_mask_that_spills_past_the_object_reads_the_objects_shape(monkeypatch):
    """Session 8 (issue 17), seen on pitch-25-35 validation renders (seed 8101): the detector's
    mask of a small object spills a few pixels past its outline onto the table behind it, whose
    points made a 4 cm cube 8-12 cm tall and 13-33 cm wide. The shape is read on the mask's part
    on one surface (:func:`surface_piece`); without the cut (``DEPTH_JUMP`` 0) it is not."""
    from scipy.ndimage import binary_dilation
    cam, depth, seg, up = _scene(30.0, noise_seed=2)
    other = seg > 0
    c = OBJECT_NAMES.index("cube") + 1
    spill = binary_dilation(seg == c, iterations=3)
    assert np.count_nonzero(spill & (seg != c)) > 0.3 * np.count_nonzero(seg == c)
    ev = S.describe(spill, depth, cam, up, others=other & ~spill)
    assert abs(ev.top - 0.04) < 0.01 and ev.extent < S._max_extent("cube") + S.EXTENT_TOL
    ll = S.shape_loglik(ev)
    assert int(np.argmax(ll)) in (OBJECT_NAMES.index("cube"), OBJECT_NAMES.index("lego_toy"))
    monkeypatch.setattr(S, "DEPTH_JUMP", 0.0)
    ev0 = S.describe(spill, depth, cam, up, others=other & ~spill)
    assert ev0.extent > 0.08


def test_a_top_lower_than_a_class_counts_less_than_a_higher_one():
    """Session 8: a partly hidden jug shows a lower top than its own (an arm over its upper part);
    no object shows a higher top than its own. Below a class's height the sigma is HEIGHT_LOW
    times wider."""
    jug = OBJECT_NAMES.index("jug")
    H = S._resting_heights("jug")[0]
    sig = S.HEIGHT_SIGMA + S.HEIGHT_REL * H
    lo = S.shape_loglik(S.ShapeEvidence(500, H - 2 * sig, 0.10, float("nan"), 0.002))[jug]
    hi = S.shape_loglik(S.ShapeEvidence(500, H + 2 * sig, 0.10, float("nan"), 0.002))[jug]
    assert hi == pytest.approx(-2.0)
    assert lo == pytest.approx(-2.0 / S.HEIGHT_LOW ** 2)


def _det(c, score, mask):
    ys, xs = np.nonzero(mask)
    return Detection(c, OBJECT_NAMES[c - 1], score, np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float),
                     mask)


def test_a_region_under_the_threshold_is_named_where_its_shape_confirms_it(monkeypatch):
    """Session 9 (issue 17), seen on pitch-25-35 validation renders: half-hidden objects the detector
    proposes only under the score threshold. With the low-score path on (LOW_OBJECTNESS), a region of
    objectness 0.35 is named when it lies on no kept region, its class is free and its shape fits that
    class (the jug, 18 cm tall); not when the shape says otherwise (a "cube" 0.35 on the cup, 10 cm),
    nor when it lies on a kept region (a "teapot" 0.35 on the confident sphere)."""
    from tradedctl.perception import residual as R
    monkeypatch.setattr(R, "RESIDUAL", 0)       # all seven stand there: the depth residual would add the rest
    cam, depth, seg, up = _scene(35.0, noise_seed=5)
    ids = {n: OBJECT_NAMES.index(n) + 1 for n in OBJECT_NAMES}
    dets = [_det(ids["sphere"], 0.9, seg == ids["sphere"]),
            _det(ids["jug"], 0.35, seg == ids["jug"]),
            _det(ids["cube"], 0.35, seg == ids["cup"]),
            _det(ids["teapot"], 0.35, seg == ids["sphere"])]
    with monkeypatch.context() as mp:
        mp.setattr(S, "LOW_OBJECTNESS", 1.0)
        assert [d.name for d in S.label_by_shape(dets, depth, cam, up, 0.5)] == ["sphere"]
    assert S.LOW_OBJECTNESS <= 0.35 < 0.5 and S.LOW_PROPOSED
    out = {d.name: d for d in S.label_by_shape(dets, depth, cam, up, 0.5)}
    assert sorted(out) == ["jug", "sphere"], sorted(out)
    assert S._iou(out["jug"].mask, seg == ids["jug"]) > 0.99


def test_a_region_named_with_a_class_not_asked_for_takes_a_requested_one_the_detector_and_shape_support():
    """for_the_request: a cube-named region becomes the requested, missing lego when the detector
    proposed the lego there (score >= REQUEST_SCORE) and its shape fits; a requested name found
    elsewhere, a weak score or a poor shape leaves the labels as they were."""
    m = np.zeros((8, 8), bool)
    m[2:5, 2:5] = True

    def reg(scores):
        s = np.zeros(len(OBJECT_NAMES))
        for n, v in scores.items():
            s[OBJECT_NAMES.index(n)] = v
        return S.Region(m, np.array([2, 2, 5, 5], float), s, float(s.max()))

    cube, lego, jug = (OBJECT_NAMES.index(n) + 1 for n in ("cube", "lego_toy", "jug"))
    regs = [reg({"jug": 1.0}), reg({"cube": 0.7, "lego_toy": 0.36})]
    ll = np.full(len(OBJECT_NAMES), -5.0)
    good = [ll, np.where(np.arange(len(OBJECT_NAMES)) == lego - 1, 0.0, -0.5)]
    lab = {0: jug, 1: cube}
    assert S.for_the_request(regs, good, lab, [jug, lego]) == {0: jug, 1: lego}
    assert lab == {0: jug, 1: cube}                                       # the input is not changed
    assert S.for_the_request(regs, good, lab, [jug, cube]) == lab         # the cube was asked for
    poor = [ll, np.where(np.arange(len(OBJECT_NAMES)) == lego - 1, -3.0, -0.5)]
    assert S.for_the_request(regs, poor, lab, [jug, lego]) == lab         # the lego's shape does not fit
    weak = [reg({"jug": 1.0}), reg({"cube": 0.7, "lego_toy": 0.2})]
    assert S.for_the_request(weak, good, lab, [jug, lego]) == lab         # the lego's score is too weak


def test_an_episode_scene_finds_the_requested_lego_behind_the_jug():
    """Table III's episode seed 3 (jug, lego_toy, sphere): the lego, partly behind the jug, is read
    as a cube by the detector (0.70 against 0.36); asked for the scene's three objects, the
    initializer finds all three, the lego within 3 cm."""
    from tradedctl.control.episode import episode_objects
    from tradedctl.perception.detector import Detector
    from tradedctl.perception.initializer import ObjectInitializer
    from tradedctl.sim.world import World
    names = episode_objects(3)
    w = World(seed=3, noise=True)
    try:
        w.reset_robot("right")
        w.set_scene(names, seed=3)
        fr = w.render()
        res = ObjectInitializer(Detector.load(None)).find(fr.rgb, fr.depth, names, camera=w.camera)
        truth = w.object_poses()
        T_bc = w.camera.T_base_camera
        assert not res.missing, res.missing
        err = {f.name: float(np.linalg.norm((T_bc @ f.T_mesh)[:3, 3] - truth[f.name][:3, 3])) for f in res.found}
        assert set(err) == set(names) and max(err.values()) < 0.03, err
    finally:
        w.close()


def _toward_camera():
    """Unit vectors in the table plane (base x, y): toward the head camera's eye from its target,
    and sideways."""
    from tradedctl.scene.camera import HEAD_CAMERA_EYE
    d = (np.asarray(HEAD_CAMERA_EYE, float) - np.asarray(HEAD_CAMERA_TARGET, float))[:2]
    d /= np.linalg.norm(d)
    return d, np.array([-d[1], d[0]])


def test_a_hidden_object_the_detector_does_not_propose_is_found_in_the_depth_residual():
    """Session 10 (issue 17): the jug stands behind the cup, partly hidden, and the detector
    proposes nothing there; the cup's mask spills 3 pixels onto it. The depth points above the
    table that no named region's surface piece explains make a cluster whose shape is the jug's
    (18 cm tall): it is named jug, its mask the jug's visible part, its score under the detector's
    threshold. Without the residual step (RESIDUAL 0) only the three detected objects are named."""
    from scipy.ndimage import binary_dilation
    from tradedctl.perception import residual as R
    d, side = _toward_camera()
    ids = {n: OBJECT_NAMES.index(n) + 1 for n in OBJECT_NAMES}
    spots = list(SPOTS)
    spots[ids["jug"] - 1] = (0.0, 0.0)
    spots[ids["cup"] - 1] = tuple(0.14 * d + 0.01 * side)
    spots[ids["cube"] - 1] = tuple(-0.2 * side + 0.1 * d)
    spots[ids["bowl"] - 1] = tuple(0.25 * side + 0.05 * d)
    names = ["cube", "cup", "jug", "bowl"]
    cam, depth, seg, up = _scene(35.0, noise_seed=5, names=names, spots=spots)
    alone = _scene(35.0, noise_seed=5, names=["jug"], spots=spots)[2]
    shown = np.count_nonzero(seg == ids["jug"]) / np.count_nonzero(alone == ids["jug"])
    assert 0.5 < shown < 0.9, shown                            # the cup hides a part of it
    dets = [_det(ids["cube"], 0.9, seg == ids["cube"]), _det(ids["bowl"], 0.9, seg == ids["bowl"]),
            _det(ids["cup"], 0.95, binary_dilation(seg == ids["cup"], iterations=3))]
    out = {x.name: x for x in S.label_by_shape(dets, depth, cam, up, 0.5)}
    assert sorted(out) == ["bowl", "cube", "cup", "jug"], sorted(out)
    assert S._iou(out["jug"].mask, seg == ids["jug"]) > 0.8
    assert 0 < out["jug"].score < 0.5                          # trusted less than any detection
    assert not (out["jug"].mask & (seg == ids["cup"])).any()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(R, "RESIDUAL", 0)
        assert sorted(x.name for x in S.label_by_shape(dets, depth, cam, up, 0.5)) == ["bowl", "cube", "cup"]


def test_the_depth_residual_names_no_gripper_over_the_table_no_pillar_beside_it_and_no_table_edge():
    """Session 10: a gripper-like box hovering 3-10 cm over the table (a cup's height and width),
    a pillar beside the table (the robot's body; it rises from the floor to 45 cm above the
    table and leaves the image), and the table's edge and the floor in view. The detector
    proposes the cube and the sphere; the residual step names nothing else. The hovering box is
    kept out by the standing test (the table seen *behind* its lower outline): without it
    (RES_STAND 0) it would be named cup."""
    from tradedctl.perception import residual as R
    d, side = _toward_camera()
    tgt = np.asarray(HEAD_CAMERA_TARGET, float)
    grip = trimesh.creation.box((0.09, 0.07, 0.07))
    grip.apply_transform(G.make_pose(G.rot_z(np.arctan2(side[1], side[0]))))
    grip.apply_translation([*(tgt[:2] + 0.15 * d + 0.15 * side), tgt[2] + 0.065])
    pillar = trimesh.creation.box((0.08, 0.08, 1.15))
    pillar.apply_translation([*(tgt[:2] + 0.40 * side - 0.25 * d), tgt[2] - 0.71 + 0.6])
    cam, depth, seg, up = _scene(35.0, noise_seed=7, names=["cube", "sphere"], extra=[grip, pillar],
                                 table_size=(0.7, 0.7), floor=True)
    ids = {n: OBJECT_NAMES.index(n) + 1 for n in ("cube", "sphere")}
    hh = R.heights(depth, cam, up)
    assert np.count_nonzero(hh < np.nanmin(hh[seg == ids["cube"]]) - 0.5) > 1000   # the floor beyond the edge
    dets = [_det(ids["cube"], 0.9, seg == ids["cube"]), _det(ids["sphere"], 0.9, seg == ids["sphere"])]
    assert sorted(x.name for x in S.label_by_shape(dets, depth, cam, up, 0.5)) == ["cube", "sphere"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(R, "RES_STAND", 0)
        assert sorted(x.name for x in S.label_by_shape(dets, depth, cam, up, 0.5)) == ["cube", "cup", "sphere"]


def _cube_behind_the_bowl():
    """The cube at pitch 35 with the bowl 6 cm in front of it, towards the camera (the cube about
    65 % visible, its lower part hidden), Kinect noise; (camera, depth, cube mask, bowl mask, up)."""
    from tradedctl.scene.camera import camera_pose
    tgt = np.asarray(HEAD_CAMERA_TARGET, float)
    p = np.array(SPOTS[OBJECT_NAMES.index("cube")])
    towards = camera_pose(35, 1.1)[:2, 3] - (tgt[:2] + p)
    spots = list(SPOTS)
    spots[OBJECT_NAMES.index("bowl")] = tuple(p + 0.06 * towards / np.linalg.norm(towards))
    cam, depth, seg, up = _scene(35, yaw_seed=1, noise_seed=1, names=("cube", "bowl"), spots=spots)
    return cam, depth, seg == OBJECT_NAMES.index("cube") + 1, seg == OBJECT_NAMES.index("bowl") + 1, up


def test_a_half_hidden_cube_the_detector_calls_lego_is_not_named_lego(monkeypatch):
    """Session 11 (issue 17), the look-alike wrong label of the validation renders: a cube partly
    hidden behind a nearer object, its top 4.2 cm above the table, that the detector calls lego
    0.55 / cube 0.5. The lego's side height (3.2 cm) fitted that top, and it was named lego (the
    session-10 code, asserted below). The lego rests upright (2.8 cm), so the shape now favours the
    cube, but not by NAME_MARGIN over the detector's lego: the region is left unnamed. With the
    detector leaning the right way (cube 0.9 / lego 0.2) it is named cube."""
    cam, depth, m, mb, up = _cube_behind_the_bowl()
    full = _scene(35, yaw_seed=1, names=("cube",))[2] == OBJECT_NAMES.index("cube") + 1
    assert m.sum() > 100 and 0.4 < m.sum() / full.sum() < 0.9       # partly hidden

    def box(mask):
        ys, xs = np.nonzero(mask)
        return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)

    def names(s_cube, s_lego):
        dets = [Detection(7, "bowl", 0.99, box(mb), mb), Detection(1, "cube", s_cube, box(m), m),
                Detection(3, "lego_toy", s_lego, box(m), m)]
        return {d.name for d in S.label_by_shape(dets, depth, cam, up, 0.5) if S._iou(d.mask, m) > 0.9}

    ev = S.describe(m, depth, cam, up, others=mb)
    assert abs(ev.top - 0.042) < 0.004
    ll = S.shape_loglik(ev)
    assert ll[OBJECT_NAMES.index("cube")] > ll[OBJECT_NAMES.index("lego_toy")] + 0.5
    assert names(0.5, 0.55) == set()                      # ambiguous: no name rather than a wrong one
    assert names(0.9, 0.2) == {"cube"}
    monkeypatch.setattr(S, "LEGO_UPRIGHT", 0)
    monkeypatch.setattr(S, "NAME_MARGIN", -np.inf)
    assert names(0.5, 0.55) == {"lego_toy"}               # the session-10 step's wrong label
    monkeypatch.setattr(S, "LEGO_UPRIGHT", 1)
    assert names(0.5, 0.55) == {"cube"}                   # the upright lego alone


def test_the_tables_ring_on_the_masks_box_is_the_whole_images():
    """``_ring`` (session 11) dilates on the mask's padded bounding box only: the same ring as the two
    whole-image dilations, bit for bit, for masks anywhere, at the image's edges and corners, of one
    pixel, in pieces, and empty."""
    from scipy.ndimage import binary_dilation
    rng = np.random.default_rng(0)
    H, W = 120, 160
    masks = [np.zeros((H, W), bool)]
    for k in range(40):
        m = np.zeros((H, W), bool)
        for _ in range(1 + k % 3):
            r, c = rng.integers(0, H), rng.integers(0, W)
            h, w = rng.integers(1, 30), rng.integers(1, 30)
            m[max(0, r - h):r + h, max(0, c - w):c + w] = True
        masks.append(m & (rng.random((H, W)) < 0.9))
    corner = np.zeros((H, W), bool)
    corner[:3, -2:] = True
    masks += [corner, np.eye(H, W, dtype=bool)]
    for m in masks:
        for k in (3, 8):
            want = binary_dilation(m, iterations=k) & ~binary_dilation(m, iterations=2)
            assert np.array_equal(S._ring(m, k), want)
