"""The trackers' library side: renderer, models, both filters, the facade (no ROS master)."""
import math
import os

import numpy as np
import pytest

os.environ.setdefault("TRADEDCTL_RENDERER", "tiny")

from tradedctl.geometry import invert, make_pose, rot_x, rot_z  # noqa: E402
from tradedctl.perception import metrics  # noqa: E402
from tradedctl.perception.gaussian_filter import GaussianFilter, GaussianFilterParams  # noqa: E402
from tradedctl.perception.kinect_model import KinectPixelModel, OcclusionProcess  # noqa: E402
from tradedctl.perception.object_transition import ObjectTransition, apply_delta  # noqa: E402
from tradedctl.perception.particle_filter import (ParticleFilter, ParticleFilterParams,  # noqa: E402
                                                  chordal_mean, kl_from_uniform, systematic_resample)
from tradedctl.perception.registration import model_points  # noqa: E402
from tradedctl.perception.render import DepthRenderer, MeshModel, PixelGrid, downsample_depth  # noqa: E402
from tradedctl.perception.tracking import (MultiObjectTracker, SimFrames, TrackRequest,  # noqa: E402
                                           default_params, load_model)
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


def perturbed(T, d=(0.012, -0.010, 0.004), deg=12.0):
    out = np.array(T, dtype=float)
    out[:3, 3] += d
    out[:3, :3] = T[:3, :3] @ rot_x(np.deg2rad(deg)) @ rot_z(np.deg2rad(deg))
    return out


# ------------------------------------------------------------------ renderer
def test_downsample_keeps_block_pixel_and_drops_zeros():
    d = np.arange(16 * 8, dtype=np.float32).reshape(8, 16) / 100 + 0.5
    d[2, 2] = 0.0
    s = downsample_depth(d, 4)
    assert s.shape == (2, 4)
    assert s[0, 1] == pytest.approx(d[2, 6])
    assert np.isnan(s[0, 0])                      # the zero became NaN, never depth


def test_render_box_front_face_depth_and_culling():
    import trimesh
    cam = CameraModel()
    g = PixelGrid(cam, 4)
    m = MeshModel(trimesh.creation.box((0.1, 0.1, 0.1)))
    r = DepthRenderer(g)
    T = make_pose(t=(0.0, 0.0, 1.0))             # centred frame 1 m ahead
    pix = g.roi(T[:3, 3], m.radius)
    d = r.render(m, T[None, :3, :3], T[None, :3, 3], pix)[0]
    hit = np.isfinite(d)
    assert np.allclose(d[hit], 0.95, atol=1e-5)   # the face toward the camera
    # the hit pixels form the projected square: 0.1 m at 0.95 m, f = 131.25 px
    side = 0.1 / 0.95 * cam.fx / 4
    assert abs(hit.sum() - side ** 2) < 4 * side
    # culling never drops a hit: the same rays cast without culling
    far = r.render(m, np.repeat(T[None, :3, :3], 3, 0), np.array([[0, 0, 1.0], [0.2, 0.1, 1.2], [0, 0, -1.0]]), pix)
    assert np.isfinite(far[0]).sum() == hit.sum()
    assert not np.isfinite(far[2]).any()          # behind the camera


def test_render_matches_sim_depth(world):
    f = world.render(noise=False)
    T_cb = invert(f.camera.T_base_camera)
    g = PixelGrid(f.camera, 4)
    names = list(world.object_poses())
    models = [load_model(spec(n).mesh_path) for n in names]
    D, owner = DepthRenderer(g).render_image(
        models, [T_cb @ world.object_poses()[n] @ m.T_obj_center() for n, m in zip(names, models)])
    sim = downsample_depth(f.depth, 4).reshape(-1)
    seg = f.seg[2::4, 2::4].reshape(-1)
    for i, n in enumerate(names):
        mine, theirs = owner == i, seg == spec(n).class_id
        assert theirs.sum() > 10
        assert (mine & theirs).sum() >= 0.9 * theirs.sum()
        assert np.median(np.abs(D - sim)[mine & theirs]) < 0.003


# ------------------------------------------------------------------ models
def test_kinect_model_scores_and_occlusion():
    km = KinectPixelModel()
    y = np.array([1.0, 1.0, 1.0], dtype=np.float32)
    d = np.array([[1.0, 1.2, 0.8]], dtype=np.float32)       # match, occluder in front, object in front
    occ = np.full((1, 3), 0.1, dtype=np.float32)
    lr, post = km.log_ratio_and_posterior(y, d, occ)
    assert lr[0, 0] > 3.0                                    # the object explains the pixel
    assert lr[0, 2] < -3.0                                   # seen behind the object: impossible
    assert post[0, 1] > 0.9 and post[0, 0] < 0.05            # Rao-Blackwellised occlusion update
    op = OcclusionProcess()
    o1 = op.propagate(np.array([0.0, 1.0], dtype=np.float32), op.step)
    assert o1 == pytest.approx([0.1, 0.7], abs=1e-6)        # DBOT's one-step chain
    pi = 0.1 / (1 - 0.6)
    assert op.propagate(np.array([0.9], dtype=np.float32), 100.0)[0] == pytest.approx(pi, abs=1e-4)


def test_transition_damped_velocity_and_delta():
    tr = ObjectTransition(velocity_factor=0.5, linear_sigma=(0, 0, 0), angular_sigma=(0, 0, 0))
    R = np.repeat(rot_z(np.pi / 2)[None], 1, 0)
    t = np.zeros((1, 3))
    v = np.array([[0.02, 0, 0, 0, 0, 0.1]])
    R2, t2, v2 = tr.sample(R, t, v, np.random.default_rng(0))
    assert v2 == pytest.approx(0.5 * v)
    assert t2[0] == pytest.approx([0.0, 0.01, 0.0])         # the delta is in the object's frame
    assert metrics.t_error(make_pose(R2[0]), make_pose(rot_z(np.pi / 2 + 0.05))) < 1e-9
    A, Q = ObjectTransition().matrices()
    assert A.shape == (12, 12) and np.allclose(Q, Q.T) and np.linalg.matrix_rank(Q) == 6
    R3, t3 = apply_delta(R, t, np.zeros((1, 6)))
    assert np.allclose(R3, R) and np.allclose(t3, t)


def test_particle_helpers():
    w = np.full(10, 0.1)
    assert kl_from_uniform(w) == pytest.approx(0.0)
    w2 = np.zeros(10)
    w2[3] = 1.0
    assert kl_from_uniform(w2) == pytest.approx(math.log(10))
    assert set(systematic_resample(w2, np.random.default_rng(0))) == {3}
    Rs = np.stack([rot_z(a) for a in (-0.1, 0.1)])
    assert np.allclose(chordal_mean(Rs, np.array([0.5, 0.5])), np.eye(3), atol=1e-9)


# ------------------------------------------------------------------ filters
def _run(world, filt, n_frames=30):
    src = SimFrames(world, static=True, seed=1)
    gt = src.ground_truth()
    models = [load_model(spec(n).mesh_path) for n in SCENE]
    filt.set_objects(SCENE, models, [perturbed(gt[n]) for n in SCENE])
    for k, t, depth in src.frames(n_frames):
        filt.update(downsample_depth(depth, 4).reshape(-1), t)
    est = {e.name: e.T_cam_obj for e in filt.estimates()}
    return {n: metrics.add_s(model_points(n), est[n], gt[n]) for n in SCENE}


@pytest.mark.parametrize("kind", ["particle", "gaussian"])
def test_filters_converge_on_sim_scene(world, kind):
    g = PixelGrid(world.camera, 4)
    if kind == "particle":
        filt = ParticleFilter(g, ParticleFilterParams(max_pixels=100), seed=0)
    else:
        filt = GaussianFilter(g, GaussianFilterParams(max_pixels=200), seed=0)
    err = _run(world, filt)
    assert max(err.values()) < 0.01, err                     # from ~1.6 cm / 17 deg to < 1 cm in 1 s


def test_occluded_object_keeps_its_pixels_off_the_other():
    """Two boxes, one in front of the other: the hidden one does not get dragged onto the front one."""
    import trimesh
    cam = CameraModel()
    g = PixelGrid(cam, 4)
    box = MeshModel(trimesh.creation.box((0.08, 0.08, 0.08)))
    front, back = make_pose(t=(0.0, 0.0, 0.9)), make_pose(t=(0.05, 0.0, 1.1))
    wall = MeshModel(trimesh.creation.box((3.0, 3.0, 0.02)))     # a background 1.4 m away
    D, _ = DepthRenderer(g).render_image([box, box, wall], [front, back, make_pose(t=(0, 0, 1.4))])
    depth = np.where(np.isfinite(D), D, np.nan).astype(np.float32)
    filt = GaussianFilter(g, GaussianFilterParams(), seed=0)
    filt.set_objects(["front", "back"], [box, box], [front @ make_pose(t=(0.01, 0, 0)), back])
    for k in range(20):
        filt.update(depth, k / 30)
    est = {e.name: e.T_cam_obj for e in filt.estimates()}
    assert np.linalg.norm(est["front"][:3, 3] - front[:3, 3]) < 0.005
    assert np.linalg.norm(est["back"][:3, 3] - back[:3, 3]) < 0.01


# ------------------------------------------------------------------ facade
def test_facade_rejects_bad_requests_and_frames(world):
    tr = MultiObjectTracker("gaussian", camera=world.camera)
    gt = SimFrames(world).ground_truth()
    good = [TrackRequest(n, spec(n).mesh_path, gt[n]) for n in SCENE]
    tr.track(good)
    before = [s.T_cam_obj.copy() for s in tr.states()]
    bad_pose = np.array(gt["cup"])
    bad_pose[0, 0] = np.nan
    rotless = np.array(gt["cup"])
    rotless[:3, :3] *= 2.0
    for reqs, why in [([], "no objects"), ([good[0], good[0]], "duplicate"),
                      ([TrackRequest("", spec("cup").mesh_path, gt["cup"])], "empty"),
                      ([TrackRequest("x", "/no/such.obj", gt["cup"])], "does not exist"),
                      ([TrackRequest("cup", spec("cup").mesh_path, bad_pose)], "finite"),
                      ([TrackRequest("cup", spec("cup").mesh_path, rotless)], "rotation")]:
        with pytest.raises(ValueError, match=why):
            tr.track(reqs)
    assert tr.names == SCENE                              # nothing changed
    assert all(np.allclose(a, b.T_cam_obj) for a, b in zip(before, tr.states()))
    with pytest.raises(ValueError, match="x"):
        tr.update(np.ones((10, 10), np.float32), 0.0)     # wrong size
    with pytest.raises(ValueError, match="valid pixels"):
        tr.update(np.zeros((480, 640), np.float32), 0.0)  # zeros are not depth
    with pytest.raises(ValueError):
        MultiObjectTracker("kalman")


def test_facade_velocity_per_second_and_replace(world):
    tr = MultiObjectTracker("particle", camera=world.camera, params=default_params("particle"))
    src = SimFrames(world, static=True, seed=2)
    gt = src.ground_truth()
    tr.track([TrackRequest(n, spec(n).mesh_path, gt[n]) for n in SCENE])
    for k, t, d in src.frames(3):
        states = tr.update(d, t)
    assert [s.name for s in states] == SCENE
    for s in states:                                       # a static object: small velocity, in m/s
        assert np.linalg.norm(s.linear) < 0.5
    tr.add(TrackRequest("cube", spec("cube").mesh_path, perturbed(gt["cube"])))
    assert tr.names == ["cup", "bowl", "cube"]
    tr.stop()
    assert tr.names == [] and tr.update(d, 1.0) == []


@pytest.mark.parametrize("kind", ["particle", "gaussian"])
def test_lego_on_the_table_keeps_its_tilt(kind):
    """Session 6's lego: the 2x4 brick (~36 pixels at factor 4) tracked from
    the truth on a static head-camera scene. Scored against "nothing there",
    a pose that spread its silhouette onto the table (tilted ~6 deg) beat the
    truth and both filters sat 5-8 deg off; against the surface around it
    (``MultiObjectFilter.surface_alternative``) they stay near the truth. The
    filter with the old alternative is run too, as the baseline (not asserted)."""
    from tradedctl.sim.world import World
    from tradedctl.scene.catalogue import OBJECT_NAMES
    w = World(seed=3, noise=True)
    try:
        w.set_scene(OBJECT_NAMES, seed=3)
        src = SimFrames(w, static=True, seed=4)
        gt = src.ground_truth()
        frames = [d for _, _, d in src.frames(45)]
        cam = w.camera
    finally:
        w.close()
    err = {}
    for alt in (True, False):
        tr = MultiObjectTracker(kind, camera=cam, seed=0)
        tr.filter.surface_alternative = alt
        tr.track([TrackRequest(n, spec(n).mesh_path, gt[n]) for n in OBJECT_NAMES])
        rot = []
        for k, d in enumerate(frames):
            st = {s.name: s for s in tr.update(d, k / 30.0)}
            if k >= 15:
                rot.append(metrics.rotation_error("lego_toy", st["lego_toy"].T_cam_obj, gt["lego_toy"]))
        err[alt] = float(np.median(rot))
    print(f"{kind}: lego median rotation error, surface alternative {err[True]:.1f} deg, 'nothing there' {err[False]:.1f}")
    assert err[True] < 4.0, err


def test_particle_jug_yaw_comes_back_with_its_pixel_budget():
    """Session 7's jug: on the first scene of teleop episode seed 3 (a
    diagnosis seed, not a reported one) the jug (101-200 pixels at factor 4)
    started 10 deg off in yaw. With a pixel budget of 100 the particle filter
    scored it on every 2nd row and column, too few of its handle's pixels,
    and it went on to ~20 deg; with the package's budget (200, as the
    Gaussian tracker's) it comes back. The old budget is run too, as the
    printed baseline (not asserted)."""
    from tradedctl.control.episode import episode_objects
    from tradedctl.perception.tracking import default_params
    from tradedctl.sim.world import World
    w = World(seed=3, noise=True)
    try:
        w.reset_robot("right")
        names = episode_objects(3)
        w.set_scene(names, seed=3)
        src = SimFrames(w, static=True, seed=10)
        gt = src.ground_truth()
        frames = [(t, d) for _, t, d in src.frames(60)]
        cam = w.camera
    finally:
        w.close()
    assert "jug" in names
    start = gt["jug"] @ make_pose(rot_z(math.radians(-10.0)), (0, 0, 0))
    err = {}
    for budget in (None, 100):
        P = default_params("particle")
        if budget is not None:
            P["particle_filter"]["max_pixels"] = budget
        tr = MultiObjectTracker("particle", params=P, camera=cam, seed=3)
        tr.track([TrackRequest(n, spec(n).mesh_path, start if n == "jug" else gt[n]) for n in names])
        rot = []
        for t, d in frames:
            st = {s.name: s for s in tr.update(d, t)}
            rot.append(metrics.rotation_error("jug", st["jug"].T_cam_obj, gt["jug"]))
        err[budget] = float(np.median(rot[-15:]))
    print(f"jug rotation error, last 0.5 s: budget {default_params('particle')['particle_filter']['max_pixels']} "
          f"{err[None]:.1f} deg, budget 100 {err[100]:.1f} deg")
    assert err[None] < 10.0, err
