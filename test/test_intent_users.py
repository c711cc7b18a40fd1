"""Simulated users, layouts, the Leap mapping and the features (no ROS)."""
import numpy as np
import pytest

from tradedctl.intent.features import FEATURE_NAMES, N_FEATURES, features, order_objects
from tradedctl.intent.hand import R_BASE_LEAP, HandFrame, LeapMapping, rpy_from_vectors, stack_frames
from tradedctl.intent.layout import Layout, random_layout
from tradedctl.intent.users import SimulatedUser
from tradedctl.scene import workspace

LAYOUT = Layout.from_dict({"cube": [0.56, -0.08, -0.15], "cup": [0.64, -0.32, -0.15],
                           "bowl": [0.58, -0.58, -0.15]})


def test_mapping_is_a_rotation_and_round_trips():
    assert np.allclose(R_BASE_LEAP @ R_BASE_LEAP.T, np.eye(3)) and np.isclose(np.linalg.det(R_BASE_LEAP), 1)
    m = LeapMapping()
    p = np.array([[0.05, 0.15, -0.12], [0.0, 0.2, 0.0]])
    assert np.allclose(m.to_leap(m.to_base(p)), p)
    assert np.allclose(m.to_base(m.leap_origin), m.base_origin)
    # forward (away from the user, -z leap) is the robot's forward, user's right is robot's right
    d = m.to_base(m.leap_origin + [0.1, 0, -0.1]) - m.base_origin
    assert d[0] > 0 and d[1] < 0 and abs(d[2]) < 1e-12
    with pytest.raises(ValueError):
        LeapMapping(scale=0)


def test_layouts_are_in_the_region_ordered_and_seeded():
    for s in range(20):
        L = random_layout(s)
        assert len(set(L.names)) == 3
        assert np.all((L.positions[:, 0] >= workspace.PLACEMENT_X[0]) & (L.positions[:, 0] <= workspace.PLACEMENT_X[1]))
        assert np.all(np.diff(L.positions[:, 1]) < 0)          # left to right
        assert order_objects(L.as_dict()) == L.names
    assert np.allclose(random_layout(3).positions, random_layout(3).positions)
    with pytest.raises(ValueError):
        random_layout(0, names=["cup", "cube", "unicorn"])


def test_features_are_the_papers_eight():
    f = HandFrame(t=0.0, palm_center=np.array([0.03, 0.15, -0.1]), direction=np.array([0.2, -0.3, -0.93]),
                  normal=np.array([-0.1, -0.95, 0.3]), yaw=0.21)
    X = features(f, LAYOUT.positions, LeapMapping())
    assert X.shape == (17,) and len(FEATURE_NAMES) == 17 and N_FEATURES == 8
    pb = LeapMapping().to_base(f.palm_center)
    assert np.allclose(X[:3], np.linalg.norm(LAYOUT.positions - pb, axis=1), atol=1e-6)
    assert np.allclose(X[3:8], [0.03, 0.2, -0.1, -0.95, 0.21], atol=1e-6)
    # beyond the paper: the palm -> object vectors, whose norms are the first three
    assert np.allclose(X[8:].reshape(3, 3), LAYOUT.positions - pb, atol=1e-6)
    Xs = features([f, f], LAYOUT.positions, LeapMapping())
    assert Xs.shape == (2, 17) and np.allclose(Xs[0], X)
    with pytest.raises(ValueError):
        features(f, LAYOUT.positions[:2], LeapMapping())


def test_episode_is_seeded_180hz_with_rest_and_reach():
    u = SimulatedUser("normal", 5)
    e1 = u.episode(LAYOUT, "cup", "top", seed=1)
    e2 = SimulatedUser("normal", 5).episode(LAYOUT, "cup", "top", seed=1)
    a1, a2 = stack_frames(e1.frames), stack_frames(e2.frames)
    assert np.allclose(a1.palm, a2.palm)
    assert np.allclose(np.diff(a1.t), 1 / 180.0)
    assert 2.5 < e1.duration < 7.5          # paper-timed: ~4.8 s on average
    assert 0.05 < e1.rest_fraction < 0.5
    # the rest hardly moves, the reach covers the distance
    pal = a1.palm[a1.present]
    idx = np.nonzero(a1.present)[0]
    rest = pal[idx < e1.onset]
    assert np.ptp(rest, axis=0).max() < 0.02
    assert np.linalg.norm(pal[-1] - pal[0]) > 0.08
    # ends near the cup's top grab point (mapped to the Leap frame)
    goal = LeapMapping().to_leap(LAYOUT.grab_point("cup", "top"))
    assert np.linalg.norm(pal[-1] - goal) < 0.06
    assert a1.grab[-1] > 0.5 > a1.grab[0]


def test_speed_profile_is_bell_shaped():
    e = SimulatedUser("normal", 9).episode(LAYOUT, "bowl", "right", seed=2)
    s = e.meta
    a = stack_frames(e.frames)
    from scipy.ndimage import uniform_filter1d
    ok = a.present
    palm = np.column_stack([np.interp(a.t, a.t[ok], a.palm[ok, i]) for i in range(3)])
    v = np.linalg.norm(np.gradient(uniform_filter1d(palm, 25, axis=0), 1 / 180, axis=0), axis=1)
    n0 = e.onset
    n1 = n0 + int(s["reach"] * 180)
    seg = v[n0:n1]
    peak = np.argmax(seg) / len(seg)
    assert 0.2 < peak < 0.6                       # peak before the middle-ish, long slow end
    assert seg[-len(seg) // 10:].mean() < 0.35 * seg.max()
    assert v[:max(n0 - 10, 1)].max() < 0.3 * seg.max()


def test_palm_turns_down_for_top_and_sideways_for_right():
    u = SimulatedUser("normal", 11)
    for seed in range(4):
        top = u.episode(LAYOUT, "cube", "top", seed=seed).frames[-1]
        right = u.episode(LAYOUT, "cube", "right", seed=seed).frames[-1]
        assert top.normal[1] < -0.5 and abs(top.normal[0]) < 0.5
        assert right.normal[0] < -0.7                  # facing left, toward the object
        r, p, y = rpy_from_vectors(right.direction, right.normal)
        assert np.isclose(r, right.roll) and np.isclose(y, right.yaw)


def test_drop_outs_and_virtual_user_kinds():
    n_drop = sum(not f.is_present for s in range(10)
                 for f in SimulatedUser("normal", 3).episode(LAYOUT, "cup", "right", seed=s).frames)
    assert n_drop > 0
    base = stack_frames(SimulatedUser("normal", 4).episode(LAYOUT, "cup", "top", seed=8).frames)
    noisy = stack_frames(SimulatedUser("noisy", 4).episode(LAYOUT, "cup", "top", seed=8).frames)
    biased = stack_frames(SimulatedUser("biased", 4).episode(LAYOUT, "cup", "top", seed=8).frames)
    ok = base.present & noisy.present & biased.present
    dn = (noisy.palm - base.palm)[ok]
    db = (biased.palm - base.palm)[ok]
    assert 0.006 < dn.std(0).mean() < 0.015               # fresh noise every frame
    assert db.std(0).max() < 0.003 and np.abs(db.mean(0)).max() > 0.002   # one offset
    with pytest.raises(ValueError):
        SimulatedUser("sleepy", 0)
    with pytest.raises(ValueError):
        SimulatedUser("normal", 0).episode(LAYOUT, "cup", "left")
