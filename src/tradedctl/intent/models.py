"""The intent classifiers: the paper's MLP and a GRU (the temporal model the
paper suggests), both on the eight features, both with two heads
(object of 3, direction of 2), both with the feature normalisation inside.

Weights live in ``models/intent_<kind>.pt`` (a torch state dict) with
``models/intent_<kind>.json`` beside it (architecture, normalisation, the
data and seeds it was trained on, the Leap mapping it assumes).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from tradedctl import PACKAGE_ROOT
from tradedctl.intent.features import N_FEATURES

MODEL_KINDS = ("mlp", "gru")
MODEL_DIR = PACKAGE_ROOT / "models"


class _Normalised(nn.Module):
    def __init__(self):
        super().__init__()
        self.register_buffer("mean", torch.zeros(N_FEATURES))
        self.register_buffer("std", torch.ones(N_FEATURES))

    def set_normalisation(self, mean, std):
        self.mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.std.copy_(torch.as_tensor(np.maximum(std, 1e-6), dtype=torch.float32))

    def norm(self, x):
        return (x - self.mean) / self.std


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
        """x (..., 8) -> (object logits (..., 3), direction logits (..., 2))."""
        h = self.body(self.norm(x))
        return self.obj(h), self.dir(h)


class IntentGRU(_Normalised):
    """The temporal model: each frame's features, their change over the last
    1/6 s and 1/2 s and since the episode's first frame (the reach's direction
    of travel, which static features cannot see), a dense encoder, a one-layer
    GRU over the frames of the episode, two heads.

    ``forward`` works on whole episodes and frame by frame alike: the state
    (GRU hidden state, the last :data:`LAGS` frames, the first frame) is passed
    back in, so streaming gives exactly the batch result.
    """
    kind = "gru"
    LAGS = (30, 90)
    GAINS = (10.0, 4.0, 1.0)

    def __init__(self, hidden: int = 64):
        super().__init__()
        self.hidden = hidden
        self.enc = nn.Sequential(nn.Linear(4 * N_FEATURES, hidden), nn.ReLU())
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.obj = nn.Linear(2 * hidden, 3)
        self.dir = nn.Linear(2 * hidden, 2)

    def _inputs(self, x, state):
        z = self.norm(x)
        if state is None:
            hist, first, h = z[:, :0], z[:, :1], None
        else:
            h, hist, first = state
        full = torch.cat([hist, z], dim=1)
        T, H = z.shape[1], hist.shape[1]
        pos = torch.arange(H, H + T)
        parts = [z]
        for lag, g in zip(self.LAGS, self.GAINS):
            parts.append(g * (z - full[:, torch.clamp(pos - lag, min=0)]))
        parts.append(self.GAINS[-1] * (z - first))
        keep = max(self.LAGS)
        return torch.cat(parts, dim=-1), h, full[:, -keep:], first

    def forward(self, x, state=None):
        """x (B, T, 8) -> (object logits (B, T, 3), direction logits (B, T, 2), state)."""
        inp, h, hist, first = self._inputs(x, state)
        e = self.enc(inp)
        y, h = self.gru(e, h)
        z = torch.cat([y, e], dim=-1)
        return self.obj(z), self.dir(z), (h, hist, first)


def build(kind: str, hidden: int = 64) -> nn.Module:
    if kind == "mlp":
        return IntentMLP(hidden)
    if kind == "gru":
        return IntentGRU(hidden)
    raise ValueError(f"unknown intent model {kind!r}; known: {MODEL_KINDS}")


def paths(kind: str, directory=None):
    d = Path(directory) if directory else MODEL_DIR
    return d / f"intent_{kind}.pt", d / f"intent_{kind}.json"


def save(model: nn.Module, meta: dict, directory=None):
    pt, js = paths(model.kind, directory)
    pt.parent.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), pt)
    js.write_text(json.dumps(dict(meta, kind=model.kind, hidden=model.hidden), indent=1, default=float))
    return pt


def load(kind: str, directory=None):
    """(model in eval mode, metadata) of the committed (or given) weights."""
    pt, js = paths(kind, directory)
    if not pt.is_file():
        raise FileNotFoundError(f"no intent weights {pt}; train with python -m tradedctl.intent.train")
    meta = json.loads(js.read_text()) if js.is_file() else {}
    model = build(kind, int(meta.get("hidden", 64)))
    model.load_state_dict(torch.load(pt, map_location="cpu", weights_only=True))
    model.eval()
    return model, meta
