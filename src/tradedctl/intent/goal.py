"""The paper's goal rule: a goal (object, direction) is identified when the
same pair has been predicted for ``t`` consecutive frames (t = 80), the
predictions of the first ``k`` frames of the episode being ignored (k = 300).

``consecutive`` counts only frames after the first ``k``, so
``goal_identified`` can first be true at frame ``k + t - 1`` (0-based) of an
episode — 380 frames, 2.1 s at 180 Hz.
"""
from __future__ import annotations


class GoalRule:
    def __init__(self, consecutive_frames: int = 80, ignored_frames: int = 300):
        if consecutive_frames < 1 or ignored_frames < 0:
            raise ValueError("consecutive_frames must be >= 1 and ignored_frames >= 0")
        self.t, self.k = int(consecutive_frames), int(ignored_frames)
        self.reset()

    def reset(self):
        self.frames = 0          # frames of the episode seen so far
        self.pair = None         # the arg-max pair being counted
        self.consecutive = 0

    def update(self, pair) -> bool:
        """Feed one frame's arg-max pair; True while the goal is identified."""
        self.frames += 1
        if self.frames <= self.k:
            self.pair, self.consecutive = None, 0
            return False
        if pair == self.pair:
            self.consecutive += 1
        else:
            self.pair, self.consecutive = pair, 1
        return self.identified

    @property
    def identified(self) -> bool:
        return self.pair is not None and self.consecutive >= self.t

    @property
    def earliest_frames(self) -> int:
        """Frames of an episode before the goal can first be identified (k + t)."""
        return self.k + self.t

    def first(self, pairs):
        """Index of the frame at which a new episode of per-frame arg-max ``pairs``
        has its goal identified, or None; the rule is reset first."""
        self.reset()
        for i, pair in enumerate(pairs):
            if self.update(pair):
                return i
        return None
