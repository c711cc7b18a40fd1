"""The intent classifiers: the per-object ``set`` model for any number of
objects (:mod:`tradedctl.intent.setmodel`, the default), the paper's MLP on
the paper's eight features, and a GRU (the temporal model the paper suggests) on the same eight plus the
palm -> object vectors of the same frames (:mod:`tradedctl.intent.features`);
both with two heads (object of 3, direction of 2), both with the feature
normalisation inside.

Weights live in ``models/intent_<kind>.pt`` (a torch state dict) with
``models/intent_<kind>.json`` beside it (architecture, normalisation, the
data and seeds it was trained on, the Leap mapping it assumes). A ``set`` model may be an
ensemble of several (``ensemble`` in the metadata, :class:`~tradedctl.intent.setmodel.IntentSetEnsemble`).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from tradedctl import PACKAGE_ROOT
from tradedctl.intent.features import N_FEATURES, N_INPUTS

MODEL_KINDS = ("mlp", "gru", "set")
#: The models on the paper's fixed three objects (:mod:`tradedctl.intent.features`).
THREE_OBJECT_KINDS = ("mlp", "gru")
MODEL_DIR = PACKAGE_ROOT / "models"


class _Normalised(nn.Module):
    def __init__(self):
        super().__init__()
        self.register_buffer("mean", torch.zeros(N_FEATURES))
        self.register_buffer("std", torch.ones(N_FEATURES))

    def set_normalisation(self, mean, std):
        """Mean and sd of the feature columns (the first :data:`N_FEATURES` are used)."""
        self.mean.copy_(torch.as_tensor(np.asarray(mean)[:N_FEATURES], dtype=torch.float32))
        self.std.copy_(torch.as_tensor(np.maximum(np.asarray(std)[:N_FEATURES], 1e-6), dtype=torch.float32))

    def norm(self, x):
        """The paper's eight features of (..., >= 8) inputs, normalised."""
        return (x[..., :N_FEATURES] - self.mean) / self.std


class IntentMLP(_Normalised):
    """Paper: three dense layers of 64 units, then two heads (3 objects, 2 directions)."""
    kind = "mlp"

    def __init__(self, hidden: int = 64):
        super().__init__()
        self.hidden = hidden
        self.body = nn.Sequential(nn.Linear(N_FEATURES, hidden), nn.ReLU(),
                                  nn.Linear(hidden, hidden), nn.ReLU(),
                                  nn.Linear(hidden, hidden), nn.ReLU())
        self.obj = nn.Linear(hidden, 3)
        self.dir = nn.Linear(hidden, 2)

    def forward(self, x):
        """x (..., 8 or 17; the paper's eight are read) -> (object logits (..., 3),
        direction logits (..., 2))."""
        h = self.body(self.norm(x))
        return self.obj(h), self.dir(h)


class IntentGRU(_Normalised):
    """The temporal model: each frame's features, their change over the last
    1/6 s and 1/2 s and since the episode's first frame, the *heading* of the
    hand (the cosines between its displacement -- since the episode's first
    0.1 s, and over the last 1/6 s -- and the direction to two learned aim
    points per object, above it and to its right, taken from the palm ->
    object vectors), a dense encoder, a one-layer GRU over the frames of the
    episode, two heads. In training a share of the sequences
    (``heading_dropout``) goes without the heading, so that the model also
    decides from the distances: an object in line with the target misleads
    the heading.

    The heading is what static features cannot see and what tells the target
    a few centimetres into the reach, long before the hand is near it; the
    cosines are softened (:data:`SOFT`) so that a hand at rest reads ~0.

    ``forward`` works on whole episodes and frame by frame alike: the state
    (GRU hidden state, the last :data:`LAGS` frames, the first frame, the
    running reference position) is passed back in, so streaming gives exactly
    the batch result.
    """
    kind = "gru"
    LAGS = (30, 90)
    GAINS = (10.0, 4.0, 1.0)
    REF_FRAMES = 18           # reference palm position: mean over the episode's first 0.1 s
    SOFT = (0.01, 0.004)      # m: displacement since the reference / over the last 1/6 s
    MAG = (10.0, 20.0)        # 1/m: scale of those displacements' lengths as inputs
    N_HEADING = 14            # 6 + 1 (since the reference), 6 + 1 (over the last 1/6 s)
    AIM_INIT = ((0.0, 0.0, 0.08), (0.0, -0.06, 0.04))   # m, base frame: above / right of the origin

    def __init__(self, hidden: int = 64, heading_dropout: float = 0.0):
        super().__init__()
        self.hidden = hidden
        self.heading_dropout = float(heading_dropout)   # training only
        self.aim = nn.Parameter(torch.tensor(self.AIM_INIT))      # (2 directions, 3)
        self.enc = nn.Sequential(nn.Linear(4 * N_FEATURES + self.N_HEADING, hidden), nn.ReLU())
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.obj = nn.Linear(2 * hidden, 3)
        self.dir = nn.Linear(2 * hidden, 2)

    def _cosines(self, d, r, soft, mag):
        """cos between displacement d (B, T, 3) and the vectors from the palm to each
        object's two aim points (r (B, T, 3, 3) to the object origins, plus the learned
        per-direction offsets :attr:`aim`), softened by |d|; and |d| scaled by mag."""
        dn = d.norm(dim=-1, keepdim=True)
        ra = r[..., :, None, :] + self.aim                         # (B, T, 3 objects, 2, 3)
        c = (ra * d[..., None, None, :]).sum(-1) / ((dn[..., None] + soft) * (ra.norm(dim=-1) + 1e-6))
        return torch.cat([c.flatten(-2), dn * mag], dim=-1)

    def _inputs(self, x, state):
        if x.shape[-1] != N_INPUTS:
            raise ValueError(f"the GRU needs {N_INPUTS} input columns, got {x.shape[-1]}")
        B, T = x.shape[:2]
        if state is None:
            h, hist, first = None, x[:, :0], x[:, :1]
            ref_sum, ref_n = torch.zeros(B, 3, 3), 0
        else:
            h, hist, first, ref_sum, ref_n = state
        full = torch.cat([hist, x], dim=1)
        H = hist.shape[1]
        pos = torch.arange(H, H + T)
        z, zf = self.norm(x), self.norm(full)
        parts = [z]
        for lag, g in zip(self.LAGS, self.GAINS):
            parts.append(g * (z - zf[:, torch.clamp(pos - lag, min=0)]))
        parts.append(self.GAINS[-1] * (z - self.norm(first)))
        # heading: palm -> object vectors r; the palm moved by mean_i(r_i(a) - r_i(b)) from a to b
        r = x[..., N_FEATURES:].reshape(B, T, 3, 3)
        rf = full[..., N_FEATURES:].reshape(B, H + T, 3, 3)
        take = max(0, min(self.REF_FRAMES - ref_n, T))
        cum = ref_sum[:, None] + torch.cumsum(r[:, :take], dim=1)
        cnt = torch.arange(ref_n + 1, ref_n + take + 1, dtype=x.dtype)[None, :, None, None]
        ref = cum / cnt if take else (ref_sum / max(ref_n, 1))[:, None, :, :].expand(B, 1, 3, 3)
        if take < T:
            ref = torch.cat([ref[:, :take], ref[:, -1:].expand(B, T - take, 3, 3)], dim=1)
        ref_sum, ref_n = ref_sum + r[:, :take].sum(1), ref_n + take
        moved = (ref - r).mean(2)
        step = (rf[:, torch.clamp(pos - self.LAGS[0], min=0)] - r).mean(2)
        heading = torch.cat([self._cosines(moved, ref, self.SOFT[0], self.MAG[0]),
                             self._cosines(step, r, self.SOFT[1], self.MAG[1])], dim=-1)
        if self.training and self.heading_dropout > 0:
            # whole sequences without the heading (see the class docstring)
            heading = heading * (torch.rand(B, 1, 1) >= self.heading_dropout).to(heading.dtype)
        parts.append(heading)
        keep = max(self.LAGS)
        return torch.cat(parts, dim=-1), (h, full[:, -keep:], first, ref_sum, ref_n)

    def forward(self, x, state=None):
        """x (B, T, 17) -> (object logits (B, T, 3), direction logits (B, T, 2), state)."""
        inp, (h, hist, first, ref_sum, ref_n) = self._inputs(x, state)
        e = self.enc(inp)
        y, h = self.gru(e, h)
        z = torch.cat([y, e], dim=-1)
        return self.obj(z), self.dir(z), (h, hist, first, ref_sum, ref_n)


def build(kind: str, hidden: int = 64, members: int = 0, pool: str = "logit", **options) -> nn.Module:
    """A fresh model; for ``set`` with ``members`` > 0 an ensemble of that many IntentSets
    pooled by ``pool`` (:class:`~tradedctl.intent.setmodel.IntentSetEnsemble`)."""
    if kind == "mlp":
        return IntentMLP(hidden)
    if kind == "gru":
        return IntentGRU(hidden)
    if kind == "set":
        from tradedctl.intent.setmodel import IntentSet, IntentSetEnsemble
        if members:
            return IntentSetEnsemble([IntentSet(hidden, **options) for _ in range(int(members))], pool)
        return IntentSet(hidden, **options)
    raise ValueError(f"unknown intent model {kind!r}; known: {MODEL_KINDS}")


def paths(kind: str, directory=None):
    d = Path(directory) if directory else MODEL_DIR
    return d / f"intent_{kind}.pt", d / f"intent_{kind}.json"


def save(model: nn.Module, meta: dict, directory=None):
    pt, js = paths(model.kind, directory)
    pt.parent.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), pt)
    extra = {"object_hand": model.object_hand, "geometry_inputs": list(model.geometry_inputs)} \
        if model.kind == "set" else {}
    if hasattr(model, "members"):     # an ensemble: how many members, how pooled (and the caller's details)
        extra["ensemble"] = dict(meta.get("ensemble") or {}, members=len(model.members), pool=model.pool)
    js.write_text(json.dumps(dict(meta, kind=model.kind, hidden=model.hidden, **extra), indent=1, default=float))
    return pt


def load(kind: str, directory=None):
    """(model in eval mode, metadata) of the committed (or given) weights."""
    pt, js = paths(kind, directory)
    if not pt.is_file():
        raise FileNotFoundError(f"no intent weights {pt}; train with python -m tradedctl.intent.train")
    meta = json.loads(js.read_text()) if js.is_file() else {}
    options = {"object_hand": meta.get("object_hand", "all"),
               "geometry_inputs": tuple(meta.get("geometry_inputs", ()))} if kind == "set" else {}
    if kind == "set" and meta.get("ensemble"):      # session 9: K members in one state dict
        options.update(members=int(meta["ensemble"]["members"]), pool=meta["ensemble"].get("pool", "logit"))
    model = build(kind, int(meta.get("hidden", 64)), **options)
    model.load_state_dict(torch.load(pt, map_location="cpu", weights_only=True))
    model.eval()
    return model, meta
