"""The second family of simulated users (users_b), layouts of any size, paper timing (no ROS)."""
import numpy as np
import pytest

from tradedctl.intent import dataset
from tradedctl.intent.families import make_user
from tradedctl.intent.hand import LeapMapping, stack_frames
from tradedctl.intent.layout import Layout, random_layout
from tradedctl.intent.users_b import SimulatedUserB

LAYOUT = Layout.from_dict({"cube": [0.56, -0.08, -0.15], "cup": [0.64, -0.32, -0.15],
                           "bowl": [0.58, -0.58, -0.15]})


def test_family_b_is_seeded_and_ends_at_the_grab_point():
    e1 = SimulatedUserB("normal", 5).episode(LAYOUT, "cup", "right", seed=1)
    e2 = SimulatedUserB("normal", 5).episode(LAYOUT, "cup", "right", seed=1)
    a1, a2 = stack_frames(e1.frames), stack_frames(e2.frames)
    assert np.allclose(a1.palm, a2.palm) and np.allclose(np.diff(a1.t), 1 / 180.0)
    pal = a1.palm[a1.present]
    goal = LeapMapping().to_leap(LAYOUT.grab_point("cup", "right"))
    assert np.linalg.norm(pal[-1] - goal) < 0.06
    assert e1.frames[-1].normal[0] < -0.6                   # palm facing left for a right grab
    assert a1.grab[a1.present][-1] > 0.5
    with pytest.raises(ValueError):
        SimulatedUserB("sleepy", 0)
    with pytest.raises(ValueError):
        make_user("z", "normal", 0)


def test_family_b_turns_the_palm_late_and_moves_in_sub_movements():
    from scipy.ndimage import uniform_filter1d
    late, peaks = [], []
    for s in range(6):
        e = SimulatedUserB("normal", 40 + s).episode(LAYOUT, "bowl", "right", seed=s)
        a = stack_frames(e.frames)
        ok = a.present
        nx = np.interp(a.t, a.t[ok], a.normal[ok, 0])
        n_reach = int(e.meta["reach"] * 180)
        # at 30 % of the reach the palm still faces (mostly) down: the turn comes late
        late.append(nx[e.onset + int(0.3 * n_reach)] > -0.4)
        palm = np.column_stack([np.interp(a.t, a.t[ok], a.palm[ok, i]) for i in range(3)])
        v = np.linalg.norm(np.gradient(uniform_filter1d(palm, 31, axis=0), 1 / 180, axis=0), axis=1)
        seg = v[e.onset:e.onset + n_reach]
        peaks.append(seg.argmax() / len(seg) < 0.5)          # the primary transport comes first
    assert np.mean(late) >= 5 / 6 and all(peaks)


def test_both_families_are_paper_timed():
    for fam in ("a", "b"):
        eps = dataset.scene_episodes(fam, "normal", "validation", 3, per_layout=2, layouts_per_user=3,
                                     progress=False)
        tm = dataset.timing(eps)
        assert 4.3 < tm["demonstration"] < 5.3, (fam, tm)       # the paper: ~4.8 s
        assert 0.6 < tm["rest"] < 1.4 and 2.5 < tm["reach"] < 3.6


def test_layouts_of_any_size():
    for n in (1, 2, 5, 7):
        L = random_layout(5, n=n)
        assert len(L.names) == n == len(set(L.names)) and np.all(np.diff(L.positions[:, 1]) <= 0)
    assert np.allclose(random_layout(11).positions, random_layout(11, n=3).positions)
    eps = dataset.scene_episodes("b", "noisy", "test", (2, 5), per_layout=2, layouts_per_user=2, n_users=1,
                                 progress=False)
    assert {len(e.layout.names) for e in eps} <= {2, 5} and all(e.user == "noisy" for e in eps)
    s = dataset.to_set_sequence(eps[0], LeapMapping())
    assert s.objects.shape[:2] == (len(s.hand), len(eps[0].layout.names)) and len(s.travel) == len(s.hand)


def test_held_out_condition_c_is_seeded_and_not_family_b():
    """Family c (the held-out condition): family B's motion model, persons from wider
    ranges and their own random streams; seeded; episodes end at the grab point."""
    from tradedctl.intent.families import make_user
    layout = random_layout(4)
    c1 = make_user("c", "normal", 2101).episode(layout, layout.names[1], "top", seed=3)
    c2 = make_user("c", "normal", 2101).episode(layout, layout.names[1], "top", seed=3)
    b = make_user("b", "normal", 2101).episode(layout, layout.names[1], "top", seed=3)
    assert c1.meta["family"] == "c" and b.meta["family"] == "b"
    assert np.array_equal(c1.frames[-1].palm_center, c2.frames[-1].palm_center)
    assert len(c1.frames) != len(b.frames) or not np.allclose(c1.frames[-1].palm_center, b.frames[-1].palm_center)
    goal = c1.meta["goal_leap"]
    assert np.linalg.norm(np.mean([f.palm_center for f in c1.frames[-20:] if f.is_present], 0) - goal) < 0.02


def test_held_out_condition_d_is_family_a_with_wider_persons():
    """Family d (session 10, the held-out condition for a model trained on family c): family
    A's motion model, persons from wider ranges than family A's and their own random streams;
    seeded; episodes end near the grab point."""
    from tradedctl.intent.users import Person
    layout = random_layout(4)
    d1 = make_user("d", "normal", 2101).episode(layout, layout.names[1], "top", seed=3)
    d2 = make_user("d", "normal", 2101).episode(layout, layout.names[1], "top", seed=3)
    a = make_user("a", "normal", 2101).episode(layout, layout.names[1], "top", seed=3)
    assert d1.meta["family"] == "d" and a.meta["family"] == "a"
    assert np.array_equal(d1.frames[-1].palm_center, d2.frames[-1].palm_center)
    assert not np.allclose(d1.frames[-1].palm_center, a.frames[-1].palm_center)
    goal = LeapMapping().to_leap(layout.grab_point(layout.names[1], "top"))
    assert np.linalg.norm(np.asarray(d1.frames[-1].palm_center) - goal) < 0.08
    rng = np.random.default_rng(0)
    narrow = [Person.draw(rng) for _ in range(300)]
    wide = [Person.draw_wide(rng) for _ in range(300)]
    for k in ("reach_duration", "beta_a", "curvature", "turn_start"):
        n, w = [getattr(p, k) for p in narrow], [getattr(p, k) for p in wide]
        assert min(w) < min(n) - 1e-3 or k == "turn_start", k     # turn_start starts at 0 in both
        assert max(w) > max(n) + 1e-3, k
    assert all(p.turn_end > p.turn_start + 0.19 for p in wide)
