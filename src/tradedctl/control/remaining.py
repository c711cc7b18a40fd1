"""The goal among the objects still on the table.

The 3-object intent models always see the three objects of the layout (they
were trained on three); the ``set`` model sees what the tracker reports now,
which may still list a picked object for a moment. Once an object has been
picked, the supervisor knows it is gone: its probability is set to zero, the
rest are renormalised, the arg-max is taken over them and the goal rule runs
on that: the paper's (``intent.goal.GoalRule``: t consecutive, first k
ignored; the default here) or any rule of ``intent.goal.make_rule`` passed as
``rule`` (the calibrated one reads the renormalised probabilities). Used by
the ``traded_control`` node (on ``/intent`` messages) and by the in-process
experiment alike.
"""
from __future__ import annotations

import numpy as np

from tradedctl.intent.goal import GoalRule


class RemainingGoal:
    def __init__(self, consecutive_frames: int = 80, ignored_frames: int = 300, rule=None):
        self.rule = rule if rule is not None else GoalRule(consecutive_frames, ignored_frames)
        self.picked = set()

    def reset(self):
        """A new demonstration (the start key press)."""
        self.rule.reset()

    def update(self, object_names, object_probabilities, directions, direction_probabilities, travel=None):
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
        po[~keep] = 0.0
        po = po / po.sum() if po.sum() > 0 else keep / keep.sum()
        po[~keep] = -1.0
        oi, di = int(np.argmax(po)), int(np.argmax(pd))
        ok = self.rule.update((names[oi], directions[di]), float(po[oi]), float(pd[di]), travel)
        return names[oi], directions[di], ok
