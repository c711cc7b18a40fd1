"""Strict parameters and strict JSON, one rule for every node and config file.

``check_params``: a key that nothing reads is an error that names it (a
misspelt parameter must not be silently dropped). ``strict_json``: result
files are JSON a strict parser reads (``null`` where a value is NaN or
infinite, never ``NaN``).
"""
from __future__ import annotations

import math

import numpy as np


def check_params(given: dict | None, known, where: str) -> dict:
    """``known`` (a dict of defaults, or the names) updated by ``given``;
    ValueError naming every unknown key of ``given``."""
    given = dict(given or {})
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown parameter(s) {', '.join(unknown)} "
                         f"(known: {', '.join(sorted(known))})")
    return {**known, **given} if isinstance(known, dict) else given


#: DBOT tracker parameters this package does not support, with the only value it
#: implements (DBOT's default); any other value is an error at start-up.
DBOT_UNSUPPORTED = {
    "use_gpu": (False, "there is no GPU path: the likelihoods are ray-cast on the CPU"),
    "moving_average_update_rate": (1.0, "the estimate is not smoothed (DBOT's 1.0)"),
    "center_object_frame": (True, "objects always rotate around the mean of their vertices (DBOT's true)"),
}


def check_dbot_unsupported(cfg: dict | None, where: str) -> None:
    """ValueError when a tracker config (the top level or its ``particle_filter`` /
    ``gaussian_filter`` namespace) sets a DBOT parameter this package does not
    support to anything but the value it implements, or has DBOT's ``gpu`` block."""
    cfg = dict(cfg or {})
    for ns, block in [("", cfg)] + [(k + "/", cfg.get(k) or {}) for k in ("particle_filter", "gaussian_filter")]:
        if not isinstance(block, dict):
            continue
        if "gpu" in block:
            raise ValueError(f"{where}: {ns}gpu is not supported ({DBOT_UNSUPPORTED['use_gpu'][1]})")
        for k, (only, why) in DBOT_UNSUPPORTED.items():
            if k in block and block[k] != only:
                raise ValueError(f"{where}: {ns}{k} = {block[k]!r} is not supported, only {only!r}: {why}")


def dataclass_from(cls, given: dict | None):
    """An instance of the dataclass ``cls`` from a parameter dict: each field from
    ``given`` when present, cast to the type of its default, else the default.
    Keys that are not fields are ignored (lenient, unlike ``check_params``)."""
    given = given or {}
    d = cls()
    return cls(**{k: type(getattr(d, k))(given.get(k, getattr(d, k))) for k in d.__dataclass_fields__})


def strict_json(x):
    """``x`` as plain JSON values: NaN / inf -> None, numpy scalars and arrays -> Python."""
    if isinstance(x, dict):
        return {str(k): strict_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [strict_json(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x
