import numpy as np
import pytest

from tradedctl import geometry as G


def test_pose_roundtrip_and_inverse():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p = rng.normal(size=3)
        T = G.pose_from_pq(p, q)
        p2, q2 = G.pq_from_pose(T)
        assert np.allclose(p, p2)
        assert np.allclose(np.abs(q @ q2), 1.0)
        assert np.allclose(G.invert(T) @ T, np.eye(4))


def test_quaternion_order_is_xyzw():
    T = G.pose_from_pq([0, 0, 0], [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])  # 90 deg about z
    assert np.allclose(T[:3, :3] @ [1, 0, 0], [0, 1, 0])


def test_transform_points_and_angles():
    T = G.make_pose(G.rot_z(np.pi / 2), [1, 0, 0])
    assert np.allclose(G.transform_points(T, [[1, 0, 0]]), [[1, 1, 0]])
    assert G.rotation_angle(np.eye(3), G.rot_x(0.3)) == pytest.approx(0.3)
    assert G.quat_is_unit([0, 0, 0, 1]) and not G.quat_is_unit([0, 0, 0, 2])
    assert not G.quat_is_unit([np.nan, 0, 0, 1])


def test_look_at_optical_frame():
    T = G.look_at([0, 0, 1], [1, 0, 1])        # looking along +x, world z up
    assert np.allclose(T[:3, 2], [1, 0, 0])    # optical z forward
    assert np.allclose(T[:3, 1], [0, 0, -1])   # image y down
    assert np.allclose(T[:3, 0], [0, -1, 0])   # image x right


def test_closed_form_quaternions_match_scipy():
    """matrix_from_quat / quat_from_matrix are closed forms for speed; scipy is the reference,
    half turns and slightly non-orthonormal matrices included."""
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(3)
    qs = list(rng.normal(size=(300, 4)))
    qs += [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0.5, 0.5, 0.5, 0.5], [1, 1, 0, 1e-9]]
    for q in qs:
        q = np.asarray(q, float) * rng.uniform(0.5, 2.0)          # not unit: normalised first
        assert np.allclose(G.matrix_from_quat(q), Rotation.from_quat(q / np.linalg.norm(q)).as_matrix(), atol=1e-12)
        R = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
        ref = Rotation.from_matrix(R).as_quat()
        ref = ref if ref[3] >= 0 else -ref
        got = G.quat_from_matrix(R)
        assert got[3] >= 0 and (np.allclose(got, ref, atol=1e-9) or abs(got[3]) < 1e-9 and np.allclose(np.abs(got @ ref), 1))
        Rn = R + rng.normal(scale=1e-4, size=(3, 3))              # a little off orthonormal
        ref = Rotation.from_matrix(Rn).as_quat()
        ref = ref if ref[3] >= 0 else -ref
        assert np.allclose(np.abs(G.quat_from_matrix(Rn) @ ref), 1.0, atol=1e-7)
