"""Frame validation, all-or-nothing filter updates, and track health (no ROS master)."""
import copy
import os

import numpy as np
import pytest

os.environ.setdefault("TRADEDCTL_RENDERER", "tiny")

from tradedctl.geometry import make_pose  # noqa: E402
from tradedctl.perception import metrics  # noqa: E402
from tradedctl.perception.filter_base import FilterError  # noqa: E402
from tradedctl.perception.frame_check import (FrameCheckParams, FrameRejected, FrameValidator,  # noqa: E402
                                              byte_order_hint, check_depth, pose_in_view)
from tradedctl.perception.registration import model_points  # noqa: E402
from tradedctl.perception.render import downsample_depth  # noqa: E402
from tradedctl.perception.tracking import MultiObjectTracker, SimFrames, TrackRequest  # noqa: E402
from tradedctl.scene.camera import CameraModel  # noqa: E402
from tradedctl.scene.catalogue import spec  # noqa: E402

SCENE = ["cup", "cube", "bowl"]


@pytest.fixture(scope="module")
def world():
    from tradedctl.sim.world import World
    w = World(seed=3, noise=True)
    w.set_scene(SCENE, seed=3)
    yield w
    w.close()


@pytest.fixture(scope="module")
def frames(world):
    src = SimFrames(world, static=True, seed=5)
    return src, [d for _, _, d in src.frames(12)]


def bad_frames(good, seg_objects):
    """The garbage a depth consumer must reject or survive, from one good frame."""
    swapped = good.astype("<f4").view(">f4").astype(np.float32)      # little-endian data read as big
    nan_obj = good.copy()
    nan_obj[seg_objects] = np.nan
    return {"x1000": good * 1000.0, "1e30": np.full_like(good, 1e30), "swapped": swapped,
            "zeros": np.zeros_like(good), "nan_objects": nan_obj}


# ------------------------------------------------------------------ frame_check
def test_check_depth_range_and_cleaning(frames):
    _, fs = frames
    good = fs[0]
    d = check_depth(good)
    assert np.isfinite(d).sum() == np.isfinite(good).sum()
    assert d is not good
    for k, bad in bad_frames(good, np.zeros(good.shape, bool)).items():
        if k == "nan_objects":
            continue
        with pytest.raises(FrameRejected):
            check_depth(bad)
    # a few stray values are dropped, not the frame
    g2 = good.copy()
    g2[:3, :] = 50.0
    d2 = check_depth(g2)
    assert np.isnan(d2[:3]).all() and np.isfinite(d2[3:]).sum() == np.isfinite(good[3:]).sum()
    assert np.all(g2[:3] == 50.0)             # the input is left untouched


def test_byte_order_hint_and_jumps(frames):
    _, fs = frames
    good = fs[0]
    raw = np.ascontiguousarray(good, dtype="<f4").view(np.uint8).reshape(good.shape[0], -1)
    assert "big-endian" in byte_order_hint(raw, "f4", True, 1.0)
    assert byte_order_hint(raw, "f4", False, 1.0) == ""
    mm = np.where(np.isfinite(good), np.round(good * 1000), 0).astype(">u2")
    raw16 = mm.view(np.uint8).reshape(good.shape[0], -1)
    assert "little-endian" in byte_order_hint(raw16, "u2", False, 0.001)
    v = FrameValidator(FrameCheckParams(rebaseline_after=3))
    for f in fs[:4]:
        v.check(f)
    holes = fs[4].copy()
    holes[:, 100:] = np.nan                                 # most of the image went dark at once
    for _ in range(3):
        with pytest.raises(FrameRejected, match="jump"):
            v.check(holes)
    v.check(holes)                                         # a new view: accepted after 3 in a row
    v.check(holes)


def test_pose_in_view():
    cam = CameraModel()
    assert pose_in_view(cam, make_pose(t=(0.0, 0.0, 1.0)), 0.05) == ""
    assert "range" in pose_in_view(cam, make_pose(t=(0.0, 0.0, 50.0)), 0.05)
    assert "behind" in pose_in_view(cam, make_pose(t=(0.0, 0.0, -1.0)), 0.05)
    assert "outside" in pose_in_view(cam, make_pose(t=(3.0, 0.0, 1.0)), 0.05)


# ------------------------------------------------------------------ all or nothing
def snapshot(tr):
    f = tr.filter
    blocks = f.blocks if tr.kind == "particle" else f.beliefs
    return (copy.deepcopy([vars(b) for b in blocks]), copy.deepcopy(f.rng.bit_generator.state), list(f.held),
            getattr(f, "_rel", None))


def same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    return a == b


@pytest.mark.parametrize("kind", ["particle", "gaussian"])
def test_rejected_frame_leaves_state_unchanged(world, frames, kind):
    src, fs = frames
    gt = src.ground_truth()
    tr = MultiObjectTracker(kind, camera=world.camera, seed=1)
    tr.track([TrackRequest(n, spec(n).mesh_path, gt[n]) for n in SCENE])
    for k in range(4):
        tr.update(fs[k], k / 30)
    seg = world.render(noise=False).seg > 0
    bad = bad_frames(fs[4], seg)
    before = snapshot(tr)
    for key in ("x1000", "1e30", "swapped", "zeros"):
        with pytest.raises(FrameRejected):
            tr.update(bad[key], 5 / 30)
        assert same(snapshot(tr), before), key
        st = tr.rejected_states(5 / 30)
        assert all(s.confidence == 0.0 for s in st)
    assert tr.rejected == 4
    # a failure inside the filter (a LinAlgError, a NaN weight) after the first
    # block moved: the whole frame is undone
    ren = tr.filter.renderer
    real, calls = ren.render, [0]

    def flaky(m, R, t, pix, **kw):
        calls[0] += 1
        out = real(m, R, t, pix, **kw)
        if calls[0] > 1:        # the first block's hypotheses rendered, then a failure
            raise np.linalg.LinAlgError("injected")
        return out
    ren.render = flaky
    with pytest.raises(FrameRejected, match="injected"):
        tr.update(fs[5], 6 / 30)
    ren.render = real
    assert same(snapshot(tr), before)
    with pytest.raises(FilterError):
        inf = downsample_depth(fs[5], tr.factor).reshape(-1)
        inf[100] = np.inf
        tr.filter.update(inf, 6 / 30)
    assert same(snapshot(tr), before)
    # NaN over the objects: a valid frame without information on them; they hold
    states = tr.update(bad["nan_objects"], 6 / 30)
    assert same(snapshot(tr)[0], before[0])
    assert all(s.confidence == 0.0 and s.seconds_unsupported > 0 for s in states)
    # and tracking goes on within 1 cm
    for k in range(6, 12):
        states = tr.update(fs[k], (k + 1) / 30)
    for s in states:
        assert metrics.add_s(model_points(s.name), s.T_cam_obj, gt[s.name]) < 0.01
        assert s.confidence > 0.5 and not s.lost


def test_initial_pose_out_of_view_refused(world):
    tr = MultiObjectTracker("gaussian", camera=world.camera)
    with pytest.raises(ValueError, match="range"):
        tr.track([TrackRequest("cup", spec("cup").mesh_path, make_pose(t=(0.0, 0.0, 50.0)))])
    with pytest.raises(ValueError, match="outside"):
        tr.track([TrackRequest("cup", spec("cup").mesh_path, make_pose(t=(2.0, 0.0, 1.0)))])
    assert tr.names == []


def test_bad_camera_refused_and_filter_kept(world):
    """A camera with NaN intrinsics must not rebuild the filter (probe #96/#97: it dropped objects)."""
    import dataclasses
    tr = MultiObjectTracker("gaussian", camera=world.camera)
    from tradedctl.geometry import invert
    T = invert(world.camera.T_base_camera) @ world.object_poses()["cup"]
    tr.track([TrackRequest("cup", spec("cup").mesh_path, T)])
    before = tr.filter
    with pytest.raises(ValueError, match="not finite"):
        tr.set_camera(dataclasses.replace(world.camera, fx=float("nan")))
    assert tr.filter is before and tr.names == ["cup"] and np.isfinite(tr.camera.K).all()


@pytest.mark.parametrize("kind,before", [("particle", 50), ("gaussian", 50), ("particle", 10), ("gaussian", 10)])
def test_kidnapped_object_is_lost_and_held(world, kind, before):
    """The cube moves 15 cm while tracked: lost within 1 s (no support at all
    where it was: within ``lost_after_empty`` 0.2 s and a frame or two), held
    where it was last supported. Also 10 frames after the start, within the
    start-up grace (``converge_time``): the cube was supported since, so the
    no-support rule applies (a re-found object that falls or is carried off)."""
    from tradedctl.sim.world import World
    w = World(seed=4, noise=True)
    try:
        w.set_scene(SCENE, seed=3)
        src = SimFrames(w, static=True, seed=2)
        gt = src.ground_truth()
        tr = MultiObjectTracker(kind, camera=w.camera, seed=0)
        tr.track([TrackRequest(n, spec(n).mesh_path, gt[n]) for n in SCENE])
        for k, t, d in src.frames(before):      # 50: past the start-up grace (converge_time 1.5 s)
            states = {s.name: s for s in tr.update(d, t)}
        assert all(s.confidence > 0.5 and not s.lost for s in states.values())
        held = states["cube"].T_cam_obj.copy()
        poses = w.object_poses()
        poses["cube"] = poses["cube"].copy()
        poses["cube"][:3, 3] += (0.0, 0.15, 0.0)
        w.set_object_poses(poses)
        src2 = SimFrames(w, static=True, seed=3)
        lost_at = None
        for k, t, d in src2.frames(45):
            states = {s.name: s for s in tr.update(d, before / 30.0 + t)}
            if states["cube"].lost and lost_at is None:
                lost_at = t
        assert lost_at is not None and lost_at <= 0.35, lost_at
        assert np.linalg.norm(states["cube"].T_cam_obj[:3, 3] - held[:3, 3]) < 0.02   # never ran off
        for n in ("cup", "bowl"):
            assert not states[n].lost
    finally:
        w.close()


def test_initializer_refuses_garbage_frames(world):
    rospy = pytest.importorskip("rospy")
    from tradedctl.perception.initializer import GroundTruthDetector, ObjectInitializer
    from tradedctl.ros.convert import array_to_depth_image, array_to_rgb_image, camera_info_msg
    from tradedctl.ros.initializer import InitializerCore
    f = world.render()
    det = GroundTruthDetector()
    det.seg = f.seg
    core = InitializerCore(ObjectInitializer(det, camera=f.camera))
    stamp = rospy.Time(5)
    core.on_rgb(array_to_rgb_image(f.rgb, "head_camera", stamp))
    core.on_info(camera_info_msg(f.camera, stamp))
    for key, bad in bad_frames(f.depth, f.seg > 0).items():
        if key in ("nan_objects", "swapped"):
            continue
        core.on_depth(array_to_depth_image(bad, "head_camera", stamp))
        r, _ = core.find([])
        assert not r.success and not r.found_objects, key
    m = array_to_depth_image(f.depth, "head_camera", stamp)
    m.is_bigendian = 1                                    # little-endian data flagged big
    core.on_depth(m)
    r, _ = core.find([])
    assert not r.success and "endian" in r.message
    core.on_depth(array_to_depth_image(f.depth, "head_camera", stamp))
    r, _ = core.find([])
    assert r.success and sorted(s.name for s in r.found_objects) == sorted(SCENE)


def test_reinit_policy_bounded_rate():
    pytest.importorskip("rospy")
    from tradedctl.perception.initializer import ReinitPolicy
    p = ReinitPolicy(1.0, 4.0)
    k = ("particle_tracker", "cup")
    assert p.due(k, 0.0)
    tries, t = [], 0.0
    while t < 20.0:
        if p.due(k, t):
            tries.append(t)
            p.tried(k, t, found=False)
        t += 0.1
    gaps = np.diff(tries)
    assert gaps[0] == pytest.approx(1.0, abs=0.11) and gaps.max() <= 4.0 + 0.11 and len(tries) <= 8
    p.recovered(k)
    assert p.due(k, t)


def test_world_move_object(world):
    poses = world.object_poses()
    T = poses["cube"].copy()
    T[:3, 3] += (0.0, 0.05, 0.0)
    for bad, why in [("unicorn", "no object"), ("cube", "finite")]:
        with pytest.raises(ValueError, match=why):
            world.move_object(bad, np.full((4, 4), np.nan) if bad == "cube" else T)
    far = T.copy()
    far[0, 3] = 1e30                                    # accepted once; the physics then lost the body
    with pytest.raises(ValueError, match="from the base"):
        world.move_object("cube", far)
    assert np.allclose(world.object_poses()["cube"], poses["cube"])
    got = world.move_object("cube", T)
    assert np.allclose(got[:3, 3], T[:3, 3], atol=1e-4)
    world.move_object("cube", poses["cube"])
