"""The trackers' shared start-up search (perception/startup.py) and the
'no support, no motion' rules of filter_base: seeded sim frames, no ROS."""
import os

import numpy as np
import pytest

os.environ.setdefault("TRADEDCTL_RENDERER", "tiny")

from tradedctl.experiments.tracking import _points, perturb  # noqa: E402
from tradedctl.geometry import invert  # noqa: E402
from tradedctl.perception import metrics  # noqa: E402
from tradedctl.perception.tracking import MultiObjectTracker, TrackRequest, default_params  # noqa: E402
from tradedctl.scene.catalogue import spec  # noqa: E402

SCENE = ["teapot", "cube", "jug", "lego_toy"]


@pytest.fixture(scope="module")
def scene():
    """Four objects touching each other (placement gap 0) on the head camera, one noisy frame."""
    from tradedctl.sim.world import World
    w = World(seed=3, noise=True)
    w.set_scene(SCENE, seed=3, gap=0.0)
    f = w.render()
    cam = w.camera
    T_cb = invert(cam.T_base_camera)
    gt = {n: T_cb @ T for n, T in w.object_poses().items()}
    seg = {n: f.seg == spec(n).class_id for n in SCENE}
    w.close()
    return cam, f.depth, gt, seg


def _tracker(kind, cam, poses, cfg=None):
    tr = MultiObjectTracker(kind, params=cfg, camera=cam, seed=0)
    tr.track([TrackRequest(n, spec(n).mesh_path, poses[n]) for n in poses])
    return tr


def _adds(name, T, gt):
    return metrics.add_s(_points(name), T, gt[name])


@pytest.mark.parametrize("kind", ["particle", "gaussian"])
def test_startup_from_4cm_20deg_lands_within_1cm(scene, kind):
    cam, depth, gt, _ = scene
    rng = np.random.default_rng(3)
    init = {n: perturb(gt[n], rng, cam.T_base_camera, 0.04, 20.0) for n in SCENE}
    assert min(np.linalg.norm(init[n][:3, 3] - gt[n][:3, 3]) for n in SCENE) > 0.035
    tr = _tracker(kind, cam, init)
    st = {s.name: s for s in tr.update(depth, 0.0)}        # the start-up frame
    err = {n: _adds(n, st[n].T_cam_obj, gt) for n in SCENE}
    assert max(err.values()) < 0.01, err
    # asymmetric objects also turned back (their start was 20 deg off)
    for n in ("teapot", "jug"):
        assert metrics.rotation_error(n, st[n].T_cam_obj, gt[n]) < 8.0


def test_startup_off_keeps_the_given_pose(scene):
    cam, depth, gt, _ = scene
    rng = np.random.default_rng(3)
    init = {n: perturb(gt[n], rng, cam.T_base_camera, 0.04, 20.0) for n in SCENE}
    cfg = default_params("gaussian")
    cfg["initial_search"] = dict(cfg["initial_search"], enabled=False)
    tr = _tracker("gaussian", cam, init, cfg)
    assert not tr.filter.startup.enabled
    tr.update(depth, 0.0)
    # without the search the Gaussian filter's first step cannot bridge 4 cm
    st = {s.name: s for s in tr.states()}
    assert np.linalg.norm(st["cube"].T_cam_obj[:3, 3] - gt["cube"][:3, 3]) > 0.02


def test_startup_does_not_move_an_object_it_cannot_see(scene):
    cam, depth, gt, seg = scene
    d = np.array(depth)
    from scipy.ndimage import binary_dilation
    d[binary_dilation(seg["cube"], iterations=8)] = np.nan     # no return where the cube is
    rng = np.random.default_rng(5)
    init = dict(gt)
    init["cube"] = perturb(gt["cube"], rng, cam.T_base_camera, 0.04, 20.0)
    tr = _tracker("particle", cam, init)
    st = {s.name: s for s in tr.update(d, 0.0)}
    assert np.allclose(st["cube"].T_cam_obj, init["cube"], atol=1e-6)
    # the others were found where they are
    for n in ("teapot", "jug", "lego_toy"):
        assert _adds(n, st[n].T_cam_obj, gt) < 0.01


@pytest.mark.parametrize("kind", ["particle", "gaussian"])
def test_occluded_object_is_held_where_it_was_and_lost(scene, kind):
    """A flat occluder 15 cm in front of the cube for 1.5 s: the cube is not
    pulled onto it (it is not moved at all), and it is flagged lost within 1 s."""
    cam, depth, gt, seg = scene
    from scipy.ndimage import binary_dilation
    mask = binary_dilation(seg["cube"], iterations=6)
    occ = np.array(depth)
    occ[mask] = np.nanmin(np.where(mask, depth, np.nan)) - 0.15
    tr = _tracker(kind, cam, gt)
    rng = np.random.default_rng(1)
    lost_at = None
    for k in range(75):
        d = cam.add_noise(occ if k >= 30 else depth, rng)
        d[~((d >= cam.near) & (d <= cam.far))] = np.nan
        st = {s.name: s for s in tr.update(d, k / 30.0)}
        if k >= 30 and st["cube"].lost and lost_at is None:
            lost_at = (k - 30) / 30.0
        if k >= 30:
            assert _adds("cube", st["cube"].T_cam_obj, gt) < 0.01, k
    assert lost_at is not None and lost_at <= 1.0


def test_lost_before_ever_supported_is_held_at_the_found_pose(scene):
    """A (re)started object flagged lost before the depth ever supported it is
    held where the start-up search put it, not at the pose it was asked at
    (4 cm / 20 deg off). Here the support (and resume) threshold is out of
    reach, so the cube is lost once the start-up grace ends, and stays lost."""
    cam, depth, gt, _ = scene
    rng = np.random.default_rng(3)
    init = {"cube": perturb(gt["cube"], rng, cam.T_base_camera, 0.04, 20.0)}
    assert np.linalg.norm(init["cube"][:3, 3] - gt["cube"][:3, 3]) > 0.03
    cfg = default_params("particle")
    cfg["track_status"] = dict(cfg["track_status"], support_threshold=1.01, resume_threshold=1.01)
    tr = _tracker("particle", cam, init, cfg)
    found = None
    for k in range(60):
        d = cam.add_noise(depth, rng)
        d[~((d >= cam.near) & (d <= cam.far))] = np.nan
        s, = tr.update(d, k / 30.0)
        if k == 0:
            found = s.T_cam_obj.copy()
    assert _adds("cube", found, gt) < 0.01
    assert s.lost
    assert np.allclose(s.T_cam_obj, found, atol=1e-6)


def test_unsupported_start_is_held_not_carried_off(scene):
    """A start 25 cm from any object (on the bare table): the Gaussian filter
    used to slide such a pose onto some other surface; now it stays and is lost."""
    cam, depth, gt, _ = scene
    T = np.array(gt["cube"])
    T[:3, 3] += cam.T_base_camera[:3, :3].T @ np.array([0.0, 0.25, 0.0])
    tr = _tracker("gaussian", cam, {"cube": T})
    rng = np.random.default_rng(2)
    for k in range(60):
        d = cam.add_noise(depth, rng)
        d[~((d >= cam.near) & (d <= cam.far))] = np.nan
        s, = tr.update(d, k / 30.0)
    assert np.linalg.norm(s.T_cam_obj[:3, 3] - T[:3, 3]) < 0.01
    assert s.lost


def test_ransac_plane_holds_where_objects_fill_the_region():
    """A close, steep view: a block covers 60 % of the region. The RANSAC
    support plane keeps the table's normal; the least-squares one tilts."""
    from tradedctl.perception.render import PixelGrid
    from tradedctl.perception.startup import plane_depth, plane_fit, plane_fit_ransac
    from tradedctl.scene.camera import CameraModel
    g = PixelGrid(CameraModel(), 4)
    n_true = np.array([0.0, -0.63, -0.78])
    n_true /= np.linalg.norm(n_true)
    dist = 0.8                                        # table plane n.x = -dist (camera frame)
    zt = -dist / (g.dirs @ n_true)                    # depth of the table along each pixel's ray
    rng = np.random.default_rng(0)
    depth = (zt + rng.standard_normal(g.size) * 0.002).astype(np.float32)
    pix = g.roi(zt[g.size // 2] * g.dirs[g.size // 2], 0.12)
    block = pix[: int(0.6 * len(pix))]                # rows of the region: objects 4-8 cm nearer
    base = depth.copy()
    for top in ("rough", "flat"):                     # (flat: the top of a big box, parallel to the table)
        depth = base.copy()
        depth[block] -= rng.uniform(0.04, 0.08, len(block)) if top == "rough" else 0.06
        coef = plane_fit_ransac(g, pix, depth)
        up = coef / np.linalg.norm(coef)
        assert np.degrees(np.arccos(min(1.0, abs(float(up @ n_true))))) < 1.5, top
        bg = plane_depth(g, coef, pix)
        assert np.median(np.abs(bg - zt[pix])) < 0.003, top          # the table, not the box's top
    coef = plane_fit(g, pix, base - np.where(np.isin(np.arange(g.size), block), 0.06, 0.0).astype(np.float32))
    assert np.median(np.abs(plane_depth(g, coef, pix) - zt[pix])) > 0.01   # least squares: neither


def test_levelled_turns_the_nearest_axis_onto_up_and_keeps_yaw():
    from scipy.spatial.transform import Rotation
    from tradedctl.perception.startup import levelled
    up = np.array([0.0, 0.6, 0.8])
    # an upright pose (its z on up), yawed 40 deg, then tilted 20 deg about a horizontal axis
    base = Rotation.align_vectors([up], [[0, 0, 1.0]])[0].as_matrix()
    R_up = Rotation.from_rotvec(np.deg2rad(40) * up).as_matrix() @ base
    tilt = Rotation.from_rotvec(np.deg2rad(20) * np.cross(up, [1.0, 0, 0]) / np.linalg.norm(np.cross(up, [1.0, 0, 0])))
    R = tilt.as_matrix() @ R_up
    L = levelled(R, up)
    assert np.allclose(L[:, 2], up, atol=1e-9)
    assert np.allclose(L.T @ L, np.eye(3), atol=1e-9)
    # the smallest turn: within the 20 deg tilt of the start, and back on the upright pose's yaw
    assert np.degrees(Rotation.from_matrix(L.T @ R).magnitude()) <= 20.0 + 1e-6
    assert np.degrees(Rotation.from_matrix(L.T @ R_up).magnitude()) < 8.0


@pytest.fixture(scope="module")
def steep_scene():
    """Tuning scene 10115 of the robustness benchmark: six objects seen steeply
    from close by (pitch 51 deg, 0.88 m), a cup and a bowl among them; one
    noisy frame, and the benchmark's 4 cm / 20 deg start."""
    from tradedctl.experiments.tracking_robustness import START_ERRORS, build_scene
    cam, clean, gt, info = build_scene(10115)
    names = [n for n in info["names"] if info["visible"][n] >= 20]
    depth = cam.add_noise(clean, np.random.default_rng(10115))
    depth[~((depth >= cam.near) & (depth <= cam.far))] = np.nan
    dist, ang = START_ERRORS[1]
    prng = np.random.default_rng(10115 * 10 + 1)
    init = {n: perturb(gt[n], prng, cam.T_base_camera, dist, ang) for n in names}
    return cam, depth, gt, names, init


@pytest.mark.parametrize("kind", ["particle", "gaussian"])
def test_cup_and_bowl_from_above_found_and_supported(steep_scene, kind):
    """The RANSAC support plane and the levelled hypotheses find them (a
    least-squares plane tilted 25 deg here, and neither was moved, 2.7 and
    2.5 cm off); at the truth both are supported."""
    cam, depth, gt, names, init = steep_scene
    assert {"cup", "bowl"} <= set(names)
    tr = _tracker(kind, cam, {n: gt[n] for n in names})
    st = {s.name: s for s in tr.update(depth, 0.0)}
    for n in ("cup", "bowl"):
        assert st[n].confidence > 0.6, (n, st[n].confidence)
    tr = _tracker(kind, cam, init)
    st = {s.name: s for s in tr.update(depth, 0.0)}
    err = {n: _adds(n, st[n].T_cam_obj, gt) for n in names}
    assert max(err.values()) < 0.01, err


@pytest.mark.parametrize("kind", ["particle", "gaussian"])
def test_relock_turns_a_drifted_yaw_back(scene, kind):
    """A tracked teapot whose filter mean is turned 12 deg about the vertical
    (as a slow yaw drift leaves it) is brought back under 6 deg by the
    re-lock within two re-lock periods; the other objects stay within 1 cm."""
    from scipy.spatial.transform import Rotation
    cam, depth, gt, _ = scene
    tr = _tracker(kind, cam, gt)
    for k in range(3):
        tr.update(depth, k / 30.0)
    f = tr.filter
    i = f.names.index("teapot")
    T = f.mean_center_pose(i).copy()
    up = gt["teapot"][:3, 2]
    T2 = T.copy()
    T2[:3, :3] = Rotation.from_rotvec(np.deg2rad(12.0) * up).as_matrix() @ T[:3, :3]
    f._shift_block(i, T2)
    f._mean_depth[i] = f._render_mean(i, T2)
    st = {s.name: s for s in tr.states()}
    assert metrics.rotation_error("teapot", st["teapot"].T_cam_obj, gt["teapot"]) > 10.0
    relocks = f.relocks
    for k in range(3, 3 + 2 * int(f.startup.relock_every)):
        st = {s.name: s for s in tr.update(depth, k / 30.0)}
    assert f.relocks > relocks
    # (the particle filter's own steady error is 2-5 deg)
    assert metrics.rotation_error("teapot", st["teapot"].T_cam_obj, gt["teapot"]) < 6.0
    assert max(_adds(n, st[n].T_cam_obj, gt) for n in SCENE) < 0.01


def test_relative_noise_measures_the_frame_and_ignores_edges_and_holes():
    """A table with blocks standing on it (depth edges), holes and spurious
    returns: the second-difference measure reads the pixel noise within
    15 %, for depth-proportional noise and for Kinect-like noise alike."""
    from tradedctl.perception.render import PixelGrid
    from tradedctl.perception.startup import relative_noise
    from tradedctl.scene.camera import CameraModel
    g = PixelGrid(CameraModel(), 4)
    n = np.array([0.0, -0.63, -0.78])
    n /= np.linalg.norm(n)
    zt = (-1.0 / (g.dirs @ n)).reshape(g.height, g.width)        # a table 1 m away
    rng = np.random.default_rng(0)
    scene = zt.copy()
    for _ in range(6):                                            # blocks 3-10 cm tall
        r0, c0 = rng.integers(10, g.height - 20), rng.integers(10, g.width - 20)
        scene[r0:r0 + 12, c0:c0 + 15] -= rng.uniform(0.03, 0.10)
    for sigma_of in (lambda z: 0.005 * z, lambda z: 0.0012 + 0.0019 * (z - 0.4) ** 2):
        d = scene + rng.standard_normal(scene.shape) * sigma_of(scene)
        d[rng.random(d.shape) < 0.05] = np.nan                    # holes
        spur = rng.random(d.shape) < 0.005
        d[spur] = rng.uniform(0.4, 4.0, int(spur.sum()))
        rel_true = float(np.median(sigma_of(scene) / scene))
        rel = relative_noise(d)
        assert rel is not None and abs(rel - rel_true) < 0.15 * rel_true, (rel, rel_true)
    assert relative_noise(np.full((5, 5), np.nan)) is None


def test_tolerance_is_the_floor_unless_the_measured_noise_is_larger():
    from tradedctl.perception.startup import tolerance
    z = np.array([0.8, 1.0, 1.5])
    floor = 0.003 + 0.003 * z * z
    assert np.allclose(tolerance(z, 0.003, 0.003), floor)
    assert np.allclose(tolerance(z, 0.003, 0.003, 0.001, 2.5), floor)          # Kinect-like: the floor
    assert np.allclose(tolerance(z, 0.003, 0.003, 0.005, 2.5), np.maximum(floor, 0.0125 * z))
    assert np.allclose(tolerance(z, 0.003, 0.003, 0.005, 0.0), floor)          # off


@pytest.mark.parametrize("kind", ["particle", "gaussian"])
def test_measured_noise_keeps_a_true_pose_supported_under_noisier_depth(scene, kind):
    """Depth-proportional noise of 0.5 % of z with edge drop-outs and holes
    (the robustness benchmark's second model): with the tolerance from the
    measured noise, objects tracked from the truth stay supported; with the
    Kinect-fitted floor alone a fifth of their true surface pixels fail it."""
    from tradedctl.experiments.tracking_robustness import other_noise
    cam, depth, gt, _ = scene
    conf = {}
    for k in (0.0, None):
        cfg = default_params(kind)
        if k is not None:
            cfg["track_status"]["support_noise_factor"] = k
        tr = _tracker(kind, cam, gt, cfg)
        rng = np.random.default_rng(5)
        for f in range(4):
            st = tr.update(other_noise(depth, rng), f / 30.0)
        conf[k] = float(np.mean([s.confidence for s in st]))
        if k is None:
            assert 0.0040 < tr.filter._rel < 0.0060          # it measured the 0.5 %
            assert all(_adds(s.name, s.T_cam_obj, gt) < 0.01 for s in st)
    assert conf[None] > conf[0.0] + 0.05, conf
    assert conf[None] > 0.6, conf
