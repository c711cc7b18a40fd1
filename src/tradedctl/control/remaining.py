"""The goal among the objects still on the table.

The intent model always sees the three objects of the layout (it was trained
on three). Once one of them has been picked, the supervisor knows it is gone:
its probability is set to zero, the arg-max is taken over the rest and the
paper's goal rule (``intent.goal.GoalRule``: t consecutive, first k ignored)
runs on that arg-max. Used by the ``traded_control`` node (on ``/intent``
messages) and by the in-process experiment alike.
"""
from __future__ import annotations

import numpy as np

from tradedctl.intent.goal import GoalRule


class RemainingGoal:
    def __init__(self, consecutive_frames: int = 80, ignored_frames: int = 300):
        self.rule = GoalRule(consecutive_frames, ignored_frames)
        self.picked = set()

    def reset(self):
        """A new demonstration (the start key press)."""
        self.rule.reset()

    def update(self, object_names, object_probabilities, directions, direction_probabilities):
        """One intent estimate -> (object, direction, goal_identified).

        ValueError for mismatched lists or when no listed object remains."""
        names = list(object_names)
        po = np.asarray(object_probabilities, dtype=float).copy()
        pd = np.asarray(direction_probabilities, dtype=float)
        if len(names) != len(po) or len(directions) != len(pd) or not len(pd):
            raise ValueError("intent lists of names and probabilities differ in length")
        keep = np.array([n not in self.picked for n in names])
        if not keep.any():
            raise ValueError(f"every object of the intent ({names}) was already picked")
        po[~keep] = -1.0
        oi, di = int(np.argmax(po)), int(np.argmax(pd))
        ok = self.rule.update((names[oi], directions[di]))
        return names[oi], directions[di], ok
