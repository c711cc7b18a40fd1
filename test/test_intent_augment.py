"""Training-time augmentation of hand trajectories and the path-independent object features (no ROS)."""
import numpy as np

from tradedctl.intent import dataset
from tradedctl.intent.augment import AugmentConfig, augment, source_times
from tradedctl.intent.hand import FRAME_RATE, LeapMapping
from tradedctl.intent.layout import random_layout
from tradedctl.intent.setmodel import N_OBJECT, OVER, SIDE, _base_arrays, direction_evidence, goal_evidence
from tradedctl.intent.hand import stack_frames
from tradedctl.intent.users import SimulatedUser
from tradedctl.intent.users_b import SimulatedUserB

M = LeapMapping()


def _episode(direction="right", family="a"):
    layout = random_layout(4, n=3)
    user = SimulatedUser("normal", 1201) if family == "a" else SimulatedUserB("normal", 1201)
    return user.episode(layout, layout.names[1], direction, seed=3)


def test_augmentation_is_seeded_and_keeps_the_goal():
    ep = _episode("right")
    a = dataset.to_set_sequence(ep, M, rng=np.random.default_rng(5))
    b = dataset.to_set_sequence(ep, M, rng=np.random.default_rng(5))
    c = dataset.to_set_sequence(ep, M, rng=np.random.default_rng(6))
    assert np.array_equal(a.hand, b.hand) and np.array_equal(a.objects, b.objects)
    assert len(a.hand) != len(c.hand) or not np.allclose(a.hand, c.hand)
    assert a.objects.shape[1:] == (3, N_OBJECT) and np.isfinite(a.objects).all() and np.isfinite(a.hand).all()
    assert a.n_frames == len(a.hand) and 0 < a.onset < a.n_frames and (a.obj, a.direction) == (1, 1)
    # the perturbed hand still ends where the original did (within the end offset) and turned its palm
    s0 = dataset.to_set_sequence(ep, M)
    assert np.linalg.norm(a.objects[-1, a.obj, :3] - s0.objects[-1, s0.obj, :3]) / 10.0 < 0.05
    assert direction_evidence(a.hand[-1:], 1)[0]


def test_time_warp_is_monotone_and_can_hesitate():
    rng = np.random.default_rng(0)
    cfg = AugmentConfig(p_hesitate=1.0, hesitate_s=(0.3, 0.3))
    s = source_times(900, 150, 700, rng, cfg)
    assert np.all(np.diff(s) >= 0) and s[0] == 0 and s[-1] <= 899
    stops = np.diff(s) == 0
    run = max(len(r) for r in "".join("1" if x else "0" for x in stops).split("0"))
    assert run >= int(0.3 * FRAME_RATE) - 1        # the inserted stop


def test_tempo_plays_the_reach_faster_and_leaves_the_default_stream_alone():
    """AugmentConfig.tempo (session 8): a factor 2 covers the reach in about half the output
    frames; the default (1, 1) draws nothing more, so its copies are the ones cached before."""
    base = source_times(900, 150, 700, np.random.default_rng(4), AugmentConfig(p_hesitate=0.0))
    fast = source_times(900, 150, 700, np.random.default_rng(4), AugmentConfig(p_hesitate=0.0, tempo=(2.0, 2.0)))
    n_base, n_fast = ((base >= 150) & (base < 700)).sum(), ((fast >= 150) & (fast < 700)).sum()
    assert abs(n_fast / n_base - 0.5) < 0.02
    assert np.array_equal(source_times(900, 150, 700, np.random.default_rng(4), AugmentConfig(p_hesitate=0.0)), base)
    assert np.array_equal(source_times(900, 150, 700, np.random.default_rng(4),
                                       AugmentConfig(p_hesitate=0.0, tempo=(1.0, 1.0))), base)


def test_palm_turn_retiming_moves_the_turn():
    ep = _episode("right")
    arr = stack_frames(ep.frames)
    pb, nb, db, gb = _base_arrays(arr, M)
    onset, end = ep.onset, ep.onset + int(ep.meta["reach"] * FRAME_RATE)
    cfg = AugmentConfig(speed_sd=0.0, phase_speed=(1.0, 1.0), p_hesitate=0.0, gamma_sd=0.0, bump=0.0, end_sd=0.0,
                        noise_palm=0.0, noise_vec=0.0, noise_grab=0.0, p_grab_scale=0.0)

    def turned_at(gamma):
        c = AugmentConfig(**{**cfg.__dict__, "gamma_range": (gamma, gamma)})
        p, n, d, g, o = augment(pb, nb, db, gb, onset, end, np.random.default_rng(0), c)
        roll = np.abs(np.arctan2(-n[:, 1], -n[:, 2]))
        return int(np.argmax(roll >= SIDE))
    assert turned_at(0.5) < turned_at(1.0) < turned_at(2.0)
    p, n, d, g, o = augment(pb, nb, db, gb, onset, end, np.random.default_rng(0),
                            AugmentConfig(**{**cfg.__dict__, "gamma_range": (1.0, 1.0)}))
    assert np.allclose(p, pb) and o == onset          # no perturbation: the same arrays


def test_top_shown_without_a_grab_when_over_the_object():
    ep = _episode("top", "b")
    s = dataset.to_set_sequence(ep, M)
    hand = s.hand.copy()
    hand[:, 25] = 0.0                                  # a hand that never closes
    ok = goal_evidence(hand, s.objects, s.obj, 0)
    over = np.linalg.norm(s.objects[:, s.obj, :2], axis=-1) <= 10 * OVER
    assert over[-1] and ok[-1] and not ok[:s.onset].any()
    # closing share: the hand's last 1/2 s moved towards the target at the end of the transport
    mid = s.onset + int(0.3 * (len(s.hand) - s.onset))
    assert s.objects[mid, s.obj, 15] > 0.5


def test_a_tall_object_near_the_rest_shows_the_approach_horizontally():
    """A top grasp of the jug 12 cm from where the palm rested: the palm stops ~0.2 m
    above the jug's origin and never covers a third of the 3-D way, but it does
    horizontally (setmodel.APPROACH), so the reach shows its goal at the end, not before."""
    from tradedctl.intent.layout import Layout
    from tradedctl.intent.setmodel import APPROACH
    user = SimulatedUserB("normal", 1201)
    first = user.episode(random_layout(4, n=3), random_layout(4, n=3).names[1], "top", seed=3)
    rest = _base_arrays(stack_frames(first.frames), M)[0][:18].mean(0)
    jug = np.array([rest[0] + 0.12, rest[1], -0.15])
    layout = Layout.from_dict({"jug": jug, "cube": jug + [0.25, -0.2, 0], "cup": jug + [0.3, 0.2, 0]})
    s = dataset.to_set_sequence(user.episode(layout, "jug", "top", seed=3), M)
    j = layout.names.index("jug")
    o = s.objects[:, j]
    assert not (o[:, 3] <= (1 - APPROACH) * o[:, 7]).any()        # never a third of the 3-D way
    ok = goal_evidence(s.hand, s.objects, j, 0)
    assert ok[-1] and not ok[:int(np.searchsorted(s.index, s.onset))].any()


def test_a_hand_closing_before_its_late_palm_turn_does_not_show_top():
    """Session 5: a right reach whose hand closes in the homing stroke while the palm is still
    down (a late palm turn) looked like a top grab (closing, near the object) and was committed
    as ``top``. With the objects' heights the palm must be above the object's top by 1.5 cm
    while it moves (a right grab point is at 0.55 of the height), or the reach must be over
    (palm stopped, grab settled). A real top reach still shows ``top`` at its end."""
    from tradedctl.intent.setmodel import (COL_DISP_LAG, COL_GRAB, COL_NORMAL, MAG, SETTLE_GRAB, STILL,
                                           TOP_HEIGHT, lagged_grab, object_heights)
    ep = _episode("right", "b")
    s = dataset.to_set_sequence(ep, M)
    hand = s.hand.copy()
    hand[:, COL_NORMAL] = (0.0, 0.0, -1.0)                 # the palm never turned
    o_row = int(np.searchsorted(s.index, s.onset))
    late = np.arange(len(hand)) >= (o_row + len(hand)) // 2
    hand[:, COL_GRAB] = np.where(late, 0.8, 0.0)            # closes halfway through the reach
    heights = object_heights(s.names)
    old = goal_evidence(hand, s.objects, s.obj, 0)
    new = goal_evidence(hand, s.objects, s.obj, 0, heights=heights)
    above = -s.objects[:, s.obj, 2] / MAG
    moving = np.linalg.norm(hand[:, COL_DISP_LAG], axis=-1) >= MAG * STILL
    assert (above[late] < TOP_HEIGHT[0] * heights[s.obj] + TOP_HEIGHT[1]).all()   # beside the object by then
    assert (old & moving & late).any()                      # without the heights: top while the palm moves
    assert not (new & moving & late).any()                  # with them: never while it moves
    settled = np.abs(hand[:, COL_GRAB] - lagged_grab(hand)) < SETTLE_GRAB
    assert np.array_equal(new[late], (old & ~moving & settled)[late])   # only a finished reach shows it
    # a top reach of the same person shows top at its end with the heights (and not before onset)
    t = dataset.to_set_sequence(_episode("top", "b"), M)
    ok = goal_evidence(t.hand, t.objects, t.obj, 0, heights=object_heights(t.names))
    assert ok[-1] and not ok[:int(np.searchsorted(t.index, t.onset))].any()
    # unknown names: no height test
    assert np.array_equal(goal_evidence(hand, s.objects, s.obj, 0, heights=np.full(3, np.nan)), old)


def _roll_normal(deg):
    """The smoothed palm normal (base frame) of a palm rolled ``deg`` from palm-down (setmodel.palm_roll)."""
    r = np.radians(deg)
    return (0.0, -np.sin(r), -np.cos(r))


def test_a_finished_right_grasp_with_a_small_palm_roll_shows_right():
    """Session 6: a right grasp that ends with the palm rolled only 35-45 deg (under SIDE) was
    never shown. Once the reach is over (palm stopped, grab closed and settled) and the palm is
    not where a top grab is (below the object's top + 1.5 cm), ``right`` shows from
    RIGHT_FINISHED; never while the palm moves, nor with the palm high, nor for a name the
    catalogue does not know, nor below RIGHT_FINISHED."""
    from tradedctl.intent.setmodel import (COL_DISP_LAG, COL_GRAB, COL_NORMAL, MAG, RIGHT_FINISHED, STILL,
                                           object_heights, palm_roll)
    s = dataset.to_set_sequence(_episode("right", "b"), M)
    hand = s.hand.copy()
    hand[:, COL_NORMAL] = _roll_normal(40.0)
    assert np.degrees(SIDE) > 40.0 > np.degrees(RIGHT_FINISHED)
    assert np.allclose(np.degrees(palm_roll(hand)), 40.0)
    heights = object_heights(s.names)
    old = goal_evidence(hand, s.objects, s.obj, 1)                       # no heights: no relaxation
    new = goal_evidence(hand, s.objects, s.obj, 1, heights=heights)
    moving = np.linalg.norm(hand[:, COL_DISP_LAG], axis=-1) >= MAG * STILL
    assert not old.any()
    assert new[-1] and not (new & moving).any() and not new[:int(np.searchsorted(s.index, s.onset))].any()
    assert (hand[new, COL_GRAB] >= 0.35).all()
    open_hand = hand.copy()
    open_hand[:, COL_GRAB] = 0.0                                         # not closed: no relaxation
    assert not goal_evidence(open_hand, s.objects, s.obj, 1, heights=heights).any()
    low_roll = hand.copy()
    low_roll[:, COL_NORMAL] = _roll_normal(30.0)
    assert not goal_evidence(low_roll, s.objects, s.obj, 1, heights=heights).any()
    assert not goal_evidence(hand, s.objects, s.obj, 1, heights=np.full(3, np.nan)).any()
    high = s.objects.copy()
    high[:, s.obj, 2] = -10 * (heights[s.obj] + 0.03)                   # the palm 3 cm above the top
    assert not goal_evidence(hand, high, s.obj, 1, heights=heights).any()
    # a plain right grasp (the palm turned past SIDE): the heights take no right evidence away
    plain = dataset.to_set_sequence(_episode("right", "b"), M)
    before = goal_evidence(plain.hand, plain.objects, plain.obj, 1)
    after = goal_evidence(plain.hand, plain.objects, plain.obj, 1, heights=object_heights(plain.names))
    assert before[-1] and not (before & ~after).any()
