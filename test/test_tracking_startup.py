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
