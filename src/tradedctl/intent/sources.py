"""Hand-frame providers: where demonstrations come from, beside the depth-frame
provider of the trackers (``perception.tracking.SimFrames``), so that the
``hand_replay`` node and the in-process experiments play the very same frames.

A :class:`Demonstration` is one reach: the start key a person would press
(``start <object> <direction>`` for a simulated user, who knows its goal;
``start`` for a recording) and its hand frames, ``frame.t`` in seconds from
the demonstration's start.

* :class:`UserSource`: a simulated user (``intent.families``) reaching for
  listed targets (cycled) or random ones, in a fixed layout.
* :class:`TeleopUserSource`: the simulated user of a traded-control episode:
  it looks at the table, takes the first object of its order still there
  (``control.episode.user_choices``: the same order and directions as the
  in-process episode) and reaches for it.
* A recorded bag is ``ros.hand_replay.bag_demonstration`` (it needs the ROS
  bag reader).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Optional, Sequence

import numpy as np

from tradedctl.intent.layout import DIRECTIONS, Layout


@dataclass(frozen=True)
class Demonstration:
    key: str                      # the start key press
    frames: Sequence              # HandFrame, t from the demonstration's start
    frame_id: str = "leap_hands"

    @property
    def target(self) -> Optional[tuple]:
        """(object, direction) of a simulated user's start key, None for a recording."""
        parts = self.key.split()
        return (parts[1], parts[2]) if len(parts) >= 3 else None


def retimed(frames, rate: float = 1.0):
    """``frames`` with ``t`` from the first frame, divided by ``rate`` (a replay speed)."""
    from dataclasses import replace
    if rate <= 0:
        raise ValueError(f"replay rate must be > 0, got {rate}")
    if not len(frames):
        return []
    t0 = frames[0].t
    return [replace(f, t=(f.t - t0) / rate) for f in frames]


class UserSource:
    """``episodes`` demonstrations (0 = forever) of ``user`` in ``layout``; ``targets``:
    ``[(object, direction), ...]`` cycled, or empty for random ones (seeded)."""

    def __init__(self, user, layout: Layout, targets: Sequence = (), episodes: int = 1, seed: int = 0):
        for o, d in targets:
            layout.index(o)
            if d not in DIRECTIONS:
                raise ValueError(f"unknown direction {d!r}; known: {DIRECTIONS}")
        self.user, self.layout, self.targets = user, layout, [tuple(t) for t in targets]
        self.episodes = int(episodes)
        self.rng = np.random.default_rng(int(seed))

    def __iter__(self) -> Iterator[Demonstration]:
        i = 0
        while self.episodes <= 0 or i < self.episodes:
            if self.targets:
                o, d = self.targets[i % len(self.targets)]
            else:
                o, d = self.layout.names[self.rng.integers(len(self.layout.names))], DIRECTIONS[self.rng.integers(2)]
            yield Demonstration(f"start {o} {d}", self.user.episode(self.layout, o, d).frames)
            i += 1


class TeleopUserSource:
    """The person of a traded-control episode (``kind``, ``seed``: the in-process
    episode's ``episode_user`` and ``user_choices``) in front of ``layout``."""

    def __init__(self, kind: str, seed: int, layout: Layout, n_picks: int = 3, family: str = "a"):
        from tradedctl.control.episode import episode_user, user_choices
        self.layout = layout
        self.user = episode_user(kind, seed, family=family)
        self.order, self.directions = user_choices(sorted(layout.names), seed, n_picks)

    def next(self, k: int, on_table) -> Optional[Demonstration]:
        """Demonstration ``k`` (0-based), reaching for the first object of the order in
        ``on_table`` (what the person sees); None when nothing is left. ``on_table``: the
        names, or ``{name: base position}``, where they are now: the person then reaches
        for where the target is, not where it stood at the start (a failed grasp can push
        an object away; until session 5 the repeated reach went to the old place, and the
        goal was whatever object stood nearest to it)."""
        remaining = [n for n in self.order if n in set(on_table)]
        if not remaining:
            return None
        target, direction = remaining[0], str(self.directions[k % len(self.directions)])
        layout = self.layout
        if isinstance(on_table, dict):
            layout = Layout.from_dict({n: np.asarray(p, dtype=float).reshape(3) for n, p in on_table.items()})
        return Demonstration(f"start {target} {direction}", self.user.episode(layout, target, direction).frames)
