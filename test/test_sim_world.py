"""The simulated world (library side, no ROS): scenes, camera, joints, trajectories, grasp."""
import numpy as np
import pytest

from tradedctl.geometry import invert, transform_points
from tradedctl.scene import baxter, workspace
from tradedctl.scene.catalogue import OBJECT_NAMES, spec
from tradedctl.sim.world import World


@pytest.fixture(scope="module")
def world():
    w = World(seed=0)
    yield w
    w.close()


def test_scene_is_seeded_on_table_and_in_region(world):
    a = world.set_scene(["cup", "cube", "bowl"], seed=3)
    from tradedctl.scene.scenes import place
    c = place(["cup", "cube", "bowl"], 3)
    for n in a:
        assert np.allclose(a[n][:3, 3][:2], c[n][:3, 3][:2], atol=0.01), n   # settling moves < 1 cm
        assert abs(a[n][2, 3] - workspace.TABLE_TOP_Z) < 0.005, n
        assert a[n][2, 2] > 0.99, n                                           # upright
        x, y = a[n][:2, 3]
        assert workspace.PLACEMENT_X[0] - 0.01 <= x <= workspace.PLACEMENT_X[1] + 0.01
        assert workspace.PLACEMENT_Y[0] - 0.01 <= y <= workspace.PLACEMENT_Y[1] + 0.01


def test_bad_scene_leaves_world_unchanged(world):
    before = world.set_scene(["cup", "cube"], seed=1)
    with pytest.raises(ValueError, match="unknown object"):
        world.set_scene(["cup", "banana"], seed=1)
    with pytest.raises(ValueError, match="cannot place"):
        from tradedctl.scene import scenes
        world.set_scene(["bowl", "teapot"], 0, x_range=(0.5, 0.55), y_range=(-0.3, -0.25))
    after = world.object_poses()
    assert set(after) == set(before)
    for n in before:
        assert np.allclose(after[n], before[n], atol=1e-3)


def test_render_camera_model_and_segmentation(world):
    poses = world.set_scene(list(OBJECT_NAMES), seed=2)
    f = world.render()
    assert f.rgb.shape == (480, 640, 3) and f.rgb.dtype == np.uint8
    assert f.depth.shape == (480, 640) and f.depth.dtype == np.float32
    assert f.seg.shape == (480, 640)
    cam = f.camera
    T_cam_base = invert(cam.T_base_camera)
    seen = 0
    for n, T in poses.items():
        # a point on the object's top (centre of its top surface, where the camera sees it)
        top = T @ np.r_[0, 0, spec(n).extents[2] * 0.5, 1.0]
        pc = transform_points(T_cam_base, top[None, :3])[0]
        u, v = np.round(cam.project(pc[None])[0]).astype(int)
        assert 0 <= u < 640 and 0 <= v < 480, n
        if f.seg[v, u] == spec(n).class_id:
            seen += 1
        assert (f.seg == spec(n).class_id).sum() > 100, n
    assert seen >= 5
    # depth: back-projected object pixels lie on the mesh surface (within 1 cm)
    import trimesh
    from scipy.spatial import cKDTree
    from tradedctl.scene.catalogue import load_mesh
    for n in ("cube", "bowl"):
        m = (f.seg == spec(n).class_id)
        pts_c = cam.backproject(f.depth, m)
        pts_o = transform_points(invert(poses[n]) @ cam.T_base_camera, pts_c)
        surf, _ = trimesh.sample.sample_surface(load_mesh(n), 40000, seed=0)
        d = cKDTree(surf).query(pts_o[::7])[0]
        assert np.median(d) < 0.003 and np.percentile(d, 95) < 0.01, (n, np.median(d))


def test_trajectory_follows_and_rejects_bad_input(world):
    names = baxter.arm_joint_names("right")
    q0 = world.joint_positions()
    qa = np.array([q0[n] for n in names])
    qb = qa + np.array([0.2, 0.2, 0.0, -0.2, 0.0, 0.2, 0.3])
    ts = np.linspace(0.1, 1.5, 15)
    Q = qa + (qb - qa) * (ts / ts[-1])[:, None]
    ok, msg = world.execute_trajectory(names, ts, Q)
    assert ok, msg
    q = world.joint_positions()
    assert np.max(np.abs([q[n] for n in names] - qb)) < 0.01
    before = world.joint_positions()
    for bad in ((["nope"], [1.0], [[0.0]]), (names, [1.0], [[np.nan] * 7]), (names, [1.0], [[5.0] * 7]),
                (names, [0.01], [qa])):  # last: far too fast
        ok, msg = world.execute_trajectory(*bad)
        assert not ok and msg
    after = world.joint_positions()
    assert max(abs(after[n] - before[n]) for n in names) < 1e-3


def _move(world, arm, T_target, duration):
    names = baxter.arm_joint_names(arm)
    q_goal = world.inverse_kinematics(arm, T_target)
    q0 = world.joint_positions()
    qa = np.array([q0[n] for n in names])
    qb = np.array([q_goal[n] for n in names])
    ts = np.linspace(0.05, duration, 30)
    ok, msg = world.execute_trajectory(names, ts, qa + (qb - qa) * (ts / duration)[:, None])
    assert ok, msg


def top_grasp_pose(T_obj, height):
    """TCP pointing down above the object's origin, fingers closing along the object's y axis."""
    from tradedctl.geometry import make_pose, rot_z
    yaw = np.arctan2(T_obj[1, 0], T_obj[0, 0])
    return make_pose(rot_z(yaw) @ np.diag([1.0, -1.0, -1.0]), T_obj[:3, 3] + [0, 0, height])


def test_grasp_holds_the_cube_when_lifted(world):
    poses = world.set_scene(["cube"], seed=0)
    T = poses["cube"]
    ok, msg = world.set_gripper("right", closed=False)
    assert ok, msg
    _move(world, "right", top_grasp_pose(T, 0.15), 3.0)
    _move(world, "right", top_grasp_pose(T, 0.02), 1.5)
    assert np.linalg.norm(world.tcp_pose("right")[:3, 3] - (T[:3, 3] + [0, 0, 0.02])) < 0.01
    ok, msg = world.set_gripper("right", closed=True)
    assert ok and world.held_object("right") == "cube", msg
    z0 = world.object_poses()["cube"][2, 3]
    hand0 = world.tcp_pose("right")[2, 3]
    _move(world, "right", top_grasp_pose(T, 0.12), 1.5)
    world.step(0.5)
    rise = world.object_poses()["cube"][2, 3] - z0
    assert abs(rise - (world.tcp_pose("right")[2, 3] - hand0)) < 0.01 and rise > 0.08, rise
    ok, msg = world.set_gripper("right", closed=False)
    assert ok and world.held_object("right") is None
    world.step(1.0)
    assert abs(world.object_poses()["cube"][2, 3] - workspace.TABLE_TOP_Z) < 0.01   # back on the table
    assert world.set_gripper("middle", closed=True)[0] is False


def test_concave_collision_a_ball_falls_into_the_bowl(world):
    from tradedctl.geometry import make_pose
    z = workspace.TABLE_TOP_Z
    world.set_object_poses({"bowl": make_pose(t=(0.6, -0.3, z)),
                            "sphere": make_pose(t=(0.6, -0.3, z + 0.12))}, settle=1.5)
    P = world.object_poses()
    assert P["sphere"][2, 3] - z < 0.03            # inside the bowl, not resting on a hull over it
    assert np.linalg.norm(P["sphere"][:2, 3] - [0.6, -0.3]) < 0.06
    assert abs(P["bowl"][2, 3] - z) < 0.005


def test_scene_of_seven_is_stable(world):
    a = world.set_scene(list(OBJECT_NAMES), seed=4)
    world.step(1.5)
    b = world.object_poses()
    for n in OBJECT_NAMES:
        assert np.linalg.norm(a[n][:3, 3] - b[n][:3, 3]) < 0.005, n
        assert b[n][2, 2] > 0.99, n


def test_depth_noise_is_kinect_like():
    w = World(seed=0, noise=True)
    try:
        w.set_scene(["bowl"], seed=0)
        clean = w.render(noise=False).depth
        noisy = w.render().depth
        ok = np.isfinite(clean) & np.isfinite(noisy)
        r = (noisy[ok] - clean[ok]) / w.camera.noise_sigma(clean[ok])
        assert 0.9 < r.std() < 1.1 and abs(r.mean()) < 0.05
        # the noise never invents a return where the clean render has none
        assert not np.any(np.isfinite(noisy) & np.isnan(clean))
    finally:
        w.close()


def table_hits(cam):
    """Per pixel: the depth (camera z) and the base-frame point where its ray meets the
    table-top plane."""
    R, t = cam.T_base_camera[:3, :3], cam.T_base_camera[:3, 3]
    d = cam.rays() @ R.T
    z = (workspace.TABLE_TOP_Z - t[2]) / d[..., 2]
    return z, t + d * z[..., None]


def test_table_depth_matches_the_camera_model_exactly(world):
    """Each pixel's depth on the table top equals the analytic ray/plane depth of CameraModel."""
    world.set_scene(["cube"], seed=0)
    f = world.render()
    z, P = table_hits(f.camera)
    on_table = ((np.abs(P[..., 0] - workspace.TABLE_CENTER[0]) < workspace.TABLE_SIZE[0] / 2 - 0.02)
                & (np.abs(P[..., 1] - workspace.TABLE_CENTER[1]) < workspace.TABLE_SIZE[1] / 2 - 0.02)
                & (f.seg == 0) & np.isfinite(f.depth))
    assert on_table.sum() > 50000
    err = np.abs(f.depth - z)[on_table]
    assert np.median(err) < 2e-4 and np.percentile(err, 90) < 1e-3, (np.median(err), world.renderer)


def test_several_worlds_in_one_process_render(world):
    """A second World (TinyRenderer if the first holds EGL) can come and go; both keep rendering."""
    world.set_scene(["cube"], seed=0)
    a = world.render()
    w2 = World(seed=1)
    w2.set_scene(["cube"], seed=0)
    b = w2.render()
    w2.close()
    c = world.render()
    assert np.array_equal(a.seg, c.seg)
    assert (b.seg == 1).sum() > 100 and abs(int((a.seg == 1).sum()) - int((b.seg == 1).sum())) < 30


def test_start_pose_leaves_the_placement_region_in_view():
    """At the start pose no part of the robot hides the table around the placement region."""
    w = World(seed=0)
    try:
        w.set_scene([], seed=0)
        f = w.render()
        z, P = table_hits(f.camera)
        m = 0.08
        region = ((P[..., 0] > workspace.PLACEMENT_X[0] - m) & (P[..., 0] < workspace.PLACEMENT_X[1] + m)
                  & (P[..., 1] > workspace.PLACEMENT_Y[0] - m) & (P[..., 1] < workspace.PLACEMENT_Y[1] + m))
        assert region.sum() > 30000
        assert np.all(np.abs(f.depth[region] - z[region]) < 0.002)
        q = w.joint_positions()
        assert np.allclose([q[n] for n in baxter.arm_joint_names("right")], baxter.named_pose("ready"), atol=0.01)
    finally:
        w.close()
