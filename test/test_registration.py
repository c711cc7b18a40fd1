"""mask_pose / mesh_pose on synthetic partial views, and the initialiser
(library and its ROS core, no master) on a rendered frame."""
import contextlib

import numpy as np
import pytest

from tradedctl.geometry import invert, make_pose, rot_x, rot_z
from tradedctl.perception import metrics as M
from tradedctl.perception import registration as R
from tradedctl.scene.camera import CameraModel

CAM = CameraModel()
T_CAM_BASE = invert(CAM.T_base_camera)
UP = T_CAM_BASE[:3, :3] @ np.array([0, 0, 1.0])


def partial_view(name, T, rng, noise=0.002):
    P, N = R.model_points(name, 3000, 7), R.model_normals(name, 3000, 7)
    Pc, Nc = P @ T[:3, :3].T + T[:3, 3], N @ T[:3, :3].T
    vis = np.einsum("ij,ij->i", Nc, Pc) < 0
    return Pc[vis] + rng.normal(0, noise, (vis.sum(), 3))


def test_mask_pose_is_centroid_plus_2cm():
    pts = np.array([[0, 0, 1.0], [0.02, 0, 1.0], [0, 0.02, 1.2]])
    T = R.mask_pose(pts)
    assert np.allclose(T[:3, :3], np.eye(3))
    assert np.allclose(T[:3, 3], pts.mean(0) + [0, 0, 0.02])
    with pytest.raises(ValueError):
        R.mask_pose(np.zeros((0, 3)))


@pytest.mark.parametrize("name", ["cube", "lego_toy", "teapot", "jug"])
def test_mesh_pose_recovers_pose_from_partial_view(name):
    rng = np.random.default_rng(1)
    errs = []
    for k in range(3):
        T_base = make_pose(rot_z(rng.uniform(-np.pi, np.pi)), [0.65 + 0.05 * k, -0.2, -0.15])
        T = T_CAM_BASE @ T_base
        r = R.mesh_pose(partial_view(name, T, rng), name, up_cam=UP, upright=True)
        errs.append(M.add_s(R.model_points(name), r.T, T))
        assert np.allclose(r.T[:3, :3] @ r.T[:3, :3].T, np.eye(3), atol=1e-6)
    assert max(errs) < 0.01, errs
    # without the up axis (24 cube-group starts) it still works on a tilted object
    T = T_CAM_BASE @ make_pose(rot_x(0.3) @ rot_z(1.0), [0.7, -0.1, -0.1])
    r = R.mesh_pose(partial_view(name, T, rng), name)
    assert M.add_s(R.model_points(name), r.T, T) < 0.015


def test_mesh_pose_rejects_tiny_clouds_and_upright_projection():
    with pytest.raises(ValueError):
        R.mesh_pose(np.zeros((3, 3)), "cube")
    T = make_pose(rot_x(0.2) @ rot_z(0.5), [0.1, 0.2, 1.0])
    up = np.array([0, 0, 1.0])
    c = np.array([0, 0, 0.05])
    Tu = R.upright_projection(T, up, c)
    assert np.allclose(Tu[:3, 2], up)
    assert np.allclose(Tu[:3, :3] @ c + Tu[:3, 3], T[:3, :3] @ c + T[:3, 3])


@pytest.fixture(scope="module")
def frame():
    from tradedctl.sim.world import World
    w = World(seed=0, noise=True)
    poses = w.set_scene(["cube", "teapot", "cup", "bowl"], seed=11)
    f = w.render()
    yield f, poses
    w.close()


def test_initializer_on_rendered_frame(frame):
    from tradedctl.perception.initializer import GroundTruthDetector, ObjectInitializer
    f, poses = frame
    det = GroundTruthDetector()
    det.seg = f.seg
    init = ObjectInitializer(det, camera=f.camera, mesh_kwargs={"upright": True})
    res = init.find(f.rgb, f.depth)
    found = res.by_name()
    assert set(found) == set(poses)
    assert set(res.missing) == {"sphere", "lego_toy", "jug"}
    Tcb = invert(f.camera.T_base_camera)
    for n, o in found.items():
        assert M.add_s(R.model_points(n), o.T_mesh, Tcb @ poses[n]) < 0.02, n
    with pytest.raises(ValueError, match="unknown"):
        init.find(f.rgb, f.depth, ["unicorn"])
    with pytest.raises(ValueError, match="camera"):
        init.find(f.rgb[::2, ::2].copy(), f.depth[::2, ::2].copy())


def test_ros_core_bad_input(frame):
    rospy = pytest.importorskip("rospy")
    from sensor_msgs.msg import Image
    from tradedctl.perception.initializer import GroundTruthDetector, ObjectInitializer
    from tradedctl.ros.convert import array_to_depth_image, array_to_rgb_image, camera_info_msg
    from tradedctl.ros.initializer import InitializerCore
    f, poses = frame
    det = GroundTruthDetector()
    det.seg = f.seg
    core = InitializerCore(ObjectInitializer(det, camera=f.camera, mesh_kwargs={"upright": True}))
    r, _ = core.find([])
    assert not r.success and "received yet" in r.message
    stamp = rospy.Time(5)
    core.on_rgb(array_to_rgb_image(f.rgb, "head_camera", stamp))
    core.on_info(camera_info_msg(f.camera, stamp))
    core.on_depth(array_to_depth_image(f.depth[::2, ::2], "head_camera", stamp))
    r, _ = core.find([])
    assert not r.success and "camera_info" in r.message
    bad = Image(height=480, width=640, encoding="mono8", step=640, data=bytes(640 * 480))
    bad.header.stamp = stamp
    core.on_depth(bad)
    r, _ = core.find([])
    assert not r.success and "encoding" in r.message
    core.on_depth(array_to_depth_image(f.depth, "head_camera", stamp))
    r, _ = core.find(["unicorn"])
    assert not r.success and "unknown" in r.message
    r, _ = core.find(["cube", "sphere"])   # sphere is not in the scene
    assert not r.success and "sphere: not detected" in r.message
    assert [s.name for s in r.found_objects] == ["cube"]
    r, _ = core.find([])
    assert r.success and sorted(s.name for s in r.found_objects) == sorted(poses)
    s = r.found_objects[0]
    assert s.pose.header.frame_id == "head_camera" and s.pose.header.stamp == stamp
    assert s.ori.directory == "meshes" and s.ori.name == s.name + ".obj"


def test_cpd_rigid_matches_pycpd_without_scale():
    """Our batched fixed-scale CPD against pycpd's RigidRegistration on a
    full (not partial) cloud, where pycpd's scale stays ~1."""
    from pycpd import RigidRegistration
    rng = np.random.default_rng(0)
    Y = R.model_points("teapot", 2000, 3)[rng.choice(2000, 200, replace=False)]
    T = make_pose(rot_z(0.4) @ rot_x(0.2), [0.01, -0.02, 0.03])
    X = Y @ T[:3, :3].T + T[:3, 3] + rng.normal(0, 0.001, Y.shape)
    Rb, tb, s2 = R.cpd_rigid(X, Y, np.eye(3)[None], np.zeros((1, 3)), iterations=60, w=0.0)
    ref = RigidRegistration(X=X, Y=Y, max_iterations=60, tolerance=1e-12)
    TY, (s, Rp, tp) = ref.register()
    assert abs(s - 1) < 0.02
    assert np.allclose(Rb[0], T[:3, :3], atol=0.02)
    assert np.allclose(Rb[0], Rp.T, atol=0.02)              # pycpd: TY = s Y R + t
    assert np.allclose(tb[0], T[:3, 3], atol=0.003)
    # batching: each hypothesis evolves independently
    R2, t2, _ = R.cpd_rigid(X, Y, np.stack([np.eye(3), rot_z(2.5)]), np.zeros((2, 3)), iterations=60, w=0.0)
    assert np.allclose(R2[0], Rb[0], atol=1e-6)


def test_ros_core_camera_pose_from_tf_else_constant():
    pytest.importorskip("rospy")
    from tradedctl.ros.initializer import InitializerCore
    from tradedctl.scene.camera import camera_pose
    T30 = camera_pose(30.0, 0.85, azimuth_deg=117.0)
    core = InitializerCore(None, camera_pose=lambda frame, stamp: T30)
    assert np.allclose(core.T_base_pose("head_camera", None), T30) and core.camera_pose_source == "tf"
    for bad in (lambda f, s: None, lambda f, s: np.full((4, 4), np.nan), lambda f, s: 2 * np.eye(4)):
        core = InitializerCore(None, camera_pose=bad)
        assert np.allclose(core.T_base_pose("head_camera", None), CAM.T_base_camera)
        assert core.camera_pose_source.startswith("constant (tf base->head_camera")


def test_mesh_pose_gets_the_handle_side_right_on_renders():
    """The symmetry-aware search on rendered frames with ground-truth masks: the teapot's, jug's and
    cup's yaw (rotation error modulo symmetry, degrees) and the lego brick's half-turn."""
    from tradedctl.perception.initializer import GroundTruthDetector, ObjectInitializer
    from tradedctl.sim.world import World
    w = World(seed=0, noise=True)
    det = GroundTruthDetector()
    init = ObjectInitializer(det, camera=w.camera, mesh_kwargs={"upright": True})
    errs = {n: [] for n in ("teapot", "jug", "cup", "lego_toy")}
    try:
        for seed in (101, 102, 103):
            poses = w.set_scene(list(errs), seed=seed)
            f = w.render()
            det.seg = f.seg
            found = init.find(f.rgb, f.depth, list(errs)).by_name()
            for n in errs:
                errs[n].append(M.rotation_error(n, found[n].T_mesh, invert(f.camera.T_base_camera) @ poses[n]))
    finally:
        w.close()
    allv = sum(errs.values(), [])
    assert np.median(allv) < 10 and sum(e > 30 for e in allv) <= 1, errs


def test_mesh_pose_stands_the_object_on_the_table(frame):
    """Upright objects resting on the table get their frame's origin on the table read around the
    mask (within 5 mm); a cloud lifted 10 cm above it is not pulled down."""
    from scipy.ndimage import binary_erosion
    f, poses = frame
    cam = f.camera
    up = np.asarray(cam.T_base_camera)[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    Tcb = invert(cam.T_base_camera)
    from tradedctl.scene.catalogue import spec
    for n in ("teapot", "cup", "cube"):
        m = f.seg == spec(n).class_id
        pts = cam.backproject(f.depth, binary_erosion(m))
        gt = (Tcb @ poses[n])[:3, 3] @ up
        table = R.resting_height(pts, n, up, f.depth, cam, m)
        assert table is not None and abs(table - gt) < 0.005, n
        r = R.mesh_pose(pts, n, up_cam=up, depth=f.depth, camera=cam, mask=m, upright=True)
        assert abs(r.T[:3, 3] @ up - gt) < 0.005, n
        assert R.resting_height(pts + 0.10 * up, n, up, f.depth, cam, m) is None, n


def test_the_cups_handle_seen_or_hidden_on_renders():
    """The handle term (issue 17): the cup alone on the table before the head camera, Kinect noise,
    its ground-truth mask, with the handle's pixels taken out where it sticks out past the body (as
    the detector's masks often leave a thin handle out; in front of the body they stay). Handle to
    the side, turned 50 deg from straight away (peeking past the body) or toward the camera: the
    yaw within 10 deg (the session-7 search: 56-94 deg off with such masks). Handle straight behind
    the body, or 15 deg off it: no view tells the yaw, and the estimate keeps the handle hidden
    (within the ~35 deg either side of straight away that the body covers), not on a side the
    camera would see."""
    from scipy.ndimage import binary_dilation
    from tradedctl.perception.initializer import GroundTruthDetector, ObjectInitializer
    from tradedctl.scene.catalogue import spec
    from tradedctl.sim.world import World
    w = World(seed=0, noise=True)
    det = GroundTruthDetector()
    init = ObjectInitializer(det, camera=w.camera, mesh_kwargs={"upright": True})
    T0 = w.set_scene(["cup"], seed=3)["cup"]
    cam_base = np.asarray(w.camera.T_base_camera)[:3, 3]
    away = np.degrees(np.arctan2(*(T0[:2, 3] - cam_base[:2])[::-1]))    # handle (+x) pointing away
    handle = R.feature_surface("cup")[0]
    assert handle[:, 0].min() > 0.04 and np.hypot(handle[:, 0], handle[:, 1]).min() > 0.045   # the handle
    errs = {}
    try:
        for off in (90, -90, 50, 180, 0, 15):
            T = make_pose(rot_z(np.radians(away + off)), T0[:3, 3])
            poses = w.set_object_poses({"cup": T}, settle=0.05)
            f = w.render()
            T_gt = invert(f.camera.T_base_camera) @ poses["cup"]
            uv = np.round(f.camera.project(handle @ T_gt[:3, :3].T + T_gt[:3, 3])).astype(int)
            hp = np.zeros(f.seg.shape, bool)
            hp[uv[:, 1], uv[:, 0]] = True
            seg = f.seg.copy()
            if abs(off) < 180:
                seg[binary_dilation(hp, iterations=2) & (seg == spec("cup").class_id)] = 0
            det.seg = seg
            o = init.find(f.rgb, f.depth, ["cup"]).by_name()["cup"]
            est_base = f.camera.T_base_camera @ o.T_mesh
            yaw = np.degrees(np.arctan2(est_base[1, 0], est_base[0, 0]))
            errs[off] = (round(M.rotation_error("cup", o.T_mesh, T_gt), 1),
                         round((yaw - away + 180) % 360 - 180, 1))
    finally:
        w.close()
    for off in (90, -90, 50, 180):
        assert errs[off][0] < 10, errs
    for off in (0, 15):
        assert errs[off][0] <= 40 and abs(errs[off][1]) <= 35, errs


def test_a_partial_mask_of_the_brick_is_put_where_its_silhouette_fits():
    """The silhouette alignment (issue 17, session 10): the lego brick alone before the head camera,
    Kinect noise, its ground-truth mask cut in half (the left or right half of its pixels, as a
    detector's mask that leaves part of a small object out; the depth outside the mask still shows
    the rest). The translation-only ICP slides along such a partial view (1.1-1.7 cm off in half of
    these views with ``ALIGN_ROUNDS`` 0); with the yaws moved so that their silhouette lies on the
    mask, every pose is within 5 mm and 10 deg. At the true pose the silhouette's move is under 3 mm."""
    from scipy.ndimage import binary_erosion
    from tradedctl.scene.catalogue import spec
    from tradedctl.sim.world import World
    w = World(seed=0, noise=True)
    out = []
    try:
        T0 = w.set_scene(["lego_toy"], seed=3)["lego_toy"]
        for yaw in (30, 60, 90):
            poses = w.set_object_poses({"lego_toy": make_pose(rot_z(np.radians(yaw)), T0[:3, 3])}, settle=0.05)
            f = w.render()
            cam = f.camera
            T_gt = invert(cam.T_base_camera) @ poses["lego_toy"]
            up = np.asarray(cam.T_base_camera)[:3, :3].T @ np.array([0.0, 0.0, 1.0])
            seg = f.seg == spec("lego_toy").class_id
            cut = np.median(np.nonzero(seg)[1])
            cols = np.arange(seg.shape[1])[None, :]
            for m in (seg & (cols < cut), seg & (cols >= cut)):
                pts = cam.backproject(f.depth, binary_erosion(m))
                ctx = R.RenderContext("lego_toy", f.depth, cam, m, R.clean_cloud(pts, "lego_toy").mean(axis=0))
                assert np.linalg.norm(ctx.visible_shift(T_gt[None, :3, :3], T_gt[None, :3, 3])) < 0.003
                r = R.mesh_pose(pts, "lego_toy", up_cam=up, depth=f.depth, camera=cam, mask=m, upright=True)
                out.append((yaw, round(100 * M.t_error(r.T, T_gt), 2), round(M.rotation_error("lego_toy", r.T, T_gt), 1)))
    finally:
        w.close()
    assert all(t < 0.5 and rot < 10 for _, t, rot in out), out


@contextlib.contextmanager
def _pitch30_world():
    """The hidden-handle tests' world: the camera pitched 30 deg (``initialization``'s pitch-30
    condition), Kinect noise; closed after."""
    from tradedctl.perception.dataset import random_camera_pose
    from tradedctl.sim.world import World
    w = World(seed=0, noise=True)
    w.camera = w.camera.with_pose(random_camera_pose(np.random.default_rng(0), "pitch30"))
    try:
        yield w
    finally:
        w.close()


def _cup_views(w, offsets):
    """The cup alone (scene seed 3), its handle turned ``off`` deg from pointing straight away from
    the camera, for each of ``offsets``: yields (off, frame, its true pose and the table's up, both
    in the camera frame)."""
    T0 = w.set_scene(["cup"], seed=3)["cup"]
    cam_base = np.asarray(w.camera.T_base_camera)[:3, 3]
    away = np.degrees(np.arctan2(*(T0[:2, 3] - cam_base[:2])[::-1]))    # handle (+x) pointing away
    for off in offsets:
        poses = w.set_object_poses({"cup": make_pose(rot_z(np.radians(away + off)), T0[:3, 3])}, settle=0.05)
        f = w.render()
        yield (off, f, invert(f.camera.T_base_camera) @ poses["cup"],
               np.asarray(f.camera.T_base_camera)[:3, :3].T @ np.array([0.0, 0.0, 1.0]))


def test_a_hidden_handle_says_how_far_the_yaw_can_be_trusted():
    """``MeshPoseResult.yaw_spread`` (issue 17, session 10): the cup alone, the camera pitched 30 deg
    (``initialization``'s pitch-30 condition; from the head camera's 58 deg the handle shows over the
    body), Kinect noise, its ground-truth mask. Handle straight away from the camera (behind the body): the
    yaws that keep it hidden explain the view equally, the spread is at least 20 deg and bounds the
    error; handle to the side (seen): spread 0 and the yaw within 10 deg. The symmetric bowl: 0."""
    from tradedctl.scene.catalogue import spec
    out = {}
    with _pitch30_world() as w:
        for off, f, T_gt, up in _cup_views(w, (0, 90)):
            cam = f.camera
            m = f.seg == spec("cup").class_id
            r = R.mesh_pose(cam.backproject(f.depth, m), "cup", up_cam=up, depth=f.depth, camera=cam, mask=m,
                            upright=True)
            out[off] = (round(M.rotation_error("cup", r.T, T_gt), 1), r.yaw_spread)
            if off == 0:   # the initializer carries the spread and says it beside the pose
                from tradedctl.perception.initializer import (GroundTruthDetector, ObjectInitializer,
                                                              yaw_note)
                det = GroundTruthDetector()
                det.seg = f.seg
                found = ObjectInitializer(det, camera=cam, mesh_kwargs={"upright": True}).find(
                    f.rgb, f.depth, ["cup"]).found
                note = (found[0].yaw_spread, yaw_note(found))
        poses = w.set_scene(["bowl"], seed=3)
        f = w.render()
        m = f.seg == spec("bowl").class_id
        up = np.asarray(f.camera.T_base_camera)[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        bowl = R.mesh_pose(f.camera.backproject(f.depth, m), "bowl", up_cam=up, depth=f.depth, camera=f.camera,
                           mask=m, upright=True).yaw_spread
    assert out[0][1] >= 20 and out[0][0] <= out[0][1] + 5, out
    assert note[0] >= 20 and note[1] == f"cup yaw +-{note[0]:.0f} deg", note
    assert out[90][1] == 0 and out[90][0] < 10, out
    assert bowl == 0


def test_circular_runs_of_the_coarse_yaws():
    """``circular_runs`` (session 11): the runs of True of a circular sequence, a run across the end
    read as one."""
    assert R.circular_runs([1, 1, 0, 0, 1, 1, 1, 0, 1]) == [(4, 3), (8, 3)]     # 8, 0, 1 wraps
    assert R.circular_runs([0, 1, 1, 0]) == [(1, 2)]
    assert R.circular_runs([1, 1, 1]) == [(0, 3)]
    assert R.circular_runs([0, 0]) == []
    assert sorted(R.circular_runs([1, 0, 1, 0])) == [(0, 1), (2, 1)]


def test_two_disjoint_runs_of_hidden_handle_yaws_give_a_spread_of_180():
    """``MeshPoseResult.yaw_spread`` (session 11): where the yaws that hide the cup's handle form two
    disjoint runs, the view does not say which run holds the handle: the spread is 180. Hand-made
    view: the cup of the hidden-handle test (pitch 30, Kinect noise) and a hand-made pole in front of
    its lower middle (a band of the depth image 8 cm nearer, cut from the mask as a detector would).
    A handle behind the body and one turned toward the camera behind the pole both fit; with the
    handle toward the camera the middle of the run behind the body is returned (176 deg off, where the
    session-10 code said 40). With the handle to the side (seen) the spread stays 0."""
    from tradedctl.scene.catalogue import spec
    out = {}
    with _pitch30_world() as w:
        for off, f, T_gt, up in _cup_views(w, (0, 180, 90)):
            cam = f.camera
            m0 = f.seg == spec("cup").class_id
            ys, xs = np.nonzero(m0)
            zc = float(np.median(f.depth[m0]))
            uc, hw = int(round(np.median(xs))), int(round(0.03 * cam.fx / zc))
            pole = np.zeros_like(m0)
            pole[int(ys.max() - 0.7 * (ys.max() - ys.min())):, uc - hw:uc + hw + 1] = True
            depth = np.where(pole, zc - 0.08, f.depth)
            m = m0 & ~pole
            dbg = {}
            r = R.mesh_pose_rendered(cam.backproject(depth, m), "cup", up, depth, cam, m, upright=True, debug=dbg)
            runs = [k for k in R.circular_runs(dbg["features"].exposed < R.FEATURE_HIDDEN) if k[1] >= R.FEATURE_RUN]
            out[off] = (round(M.rotation_error("cup", r.T, T_gt), 1), r.yaw_spread, len(runs))
    assert out[0][2] == 2 and out[0][1] == 180.0, out
    assert out[180][1] == 180.0 and out[180][0] <= out[180][1], out
    assert out[90][1] == 0 and out[90][0] < 10, out
