"""Pose-error metrics: ADD, ADD-S and their AUC exactly as the YCB-Video
toolbox (PoseCNN / DenseFusion) computes them, plus the paper's separate
translation (t) and rotation (R) accuracies.

Rules copied from the toolbox (``evaluate_poses_keyframe.m`` and
``plot_accuracy_keyframe.m``), quirks included:

* ``add_s`` (toolbox ``adi``): for every *ground-truth*-posed model point,
  the distance to its nearest *estimated*-posed point; the mean of those.
  (The direction of the toolbox code, not of the DenseFusion prose.)
* A missed detection is an error of ``inf``; pass ``None`` as ``T_est`` (or
  put ``np.inf`` in the error list yourself).
* ``auc``: errors above ``max_threshold`` (0.1 m) become ``inf``; the sorted
  finite errors form the x axis, the accuracy ``k / n`` (``n`` counting
  failures too) the y axis, integrated with the toolbox's right-endpoint rule
  (``VOCap``), extended flat to 0.1 m and scaled so that 1.0 is perfect.
  We return it x100 (0-100) as the papers report it. This rule exceeds the
  exact area under the step curve by ``max(finite d) / (0.1 n)``; that is
  kept on purpose so numbers compare with published ones.
* ``lt2cm``: ``count(d < 0.02) / n`` (strict), x100, same ``n``.

The paper's separate accuracies (Table I, rows t and R): ``t_error`` is the
translation-only error ``||t_est - t_gt||`` and ``r_error`` is ADD-S with the
estimated rotation but the true translation; both go through the same
``auc`` on the 0.1 m scale.

Poses follow :mod:`tradedctl.geometry` (4x4 ``T_frame_object``).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["add", "add_s", "t_error", "r_error", "auc", "lt2cm",
           "accuracy_curve", "summarize"]

MAX_THRESHOLD = 0.1


def _posed(T, points):
    T = np.asarray(T, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def _valid(T) -> bool:
    return T is not None and np.all(np.isfinite(np.asarray(T, dtype=float)))


def add(model_points, T_est, T_gt) -> float:
    """ADD (toolbox ``add``): mean distance between corresponding points."""
    if not _valid(T_est):
        return float("inf")
    p = np.asarray(model_points, dtype=float).reshape(-1, 3)
    return float(np.linalg.norm(_posed(T_est, p) - _posed(T_gt, p), axis=1).mean())


def add_s(model_points, T_est, T_gt) -> float:
    """ADD-S (toolbox ``adi``): for each gt-posed point the distance to the
    nearest est-posed point, averaged. ``inf`` when ``T_est`` is None/NaN."""
    if not _valid(T_est):
        return float("inf")
    p = np.asarray(model_points, dtype=float).reshape(-1, 3)
    tree = cKDTree(_posed(T_est, p))
    d, _ = tree.query(_posed(T_gt, p), k=1)
    return float(np.mean(d))


def t_error(T_est, T_gt) -> float:
    """Translation-only error ||t_est - t_gt|| (m); ``inf`` for a miss."""
    if not _valid(T_est):
        return float("inf")
    return float(np.linalg.norm(np.asarray(T_est, float)[:3, 3] - np.asarray(T_gt, float)[:3, 3]))


def r_error(model_points, T_est, T_gt) -> float:
    """Rotation-only error: ADD-S with the estimated rotation and the true
    translation (m); ``inf`` for a miss."""
    if not _valid(T_est):
        return float("inf")
    T = np.array(T_est, dtype=float)
    T[:3, 3] = np.asarray(T_gt, float)[:3, 3]
    return add_s(model_points, T, T_gt)


def _prepare(errors, max_threshold):
    d = np.asarray(list(errors), dtype=float).ravel()
    d = np.where(np.isnan(d), np.inf, d)
    d = np.where(d > max_threshold, np.inf, d)
    return np.sort(d)


def auc(errors, max_threshold: float = MAX_THRESHOLD) -> float:
    """Area under the accuracy-threshold curve up to ``max_threshold``, as the
    toolbox's ``VOCap`` computes it, in percent (0-100). Empty input -> 0."""
    d = _prepare(errors, max_threshold)
    n = d.size
    if n == 0:
        return 0.0
    accuracy = np.arange(1, n + 1, dtype=float) / n
    finite = np.isfinite(d)
    rec = d[finite]
    prec = accuracy[finite]
    if rec.size == 0:
        return 0.0
    mrec = np.concatenate([[0.0], rec, [max_threshold]])
    mpre = np.concatenate([[0.0], prec, [prec[-1]]])
    mpre = np.maximum.accumulate(mpre)
    i = np.nonzero(mrec[1:] != mrec[:-1])[0] + 1
    ap = np.sum((mrec[i] - mrec[i - 1]) * mpre[i]) / max_threshold
    return float(ap * 100.0)


def lt2cm(errors, threshold: float = 0.02) -> float:
    """Share of errors strictly below 2 cm, in percent; n includes misses."""
    d = np.asarray(list(errors), dtype=float).ravel()
    if d.size == 0:
        return 0.0
    d = np.where(np.isnan(d), np.inf, d)
    return float(np.count_nonzero(d < threshold) / d.size * 100.0)


def accuracy_curve(errors, max_threshold: float = MAX_THRESHOLD, num: int = 201):
    """(thresholds, accuracy in percent) for plotting the accuracy-threshold
    curve on ``[0, max_threshold]``."""
    d = np.asarray(list(errors), dtype=float).ravel()
    d = np.where(np.isnan(d), np.inf, d)
    th = np.linspace(0.0, max_threshold, num)
    if d.size == 0:
        return th, np.zeros_like(th)
    acc = np.array([np.count_nonzero(d <= x) for x in th], dtype=float) / d.size * 100.0
    return th, acc


def summarize(errors, max_threshold: float = MAX_THRESHOLD) -> dict:
    """{'auc': ..., 'lt2cm': ..., 'n': ...} for one list of errors."""
    d = list(errors)
    return {"auc": auc(d, max_threshold), "lt2cm": lt2cm(d), "n": len(d)}
