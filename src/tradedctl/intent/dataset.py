"""Seeded intent data sets: episodes of simulated users in table layouts,
and their feature sequences with per-frame labels.

The paper's training set: ~350 trajectories of two users in four layouts.
Its test set: 18 episodes of one layout held out from training. Here the
test set is held out three ways: other persons (user seeds), another layout,
other episode seeds.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from tradedctl.intent.features import features
from tradedctl.intent.hand import LeapMapping, stack_frames
from tradedctl.intent.layout import (DIRECTIONS, TEST_LAYOUT_SEED, TRAIN_LAYOUT_SEEDS, VALIDATION_LAYOUT_SEED,
                                     random_layout)
from tradedctl.intent.users import Episode, SimulatedUser

TRAIN_USER_SEEDS = (101, 102)
TEST_USER_SEEDS = (201, 202, 203)
VALIDATION_USER_SEEDS = (301, 302, 303)


@dataclass
class Sequence:
    """The present frames of one episode as features, with labels and markers."""
    X: np.ndarray          # (n, 8) features of the present frames
    index: np.ndarray      # (n,) frame index of each row in the episode
    n_frames: int          # frames in the episode (present or not)
    onset: int             # frame index of movement onset
    obj: int
    direction: int


def episodes(user_seeds, layout_seeds, per_user_layout: int, kind: str = "normal",
             seed: int = 0, mapping: LeapMapping | None = None, progress: bool = True):
    """Balanced episodes: each user in each layout reaches every (object, direction)
    pair in turn (from a seeded starting pair), ``per_user_layout`` times in all."""
    out = []
    combos = [(o, d) for o in range(3) for d in DIRECTIONS]
    total = len(user_seeds) * len(layout_seeds) * per_user_layout
    bar = tqdm(total=total, desc=f"episodes ({kind})", disable=not progress, leave=False)
    for us in user_seeds:
        user = SimulatedUser(kind, us, mapping=mapping)
        for ls in layout_seeds:
            layout = random_layout(ls)
            rng = np.random.default_rng([seed, us, ls])
            order = rng.permutation(per_user_layout)
            shift = int(rng.integers(len(combos)))   # so that a short cycle is not always object 0
            for j in range(per_user_layout):
                o, d = combos[(int(order[j]) + shift) % len(combos)]
                out.append(user.episode(layout, layout.names[o], d, seed=seed * 100000 + ls * 1000 + j))
                bar.update(1)
    bar.close()
    return out


def to_sequence(ep: Episode, mapping: LeapMapping) -> Sequence:
    arr = stack_frames(ep.frames)
    keep = arr.present
    idx = np.nonzero(keep)[0]
    sub = type(arr)(**{k: getattr(arr, k)[keep] for k in arr.__dataclass_fields__})
    X = features(sub, ep.layout.positions, mapping)
    return Sequence(X, idx, len(ep.frames), ep.onset, ep.target_index, ep.direction_index)


def train_seeds(n_users: int, n_layouts: int):
    """User and layout seeds of a training set: the paper's two users and four layouts
    first, then more (never the held-out ones)."""
    users = TRAIN_USER_SEEDS + tuple(range(103, 103 + max(n_users - 2, 0)))
    layouts = TRAIN_LAYOUT_SEEDS + tuple(range(100, 100 + max(n_layouts - 4, 0)))
    assert not set(users) & set(TEST_USER_SEEDS + VALIDATION_USER_SEEDS)
    assert TEST_LAYOUT_SEED not in layouts and VALIDATION_LAYOUT_SEED not in layouts
    return users[:n_users], layouts[:n_layouts]


def train_set(mapping=None, per_user_layout: int = 44, seed: int = 0, progress=True,
              n_users: int = 2, n_layouts: int = 4):
    """Training sequences; the defaults are the paper's size: 2 users x 4 layouts x 44
    = 352 episodes."""
    mapping = mapping or LeapMapping()
    users, layouts = train_seeds(n_users, n_layouts)
    eps = episodes(users, layouts, per_user_layout, seed=seed, mapping=mapping, progress=progress)
    return [to_sequence(e, mapping) for e in eps]


def test_episodes(kind: str = "normal", per_user: int = 18, seed: int = 1000, mapping=None,
                  user_seeds=TEST_USER_SEEDS, progress=True, split: str = "test"):
    """Held-out episodes: held-out users in the held-out layout (``split="validation"``:
    other held-out users in another held-out layout, to choose between models)."""
    if split == "validation":
        user_seeds, layout = VALIDATION_USER_SEEDS[:len(user_seeds)], VALIDATION_LAYOUT_SEED
    elif split == "test":
        layout = TEST_LAYOUT_SEED
    else:
        raise ValueError(f"unknown split {split!r}; known: test, validation")
    return episodes(user_seeds, (layout,), per_user, kind=kind, seed=seed, mapping=mapping, progress=progress)


# -- scenes of any number of objects, both user families (the per-object model) -----------

#: Seeds of the set model's splits: (first user seed, persons, first layout seed).
SPLITS = {"train": (1101, 16, 10000), "validation": (3101, 6, 50000), "test": (2101, 6, 70000),
          "validation_extra": (3225, 72, 80000)}
#: ``validation_extra`` (session 10): more validation persons, to report the family a model was not
#: trained on beside a choice (never to choose; ``experiments.intent_validation --extra``). The user
#: seeds are session 9's scratch set's (3225-3296); its layout seeds were not kept, these are new
#: (80000 + 1000 i + j, apart from every other split's).


@dataclass
class SetSequence:
    """The present frames of one episode as set-model features, with labels."""
    hand: np.ndarray       # (n, N_HAND)
    objects: np.ndarray    # (n, N, N_OBJECT)
    travel: np.ndarray     # (n,) m, palm distance from the episode's reference
    index: np.ndarray      # (n,) frame index of each row
    n_frames: int
    onset: int
    obj: int
    direction: int
    names: list
    family: str = "a"
    kind: str = "normal"


def scene_episodes(family: str, kind: str, split: str = "train", n_objects=(2, 3, 4, 5), per_layout: int = 4,
                   layouts_per_user: int = 12, seed: int = 0, mapping=None, progress=True, n_users=None):
    """Episodes of ``family``'s persons of ``split`` in layouts of ``n_objects``
    (an int, or a choice per layout). Each person gets ``layouts_per_user``
    layouts of their own and reaches ``per_layout`` times in each, for objects
    and directions drawn in a balanced cycle."""
    from tradedctl.intent.families import make_user
    u0, n_default, l0 = SPLITS[split]
    n_users = n_default if n_users is None else n_users
    out = []
    bar = tqdm(total=n_users * layouts_per_user * per_layout, desc=f"episodes ({family}/{kind}/{split})",
               disable=not progress, leave=False)
    for ui in range(n_users):
        user = make_user(family, kind, u0 + ui, mapping=mapping)
        for j in range(layouts_per_user):
            ls = l0 + 1000 * ui + j
            rng = np.random.default_rng([seed, ls, 7])
            n = int(n_objects) if np.isscalar(n_objects) else int(rng.choice(n_objects))
            layout = random_layout(ls, n=n)
            combos = [(o, d) for o in range(n) for d in DIRECTIONS]
            start = int(rng.integers(len(combos)))
            order = rng.permutation(len(combos))
            for k in range(per_layout):
                o, d = combos[int(order[(start + k) % len(combos)])]
                out.append(user.episode(layout, layout.names[o], d, seed=seed * 1000003 + ls * 101 + k))
                bar.update(1)
    bar.close()
    return out


def to_set_sequence(ep: Episode, mapping: LeapMapping, family: str = "a", rng=None, augment_cfg=None) -> SetSequence:
    """Set-model features of an episode's present frames; with ``rng`` (a numpy
    Generator), of one perturbed copy (:func:`tradedctl.intent.augment.augment`;
    its rows are its own frames, all present)."""
    from tradedctl.intent.hand import FRAME_RATE
    from tradedctl.intent.setmodel import _base_arrays, running_reference, travel_of, window_features
    arr = stack_frames(ep.frames)
    keep = arr.present
    sub = type(arr)(**{k: getattr(arr, k)[keep] for k in arr.__dataclass_fields__})
    pb, nb, db, gb = _base_arrays(sub, mapping)
    idx, n_frames, onset = np.nonzero(keep)[0], len(ep.frames), ep.onset
    if rng is not None:
        from tradedctl.intent.augment import augment
        reach = float(ep.meta.get("reach", 0.6 * (n_frames - onset) / FRAME_RATE))
        o_row = int(np.searchsorted(idx, onset))
        e_row = int(np.searchsorted(idx, onset + reach * FRAME_RATE))
        pb, nb, db, gb, onset = augment(pb, nb, db, gb, o_row, e_row, rng, augment_cfg)
        idx, n_frames = np.arange(len(pb)), len(pb)
    ref = running_reference(pb, nb, db, gb)
    h, o = window_features(pb, nb, db, gb, ep.layout.positions, ref)
    return SetSequence(h, o, travel_of(pb, ref), idx, n_frames, onset, ep.target_index,
                       ep.direction_index, list(ep.layout.names), ep.meta.get("family", family), ep.user)


def timing(episodes) -> dict:
    """Mean (s) rest, reach, hold and demonstration of episodes (the paper: ~4.8 s)."""
    m = {k: float(np.mean([e.meta[k] for e in episodes])) for k in ("rest", "reach", "hold")}
    m["demonstration"] = float(np.mean([e.duration for e in episodes]))
    return m
