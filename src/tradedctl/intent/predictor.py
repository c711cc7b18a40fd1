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
        self.last_skip = ""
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
        self._h = None
        self._t = None
        self._names = None
        if self._feat is not None:
            self._feat.reset()

    def update(self, frame: HandFrame, object_positions: dict, candidates=None):
        """One frame -> :class:`IntentResult`, or None (skipped; see ``last_skip``).
        ``candidates``: the objects the goal may be (those still on the table);
        None: every object of ``object_positions``. A frame with no candidate among
        the objects is skipped."""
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
        if not all(np.all(np.isfinite(p)) for p in pos.values()):
            self.last_skip = f"object positions must be finite, got {sorted(pos)}"
            return None
        want = self.n_objects
        if (want is not None and len(pos) != want) or not pos:
            self.last_skip = (f"need {want} finite object positions ({self.kind} model), got {sorted(pos)}"
                              if want else "no object positions")
            return None
        names = order_objects(pos)
        if self._t is not None and (frame.t < self._t or frame.t - self._t > self.episode_gap):
            self.reset()
        keep = np.ones(len(names), bool) if candidates is None else np.array([n in candidates for n in names])
        if not keep.any():
            self.last_skip = f"none of the objects {names} is a candidate (still on the table)"
            return None
        if self._names is not None and names != self._names:
            if self.kind == "set":       # the hand's history holds; only the run of equal pairs starts over
                self.rule.restart_run()
            else:
                self.reset()
        self._t, self._names = frame.t, names
        obj = np.array([pos[n] for n in names])
        travel = shown = h = net_obj = None
        with torch.no_grad():
            if self.kind == "set":
                h, o = self._feat.step(frame, obj)
                travel = self._feat.travel
                if self._heights is None or self._heights[0] != names:
                    self._heights = (names, object_heights(names), grab_offsets(names))
                lo, ld = self.model(torch.as_tensor(h[None]), torch.as_tensor(o[None]), offsets=self._heights[2])
            else:
                xt = torch.as_tensor(features(frame, obj, self.mapping)[None])
                if self.kind == "gru":
                    lo, ld, self._h = self.model(xt[None], self._h)
                    lo, ld = lo[0], ld[0]
                else:
                    lo, ld = self.model(xt)
            if self.kind == "set":
                z = lo.double().numpy()[0]
                po = softmax(object_logits(z, o, self.T_object, self.geometry, self._heights[2], h, self._feat.reach))
                if self.geometry:             # the network's own first object among the candidates
                    net_obj = [int(np.argmax(np.where(keep, z, -np.inf)))]
            else:
                po = torch.softmax(lo.double() / self.T_object, -1)[0].numpy()
            pd = torch.softmax(ld.double() / self.T_direction, -1)[0].numpy()
        if not keep.all():               # the goal is among the candidates only
            po = np.where(keep, po, 0.0)
            po = po / po.sum() if po.sum() > 0 else keep / keep.sum()
        oi, di = int(np.argmax(po)), int(np.argmax(pd))
        if h is not None:
            shown = bool(goal_evidence(h, o, oi, di, heights=self._heights[1],
                                       grab_before=[self._feat.grab_before()], net_obj=net_obj)[0])
        ok = self.rule.update((names[oi], DIRECTIONS[di]), float(po[oi]), float(pd[di]), travel, shown)
        self.last_skip = ""
        return IntentResult(t=frame.t, object_names=names, object_probabilities=po, directions=DIRECTIONS,
                            direction_probabilities=pd, object_name=names[oi], direction=DIRECTIONS[di],
                            consecutive=self.rule.consecutive, goal_identified=ok, frame=self.rule.frames,
                            travel=travel)
