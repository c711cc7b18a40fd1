"""ADD-S / AUC metrics against hand-computed toolbox values."""
import numpy as np
import pytest

from tradedctl.geometry import make_pose, rot_z
from tradedctl.perception import metrics as M


def test_perfect_and_misses():
    assert M.auc([0.0] * 10) == pytest.approx(100.0)
    assert M.lt2cm([0.0] * 10) == pytest.approx(100.0)
    # half the detections missed: n counts them
    assert M.auc([0.0] * 5 + [np.inf] * 5) == pytest.approx(50.0)
    assert M.lt2cm([0.0, np.inf]) == pytest.approx(50.0)
    assert M.auc([]) == 0.0 and M.auc([np.inf, 0.5]) == 0.0


def test_vocap_right_endpoint_rule():
    # toolbox: d=[0.02,0.05], acc=[.5,1]; mrec=[0,.02,.05,.1], mpre=[0,.5,1,1]
    # ap = (.02*.5 + .03*1 + .05*1)*10 = 0.9
    assert M.auc([0.05, 0.02]) == pytest.approx(90.0)
    # the quirk: exact step area would be 85.0 (exceeds by max d/(0.1 n) = 25)
    # errors above 0.1 are failures
    assert M.auc([0.02, 0.2]) == pytest.approx((0.02 * 0.5 + 0.08 * 0.5) * 1000)
    # strict < 2 cm
    assert M.lt2cm([0.02, 0.0199]) == pytest.approx(50.0)


def test_add_s_direction_and_symmetry():
    # a ring symmetric about z: ADD-S under a z rotation ~ 0, ADD large
    a = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    pts = np.c_[0.05 * np.cos(a), 0.05 * np.sin(a), np.zeros_like(a)]
    T_gt = make_pose(t=[0.1, 0.2, 0.8])
    T_est = T_gt @ make_pose(rot_z(0.7))
    assert M.add_s(pts, T_est, T_gt) < 1e-3
    assert M.add(pts, T_est, T_gt) > 0.02
    # translation offset: ADD-S == offset for a single point
    one = np.zeros((1, 3))
    assert M.add_s(one, make_pose(t=[0.03, 0, 0]), np.eye(4)) == pytest.approx(0.03)
    # direction (toolbox adi): each gt-posed point to its nearest est-posed point.
    # Points 0, 1, 1.1 on x shifted by +1: gt->est gives (1 + 0 + 0.1) / 3, the
    # other direction (0 + 0.9 + 1.0) / 3.
    line = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.1, 0, 0]])
    d = M.add_s(line, make_pose(t=[1.0, 0, 0]), np.eye(4))
    assert d == pytest.approx(1.1 / 3)
    assert d != pytest.approx(1.9 / 3)
    assert M.add_s(pts, None, T_gt) == np.inf


def test_t_and_r_errors():
    pts = np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.05, 0]])
    T_gt = make_pose(t=[0, 0, 1])
    T_est = make_pose(rot_z(np.pi / 2), [0.01, 0, 1])
    assert M.t_error(T_est, T_gt) == pytest.approx(0.01)
    r = M.r_error(pts, T_est, T_gt)
    assert r == pytest.approx(M.add_s(pts, make_pose(rot_z(np.pi / 2), [0, 0, 1]), T_gt))
    assert r > 0.01
    th, acc = M.accuracy_curve([0.0, 0.05, np.inf])
    assert acc[0] == pytest.approx(100 / 3) and acc[-1] == pytest.approx(200 / 3)


# --- rotation error modulo symmetry (hand-made poses) ------------------------
from scipy.spatial.transform import Rotation as _Rot  # noqa: E402

from tradedctl.perception.metrics import rotation_error, add_or_adds  # noqa: E402


def _T(rotvec_deg=(0, 0, 0), t=(0, 0, 0), seq=None, angles=None):
    T = np.eye(4)
    if seq is not None:
        T[:3, :3] = _Rot.from_euler(seq, angles, degrees=True).as_matrix()
    else:
        T[:3, :3] = _Rot.from_rotvec(np.radians(rotvec_deg)).as_matrix()
    T[:3, 3] = t
    return T


def test_rotation_error_asymmetric_objects_see_every_yaw():
    for name in ("teapot", "jug", "cup"):
        assert rotation_error(name, _T((0, 0, 90)), _T()) == pytest.approx(90.0, abs=1e-6)
        assert rotation_error(name, _T((0, 0, 180)), _T()) == pytest.approx(180.0, abs=1e-6)
        assert rotation_error(name, _T((0, 0, 7)), _T((0, 0, 0))) == pytest.approx(7.0, abs=1e-6)


def test_rotation_error_lego_half_turn_is_free_but_quarter_is_not():
    assert rotation_error("lego_toy", _T((0, 0, 180)), _T()) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error("lego_toy", _T((0, 0, 90)), _T()) == pytest.approx(90.0, abs=1e-6)
    assert rotation_error("lego_toy", _T((0, 0, 170)), _T()) == pytest.approx(10.0, abs=1e-6)
    # a flip (studs down) is not a symmetry of the brick
    assert rotation_error("lego_toy", _T((180, 0, 0)), _T()) == pytest.approx(180.0, abs=1e-6)


def test_rotation_error_bowl_ignores_yaw_and_sees_tilt():
    assert rotation_error("bowl", _T((0, 0, 123)), _T()) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error("bowl", _T(seq="zx", angles=(40, 15)), _T()) == pytest.approx(15.0, abs=1e-6)


def test_rotation_error_cube_group_and_sphere():
    for rv in ((90, 0, 0), (0, 90, 0), (0, 0, 90), (0, 0, 180), (120 / np.sqrt(3),) * 3):
        assert rotation_error("cube", _T(rv), _T()) == pytest.approx(0.0, abs=1e-4)
    assert rotation_error("cube", _T((0, 0, 45)), _T()) == pytest.approx(45.0, abs=1e-6)
    assert rotation_error("cube", _T((0, 0, 100)), _T()) == pytest.approx(10.0, abs=1e-6)
    assert rotation_error("sphere", _T((33, 12, 80)), _T()) == 0.0


def test_rotation_error_is_relative_to_the_truth_and_a_miss_is_inf():
    gt = _T((10, -20, 65), t=(0.5, 0.1, 0.2))
    est = gt.copy()
    est[:3, :3] = est[:3, :3] @ _Rot.from_rotvec(np.radians([0, 0, 30])).as_matrix()
    assert rotation_error("teapot", est, gt) == pytest.approx(30.0, abs=1e-6)
    assert rotation_error("teapot", None, gt) == np.inf


def test_add_or_adds_picks_add_for_asymmetric():
    pts = np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.05, 0], [0, -0.05, 0]])
    half = _T((0, 0, 180))
    assert add_or_adds("lego_toy", pts, half, _T()) == pytest.approx(0.0, abs=1e-9)   # ADD-S
    assert add_or_adds("teapot", pts, half, _T()) > 0.09                             # ADD


def test_rotation_error_cup_sees_the_handle_side_in_any_frame():
    """The cup is a body of revolution except for its handle (catalogue symmetry 'none'): a turn
    about its own axis moves the handle and counts in full, in whatever frame the poses are given
    (camera pitched, cup anywhere); a half turn puts the handle on the other side (180 deg, not
    0); a tilt adds to the yaw as one geodesic angle; ADD (not ADD-S) sees the handle move."""
    cam = _T((-118, 4, 31), t=(0.2, -0.1, 0.9))           # an arbitrary camera pose
    gt = cam @ _T((0, 0, 40), t=(0.65, 0.05, 0.76))        # the cup upright, yaw 40, in the camera frame
    handle = np.array([[0.072, 0.0, 0.05], [0.06, 0.0, 0.02], [0.06, 0.0, 0.08], [-0.04, 0.0, 0.05]])
    for yaw in (5, -15, 90, 179, 180, 345):
        est = gt @ _T((0, 0, yaw))
        want = abs((yaw + 180) % 360 - 180)
        assert rotation_error("cup", est, gt) == pytest.approx(want, abs=1e-6), yaw
        assert rotation_error("cup", gt, est) == pytest.approx(want, abs=1e-6), yaw
        # the handle tip moves by the chord of the turn, and ADD (the cup's rotation-aware distance) sees it
        tip = 2 * 0.072 * np.sin(np.radians(want) / 2)
        d = M.add(handle[:1], est, gt)
        assert d == pytest.approx(tip, abs=1e-9), yaw
    assert add_or_adds("cup", handle, gt @ _T((0, 0, 180)), gt) == pytest.approx(
        M.add(handle, gt @ _T((0, 0, 180)), gt))
    # a 10 deg tilt on top of a 30 deg turn: one geodesic angle, not a sum and not the turn alone
    est = gt @ _T((0, 0, 30)) @ _T((10, 0, 0))
    expected = np.degrees(_Rot.from_matrix(_T((0, 0, 30))[:3, :3] @ _T((10, 0, 0))[:3, :3]).magnitude())
    assert rotation_error("cup", est, gt) == pytest.approx(expected, abs=1e-6)
    assert 30.0 < expected < 40.0
    # the same handle error is read by the symmetric objects as nothing (bowl: any yaw) or half (lego)
    assert rotation_error("bowl", gt @ _T((0, 0, 180)), gt) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error("lego_toy", gt @ _T((0, 0, 180)), gt) == pytest.approx(0.0, abs=1e-6)
