"""Streaming intent prediction: hand frame in, intent out (what the ``intent``
node and the traded-control supervisor use in-process).

    p = IntentPredictor(model="set", goal_rule="calibrated")
    r = p.update(hand_frame, {"cup": (x, y, z), "cube": ..., "bowl": ...})   # any number (set)
    if r is not None and r.goal_identified: ...

``update`` returns ``None`` for a frame it skips and says why in
``p.last_skip``: no hand (``is_present`` false), NaN fields, non-finite
object positions, no objects (or not exactly three for the paper's 3-object
``mlp`` / ``gru``). An episode restarts (model state and goal rule reset)
when time goes backwards, when no frame came for ``episode_gap`` seconds, or
on :meth:`reset` (the start key press); when the set of objects changes the
3-object models restart too; for the ``set`` model the goal rule's run of
equal pairs starts again, while the episode's frames and minimum evidence
stand (its hand features do not depend on the objects' history, and an
object dropping out of the tracker mid-demonstration must not delay the goal).

The one goal rule: ``goal_identified`` of the result is what the
``traded_control`` node acts on (from ``/intent``) and what the in-process
episode acts on. ``update(frame, positions, candidates)`` restricts it to
``candidates`` (the objects still on the table; None: all): the others'
probabilities are set to zero, the rest renormalised, and the arg-max and
the rule run on that. :meth:`IntentPredictor.from_params` builds the
predictor from ``config/intent.yaml``'s keys (the node's private parameters,
or :func:`load_config` in-process): the one place that configures the rule.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import groupby

import numpy as np
import torch

from tradedctl.intent import models
from tradedctl.intent.features import features, order_objects
from tradedctl.intent.goal import make_rule
from tradedctl.intent.hand import HandFrame, LeapMapping
from tradedctl.intent.layout import DIRECTIONS
from tradedctl.intent.calibration import softmax
from tradedctl.intent.setmodel import (SetFeaturizer, goal_evidence, grab_offsets, needs_reach, object_heights,
                                       object_logits, reach_state)

#: The keys of config/intent.yaml that configure the predictor and its goal rule.
CALIBRATED_KEYS = ("stable_frames", "p_object", "p_direction", "min_frames", "min_travel", "direction_gate")


def load_config(path=None) -> dict:
    """``config/intent.yaml`` (or ``path``) as a dict: what the intent node loads
    into its private namespace, for the in-process episode."""
    import yaml
    from tradedctl import PACKAGE_ROOT
    with open(path or PACKAGE_ROOT / "config" / "intent.yaml") as f:
        return yaml.safe_load(f) or {}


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
    travel: float = None     # m, the palm's distance from where it rested (set model)


def predict_set(model, seq, T_object: float = 1.0, T_direction: float = 1.0, geometry=None, net_obj: bool = False):
    """Per-frame calibrated (object probs (n, N), direction probs (n, 2)) of a
    :class:`~tradedctl.intent.dataset.SetSequence`, as the streaming predictor gives them
    (``geometry``: the model's goal-geometry mixing, :func:`~tradedctl.intent.setmodel.object_logits`);
    with ``net_obj`` also the network's own arg-max object per frame (None without a
    geometry: the goal evidence's ``net_obj``)."""
    with torch.no_grad():
        off = grab_offsets(seq.names) if geometry or getattr(model, "geometry_inputs", ()) else None
        lo, ld = model(torch.as_tensor(seq.hand), torch.as_tensor(seq.objects), offsets=off)
        lo = lo.double().numpy()
        zo = object_logits(lo, seq.objects, T_object, geometry, off, seq.hand,
                           reach_state(seq.hand) if needs_reach(geometry) else None)
        out = (softmax(zo), torch.softmax(ld.double() / T_direction, -1).numpy())
        return out + ((lo.argmax(-1) if geometry else None),) if net_obj else out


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
    """``model``: ``set`` (any number of objects; default), ``mlp`` or ``gru`` (exactly
    three). ``goal_rule``: ``calibrated`` (the intent node's default,
    config/intent.yaml; thresholds from the model's metadata unless given in
    ``rule_params``) or ``paper`` (``consecutive_frames`` after
    ``ignored_frames``; the library's default). Published probabilities are the
    calibrated ones (the model's temperatures, 1 when it has none; for a ``set``
    model whose metadata has a ``geometry`` mixing, its object logits mixed with
    the goal geometry, :func:`~tradedctl.intent.setmodel.object_logits`), restricted
    to the candidates when :meth:`update` is given them."""

    def __init__(self, model: str = "set", consecutive_frames: int = 80, ignored_frames: int = 300,
                 mapping: LeapMapping | None = None, episode_gap: float = 0.5, model_dir=None,
                 goal_rule: str = "paper", rule_params: dict | None = None):
        self.model, self.meta = models.load(model, model_dir)
        self.kind = model
        self.mapping = mapping or LeapMapping.from_dict(self.meta.get("mapping"))
        params = dict(self.meta.get("rule", {}), **(rule_params or {}))
        self.rule = make_rule(goal_rule, consecutive_frames, ignored_frames, **params)
        self.T_object = float(self.meta.get("temperature_object", 1.0))
        self.T_direction = float(self.meta.get("temperature_direction", 1.0))
        self.geometry = self.meta.get("geometry") if model == "set" else None
        self.episode_gap = float(episode_gap)
        self.last_skip, self.last_skips = "", []
        self._heights = None      # (names, their catalogue heights, grab points): goal evidence, geometry
        self._feat = SetFeaturizer(self.mapping) if model == "set" else None
        self.reset()

    @classmethod
    def from_params(cls, params: dict, model: str | None = None, goal_rule: str | None = None):
        """The predictor config/intent.yaml describes (``params``: its keys, e.g. the
        intent node's private parameters; ``model`` / ``goal_rule`` override theirs).
        ValueError for a malformed ``calibrated`` block or mapping."""
        over = params.get("calibrated") or {}
        if not isinstance(over, dict):
            raise ValueError(f"calibrated must be a dict of {CALIBRATED_KEYS}, got {over!r}")
        bad = sorted(set(over) - set(CALIBRATED_KEYS))
        if bad:
            raise ValueError(f"unknown calibrated goal-rule parameter(s) {bad}; known: {list(CALIBRATED_KEYS)}")
        mapping = LeapMapping.from_dict(params["mapping"]) if params.get("mapping") else None
        return cls(model=model or params.get("model", "set"),
                   consecutive_frames=int(params.get("consecutive_frames", 80)),
                   ignored_frames=int(params.get("ignored_frames", 300)), mapping=mapping,
                   episode_gap=float(params.get("episode_gap", 0.5)),
                   model_dir=params.get("model_dir") or None,
                   goal_rule=goal_rule or params.get("goal_rule", "calibrated"), rule_params=dict(over))

    @property
    def n_objects(self):
        """Objects the model takes: None (any number) or 3."""
        return None if self.kind == "set" else 3

    def reset(self):
        """Start a new episode (the start key press)."""
        self.rule.reset()
        self._reset_state()

    def _reset_state(self):
        """The episode's model state (not the goal rule's): recurrent state, last time and objects,
        the set model's feature history."""
        self._h = None
        self._t = None
        self._names = None
        if self._feat is not None:
            self._feat.reset()

    def update(self, frame: HandFrame, object_positions: dict, candidates=None):
        """One frame -> :class:`IntentResult`, or None (skipped; see ``last_skip``).
        ``candidates``: the objects the goal may be (those still on the table);
        None: every object of ``object_positions``. A frame with no candidate among
        the objects is skipped. The same as :meth:`update_many` of one frame."""
        return self.update_many([(frame, object_positions, candidates)])[0]

    def update_many(self, frames) -> list:
        """Several frames in order, ``[(frame, object_positions, candidates), ...]`` -> one
        :class:`IntentResult` or None (skipped) per frame, the same as :meth:`update` frame by
        frame; ``last_skips``: the reason per frame ('' where not skipped), ``last_skip`` the
        last one's. For the ``set`` model, whose network reads each frame alone, the frames are
        featurised one at a time (the feature history is a stream), then run through the
        network as one batch per run of frames with the same objects, and their probabilities
        and goal evidence computed together; the goal rule then takes them one at a time, in
        order. This is how the intent node catches up when frames queue: the network's and the
        evidence's cost is mostly per call, not per frame. The 3-object models (``gru`` is
        recurrent) run frame by frame."""
        prepared = [self._prepare(*item) for item in frames]
        if self.kind == "set":           # one batch per run of usable frames with the same objects
            for _, run in groupby((p for p in prepared if not p.skip), key=lambda p: p.names):
                self._set_outputs(list(run))
        out = []
        for p in prepared:
            for op in p.ops:                     # the rule's episode bookkeeping, in frame order
                self.rule.reset() if op == "reset" else self.rule.restart_run()
            if p.skip:
                out.append(None)
                continue
            oi, di = int(np.argmax(p.po)), int(np.argmax(p.pd))
            ok = self.rule.update((p.names[oi], DIRECTIONS[di]), float(p.po[oi]), float(p.pd[di]), p.travel,
                                  p.shown)
            out.append(IntentResult(t=p.t, object_names=p.names, object_probabilities=p.po, directions=DIRECTIONS,
                                    direction_probabilities=p.pd, object_name=p.names[oi],
                                    direction=DIRECTIONS[di], consecutive=self.rule.consecutive,
                                    goal_identified=ok, frame=self.rule.frames, travel=p.travel))
        self.last_skips = [p.skip for p in prepared]
        self.last_skip = self.last_skips[-1] if prepared else ""
        return out

    def _prepare(self, frame: HandFrame, object_positions: dict, candidates=None) -> "_Pending":
        """One frame's checks and episode bookkeeping (the rule's part deferred to ``ops``), its
        features (``set``: the stream's next row; the 3-object models: the whole forward pass)."""
        p = _Pending()
        p.skip = self._admit(frame, object_positions, candidates, p)
        if p.skip:
            return p
        with torch.no_grad():
            if self.kind == "set":
                p.h, p.o = self._feat.step(frame, p.obj)
                p.travel, p.reach, p.grab_before = self._feat.travel, self._feat.reach, self._feat.grab_before()
                if self._heights is None or self._heights[0] != p.names:
                    self._heights = (p.names, object_heights(p.names), grab_offsets(p.names))
                p.heights = self._heights
                return p
            xt = torch.as_tensor(features(frame, p.obj, self.mapping)[None])
            if self.kind == "gru":
                lo, ld, self._h = self.model(xt[None], self._h)
                lo, ld = lo[0], ld[0]
            else:
                lo, ld = self.model(xt)
            po = torch.softmax(lo.double() / self.T_object, -1)[0].numpy()
            p.pd = torch.softmax(ld.double() / self.T_direction, -1)[0].numpy()
        p.po = _restrict(po[None], p.keep[None])[0]
        return p

    def _admit(self, frame, object_positions, candidates, p) -> str:
        """Checks one frame (the skip reason, or '') and keeps the episode's books: a new
        episode or a changed object set resets the model state now and owes the rule its
        reset / restart (``p.ops``); sets ``p.t, p.names, p.obj, p.keep``."""
        if not frame.is_present:
            return "no hand in the frame (is_present false)"
        if not frame.is_valid():
            return "hand frame has NaN/inf fields"
        try:
            pos = {str(n): np.asarray(q, dtype=float).reshape(3) for n, q in object_positions.items()}
        except (ValueError, AttributeError, TypeError):
            return "object positions are not name -> (x, y, z)"
        if not all(np.all(np.isfinite(q)) for q in pos.values()):
            return f"object positions must be finite, got {sorted(pos)}"
        want = self.n_objects
        if (want is not None and len(pos) != want) or not pos:
            return (f"need {want} finite object positions ({self.kind} model), got {sorted(pos)}"
                    if want else "no object positions")
        names = order_objects(pos)
        if self._t is not None and (frame.t < self._t or frame.t - self._t > self.episode_gap):
            self._reset_state()
            p.ops.append("reset")
        keep = np.ones(len(names), bool) if candidates is None else np.array([n in candidates for n in names])
        if not keep.any():
            return f"none of the objects {names} is a candidate (still on the table)"
        if self._names is not None and names != self._names:
            if self.kind == "set":       # the hand's history holds; only the run of equal pairs starts over
                p.ops.append("restart")
            else:
                self._reset_state()
                p.ops.append("reset")
        self._t, self._names = frame.t, names
        p.t, p.names, p.obj, p.keep = frame.t, names, np.array([pos[n] for n in names]), keep
        return ""

    def _set_outputs(self, run):
        """The set model's network, calibrated probabilities and goal evidence for a run of
        prepared frames with the same objects, all at once (each frame's row is what that frame
        alone gives, to float rounding: the network reads each frame alone)."""
        heights = run[-1].heights
        H, O = np.stack([p.h for p in run]), np.stack([p.o for p in run])
        K = np.stack([p.keep for p in run])
        with torch.no_grad():
            lo, ld = self.model(torch.as_tensor(H), torch.as_tensor(O), offsets=heights[2])
            z = lo.double().numpy()
            po = softmax(object_logits(z, O, self.T_object, self.geometry, heights[2], H,
                                       np.stack([p.reach for p in run])))
            pd = torch.softmax(ld.double() / self.T_direction, -1).numpy()
        net_obj = np.argmax(np.where(K, z, -np.inf), -1) if self.geometry else None   # the network's own first
        po = _restrict(po, K)
        shown = goal_evidence(H, O, po.argmax(-1), pd.argmax(-1), heights=heights[1],
                              grab_before=[p.grab_before for p in run], net_obj=net_obj)
        for i, p in enumerate(run):
            p.po, p.pd, p.shown = po[i], pd[i], bool(shown[i])


def _restrict(po, keep):
    """Object probabilities (B, N) restricted to the candidates ``keep`` (B, N): the others set to
    zero, the rest renormalised (rows with every object a candidate unchanged)."""
    part = ~keep.all(-1)
    if part.any():
        q = np.where(keep, po, 0.0)
        s = q.sum(-1, keepdims=True)
        po = po.copy()
        po[part] = np.where(s > 0, q / np.where(s > 0, s, 1.0), keep / keep.sum(-1, keepdims=True))[part]
    return po


class _Pending:
    """One frame of :meth:`IntentPredictor.update_many` between its features and its goal rule."""
    __slots__ = ("ops", "skip", "t", "names", "obj", "keep", "h", "o", "travel", "reach", "grab_before",
                 "heights", "po", "pd", "shown")

    def __init__(self):
        self.ops, self.skip = [], ""
        self.travel = self.shown = None
