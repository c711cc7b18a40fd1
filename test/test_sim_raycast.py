"""Ray-cast depth (tradedctl.sim.raycast) agrees with pybullet's render of the same seeded scene."""
import numpy as np
import pytest

from tradedctl import geometry as G
from tradedctl.scene.catalogue import OBJECT_NAMES


@pytest.fixture(scope="module")
def world():
    from tradedctl.sim.world import World
    w = World(seed=3)
    w.set_scene(list(OBJECT_NAMES), seed=3)
    yield w
    w.close()


def _agreement(world, rc):
    f = world.render(noise=False)
    d, seg = rc.render_world(world, noise=False)
    valid = np.isfinite(f.depth)
    good = valid & np.isfinite(d) & (np.abs(d - f.depth) < 0.005)
    return good.sum() / valid.sum(), valid.sum(), (seg == f.seg).mean(), np.isfinite(d) & ~valid


def test_raycast_depth_matches_pybullet(world):
    from tradedctl.sim.raycast import RaycastCamera
    rc = RaycastCamera(world)
    frac, n_valid, seg_agree, extra = _agreement(world, rc)
    assert n_valid > 150000            # the table and the objects fill most of the image
    assert frac >= 0.99, frac
    assert seg_agree >= 0.99, seg_agree
    assert extra.mean() < 0.01         # hardly any depth where pybullet sees nothing
    # the right arm reaching into view (its links are cast again at their new poses)
    T = np.eye(4)
    T[:3, :3] = G.rpy_matrix(np.pi, 0, 0)
    T[:3, 3] = [0.65, -0.35, 0.15]
    world.set_joint_positions(world.inverse_kinematics("right", T))
    world.step(0.01)
    frac2, n2, seg2, extra2 = _agreement(world, rc)
    assert rc.last_rays < 200000        # tight windows: ~124 k rays (the old box windows cast ~375 k)
    assert n2 < n_valid                 # the arm hides part of the table (and is near: < near = NaN)
    assert frac2 >= 0.99, frac2
    assert seg2 >= 0.99
    assert extra2.mean() < 0.01
    # an unchanged state reuses every cast and gives the same image
    d1, _ = rc.render_world(world, noise=False)
    d2, _ = rc.render_world(world, noise=False)
    assert rc.last_rays == 0
    assert np.array_equal(np.isnan(d1), np.isnan(d2)) and np.allclose(d1[np.isfinite(d1)], d2[np.isfinite(d2)])


def test_raycast_noise_is_the_kinect_model(world):
    from tradedctl.sim.raycast import RaycastCamera
    rc = RaycastCamera(world)
    clean, _ = rc.render_world(world, noise=False)
    noisy, _ = rc.render(world.link_poses(), world.object_poses(), np.random.default_rng(0))
    both = np.isfinite(clean) & np.isfinite(noisy)
    r = (noisy - clean)[both] / world.camera.noise_sigma(clean[both])
    assert abs(r.mean()) < 0.02 and 0.97 < r.std() < 1.03


def test_a_still_scene_reuses_its_clean_image(world):
    """Nothing moved: the composed clean image is reused, with the same noise draws as a
    caster that composes it again; a moved object composes a new one."""
    from tradedctl.sim.raycast import RaycastCamera
    a, b = RaycastCamera(world), RaycastCamera(world)
    for _ in range(3):                                      # parts seen first culled are cast whole once
        a.render_world(world, noise=False)
    for seed in (1, 2):
        da, sa = a.render(world.link_poses(), world.object_poses(), np.random.default_rng(seed))
        b._composed = None                                  # b composes every frame
        db, sb = b.render(world.link_poses(), world.object_poses(), np.random.default_rng(seed))
        assert a.last_rays == 0
        assert np.array_equal(da, db, equal_nan=True) and np.array_equal(sa, sb)
    clean1, _ = a.render_world(world, noise=False)
    poses = world.object_poses()
    name = next(iter(poses))
    T = poses[name].copy()
    T[0, 3] += 0.05
    moved, _ = a.render(world.link_poses(), dict(poses, **{name: T}), None)
    assert a.last_rays > 0 and not np.array_equal(moved, clean1, equal_nan=True)
    again, _ = a.render_world(world, noise=False)
    assert np.array_equal(again, clean1, equal_nan=True)


def test_load_collada_reads_rethink_meshes():
    from tradedctl.scene import baxter
    from tradedctl.sim.raycast import load_collada
    V, F = load_collada(str(baxter.description_dir() / "meshes/upper_elbow/E0.DAE"))
    assert len(F) > 10000 and F.max() < len(V)
    ext = V.max(axis=0) - V.min(axis=0)
    assert 0.1 < ext.max() < 0.5   # metres: a ~0.3 m elbow link
