"""Goal rules. The paper's goal rule (``paper``): a goal (object, direction) is identified when the
same pair has been predicted for ``t`` consecutive frames (t = 80), the
predictions of the first ``k`` frames of the episode being ignored (k = 300).

``consecutive`` counts only frames after the first ``k``, so
``goal_identified`` can first be true at frame ``k + t - 1`` (0-based) of an
episode — 380 frames, 2.1 s at 180 Hz.
"""
from __future__ import annotations


class _StableRun:
    """What both rules count: the same arg-max pair for ``t`` consecutive counted
    frames, after at least ``k`` frames of the episode (each rule says what ``t``
    and ``k`` are and which frames count)."""

    def _reset_run(self):
        self.frames = 0          # frames of the episode seen so far
        self.pair = None         # the arg-max pair being counted
        self.consecutive = 0

    def restart_run(self):
        """The objects changed: the run of equal pairs starts again (the episode's
        frames, and the calibrated rule's minimum evidence, stand)."""
        self._break()

    def _break(self) -> bool:
        """A frame that does not count: the run starts again."""
        self.pair, self.consecutive = None, 0
        return False

    def _count(self, pair) -> bool:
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


class GoalRule(_StableRun):
    def __init__(self, consecutive_frames: int = 80, ignored_frames: int = 300):
        if consecutive_frames < 1 or ignored_frames < 0:
            raise ValueError("consecutive_frames must be >= 1 and ignored_frames >= 0")
        self.t, self.k = int(consecutive_frames), int(ignored_frames)
        self.reset()

    def reset(self):
        self._reset_run()

    name = "paper"

    def update(self, pair, p_object=None, p_direction=None, travel=None, direction_ok=None) -> bool:
        """Feed one frame's arg-max pair (the probabilities and the travel are not
        read, nor whether the hand shows the direction: the paper's rule counts arg-maxes only);
        True while the goal is identified."""
        self.frames += 1
        if self.frames <= self.k:
            return self._break()
        return self._count(pair)

    def first(self, pairs, p_object=None, p_direction=None, travel=None, direction_ok=None):
        """Index of the frame at which a new episode of per-frame arg-max ``pairs``
        has its goal identified, or None; the rule is reset first."""
        self.reset()
        for i, pair in enumerate(pairs):
            if self.update(pair):
                return i
        return None

    def to_dict(self) -> dict:
        return {"consecutive_frames": self.t, "ignored_frames": self.k}


GOAL_RULES = ("calibrated", "paper")


class CalibratedGoalRule(_StableRun):
    """The default goal rule: it waits for the evidence.

    Fed calibrated probabilities (the model's logits divided by temperatures
    fitted on a validation split, :func:`tradedctl.intent.calibration.fit_temperature`),
    a goal (object, direction) is identified once, for ``stable_frames``
    consecutive frames, the arg-max pair is the same AND its object probability
    is >= ``p_object`` AND its direction probability is >= ``p_direction``,
    and never before the *minimum evidence*: ``min_frames`` frames of the
    episode and a palm that has moved ``min_travel`` m (base frame) from
    where it rested. A direction whose probability stays low (the palm has
    not turned, the approach does not show it yet) holds the decision back.

    With ``direction_gate`` the hand must also show the predicted goal
    (``direction_ok``, :func:`tradedctl.intent.setmodel.goal_evidence`: the
    palm turned sideways for ``right``; the palm not sideways and the hand
    closing or over the object for ``top``, with the palm above the object's top
    or the reach over; and a third of the way to the object covered): a model can
    be confident about a goal from the early path alone (a generator's own
    geometry), which does not carry over to other people.

    ``update(pair, p_object, p_direction, travel, direction_ok)``; ``travel``
    and ``direction_ok`` None count as enough (for callers that do not know
    the hand, e.g. the supervisor on ``/intent`` messages).
    """
    name = "calibrated"

    def __init__(self, stable_frames: int = 36, p_object: float = 0.9, p_direction: float = 0.9,
                 min_frames: int = 90, min_travel: float = 0.05, direction_gate: bool = True):
        if stable_frames < 1 or min_frames < 0 or not (0 <= p_object <= 1 and 0 <= p_direction <= 1):
            raise ValueError("stable_frames >= 1, min_frames >= 0, probabilities in [0, 1]")
        self.stable, self.p_object, self.p_direction = int(stable_frames), float(p_object), float(p_direction)
        self.min_frames, self.min_travel = int(min_frames), float(min_travel)
        self.direction_gate = bool(direction_gate)
        self.reset()

    @property
    def t(self):        # the paper rule's names, for callers that print them
        return self.stable

    @property
    def k(self):
        return self.min_frames

    def reset(self):
        self._reset_run()
        self.evidence = False     # the minimum evidence has been seen (it stays seen)

    def update(self, pair, p_object: float = 1.0, p_direction: float = 1.0, travel=None,
               direction_ok=None) -> bool:
        self.frames += 1
        if not self.evidence:
            self.evidence = self.frames > self.min_frames and (travel is None or travel >= self.min_travel)
        shown = direction_ok is None or bool(direction_ok) or not self.direction_gate
        if not self.evidence or not shown or p_object < self.p_object or p_direction < self.p_direction:
            return self._break()
        return self._count(pair)

    def first(self, pairs, p_object, p_direction, travel=None, direction_ok=None):
        """Index of the first frame with the goal identified (rule reset first), or None."""
        self.reset()
        travel = [None] * len(pairs) if travel is None else travel
        direction_ok = [None] * len(pairs) if direction_ok is None else direction_ok
        for i, (pair, po, pd, tr, ok) in enumerate(zip(pairs, p_object, p_direction, travel, direction_ok)):
            if self.update(pair, po, pd, tr, ok):
                return i
        return None

    def to_dict(self) -> dict:
        return {"stable_frames": self.stable, "p_object": self.p_object, "p_direction": self.p_direction,
                "min_frames": self.min_frames, "min_travel": self.min_travel, "direction_gate": self.direction_gate}


def make_rule(name: str = "calibrated", consecutive_frames: int = 80, ignored_frames: int = 300, **calibrated):
    """``paper``: :class:`GoalRule` (t, k); ``calibrated``: :class:`CalibratedGoalRule`
    (its keyword arguments; the model's chosen values when the caller passes them)."""
    if name == "paper":
        return GoalRule(consecutive_frames, ignored_frames)
    if name == "calibrated":
        return CalibratedGoalRule(**calibrated)
    raise ValueError(f"unknown goal rule {name!r}; known: {GOAL_RULES}")
