"""Streaming intent prediction: hand frame in, intent out (what the ``intent``
node and the traded-control supervisor use in-process).

    p = IntentPredictor(model="gru")
    r = p.update(hand_frame, {"cup": (x, y, z), "cube": ..., "bowl": ...})
    if r is not None and r.goal_identified: ...

``update`` returns ``None`` for a frame it skips and says why in
``p.last_skip``: no hand (``is_present`` false), NaN fields, not exactly
three finite object positions. An episode restarts (model state and goal
rule reset) when time goes backwards, when no frame came for
``episode_gap`` seconds, when the set of objects changes, or on
:meth:`reset` (the start key press).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from tradedctl.intent import models
from tradedctl.intent.features import features, order_objects
from tradedctl.intent.goal import GoalRule
from tradedctl.intent.hand import HandFrame, LeapMapping
from tradedctl.intent.layout import DIRECTIONS


@dataclass
class IntentResult:
    t: float
    object_names: list
    object_probabilities: np.ndarray
    directions: tuple
    direction_probabilities: np.ndarray
    object_name: str
    direction: str
    consecutive: int
    goal_identified: bool
    frame: int               # frames of the episode so far (this one included)


def predict_sequence(model, X: np.ndarray):
    """Per-frame (object probs (n, 3), direction probs (n, 2)) for the features of one
    episode's present frames, as the streaming predictor gives them."""
    with torch.no_grad():
        x = torch.as_tensor(np.asarray(X, dtype=np.float32))
        if model.kind == "gru":
            lo, ld, _ = model(x[None])
            lo, ld = lo[0], ld[0]
        else:
            lo, ld = model(x)
        return torch.softmax(lo, -1).numpy(), torch.softmax(ld, -1).numpy()


class IntentPredictor:
    def __init__(self, model: str = "gru", consecutive_frames: int = 80, ignored_frames: int = 300,
                 mapping: LeapMapping | None = None, episode_gap: float = 0.5, model_dir=None):
        self.model, self.meta = models.load(model, model_dir)
        self.kind = model
        self.mapping = mapping or LeapMapping.from_dict(self.meta.get("mapping"))
        self.rule = GoalRule(consecutive_frames, ignored_frames)
        self.episode_gap = float(episode_gap)
        self.last_skip = ""
        self.reset()

    def reset(self):
        """Start a new episode (the start key press)."""
        self.rule.reset()
        self._h = None
        self._t = None
        self._names = None

    def update(self, frame: HandFrame, object_positions: dict):
        """One frame -> :class:`IntentResult`, or None (skipped; see ``last_skip``)."""
        if not frame.is_present:
            self.last_skip = "no hand in the frame (is_present false)"
            return None
        if not frame.is_valid():
            self.last_skip = "hand frame has NaN/inf fields"
            return None
        try:
            pos = {str(n): np.asarray(p, dtype=float).reshape(3) for n, p in object_positions.items()}
        except (ValueError, AttributeError, TypeError):
            self.last_skip = "object positions are not name -> (x, y, z)"
            return None
        if len(pos) != 3 or not all(np.all(np.isfinite(p)) for p in pos.values()):
            self.last_skip = f"need 3 finite object positions, got {sorted(pos)}"
            return None
        names = order_objects(pos)
        if self._t is not None and (frame.t < self._t or frame.t - self._t > self.episode_gap):
            self.reset()
        if self._names is not None and names != self._names:
            self.reset()
        self._t, self._names = frame.t, names
        x = features(frame, np.array([pos[n] for n in names]), self.mapping)
        with torch.no_grad():
            xt = torch.as_tensor(x[None])
            if self.kind == "gru":
                lo, ld, self._h = self.model(xt[None], self._h)
                lo, ld = lo[0], ld[0]
            else:
                lo, ld = self.model(xt)
            po = torch.softmax(lo, -1)[0].numpy()
            pd = torch.softmax(ld, -1)[0].numpy()
        oi, di = int(np.argmax(po)), int(np.argmax(pd))
        ok = self.rule.update((oi, di))
        self.last_skip = ""
        return IntentResult(frame.t, names, po, DIRECTIONS, pd, names[oi], DIRECTIONS[di],
                            self.rule.consecutive, ok, self.rule.frames)
