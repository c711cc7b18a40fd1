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
