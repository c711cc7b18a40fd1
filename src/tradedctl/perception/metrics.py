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

Rotation error modulo symmetry (``rotation_error``, degrees): ADD-S hides a
teapot turned by 90 degrees about its axis, so the rotation is scored on its
own too, as the smallest angle between the estimate and any rotation of the
truth by one of the object's symmetries (``ObjectSpec.symmetry`` in the
catalogue: none, a half turn about z, any turn about z, the cube's 24, all).
``add_or_adds`` is the rotation-aware distance of the BOP / PoseCNN
convention: ADD for objects without symmetry, ADD-S for the others.

Poses follow :mod:`tradedctl.geometry` (4x4 ``T_frame_object``).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["add", "add_s", "t_error", "r_error", "auc", "lt2cm",
           "accuracy_curve", "summarize", "rotation_error", "add_or_adds",
           "symmetry_rotations"]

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


def _cube_rotations() -> np.ndarray:
    """The 24 signed permutation matrices with determinant +1."""
    import itertools
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return np.array(out)


def symmetry_rotations(symmetry: str) -> np.ndarray | None:
    """(K, 3, 3) discrete symmetry rotations of a catalogue symmetry class;
    None for the continuous classes ``z`` and ``full``."""
    if symmetry == "none":
        return np.eye(3)[None]
    if symmetry == "z2":
        return np.array([np.eye(3), np.diag([-1.0, -1.0, 1.0])])
    if symmetry == "cube":
        return _cube_rotations()
    if symmetry in ("z", "full"):
        return None
    raise ValueError(f"unknown symmetry {symmetry!r}")


def _symmetry_of(name_or_symmetry: str) -> str:
    from tradedctl.scene.catalogue import CATALOGUE, SYMMETRIES
    if name_or_symmetry in SYMMETRIES:
        return name_or_symmetry
    if name_or_symmetry in CATALOGUE:
        return CATALOGUE[name_or_symmetry].symmetry
    raise ValueError(f"{name_or_symmetry!r} is neither an object nor a symmetry class")


def _angle_deg(R) -> float:
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def rotation_error(name_or_symmetry: str, T_est, T_gt) -> float:
    """Rotation error in degrees modulo the object's symmetry: the smallest
    geodesic angle between ``R_est`` and ``R_gt @ S`` over the symmetry
    rotations ``S``. Takes 4x4 poses or 3x3 rotations; ``inf`` for a miss.
    For ``z`` symmetry it is the tilt between the two z axes, for ``full`` 0."""
    if not _valid(T_est):
        return float("inf")
    R_est = np.asarray(T_est, float)[:3, :3]
    R_gt = np.asarray(T_gt, float)[:3, :3]
    sym = _symmetry_of(name_or_symmetry)
    if sym == "full":
        return 0.0
    Q = R_gt.T @ R_est               # the estimate in the true object frame
    if sym == "z":
        return float(np.degrees(np.arccos(np.clip(Q[2, 2], -1.0, 1.0))))
    return min(_angle_deg(S.T @ Q) for S in symmetry_rotations(sym))


def add_or_adds(name: str, model_points, T_est, T_gt) -> float:
    """ADD for an object without symmetry, ADD-S for one with (metres)."""
    if _symmetry_of(name) == "none":
        return add(model_points, T_est, T_gt)
    return add_s(model_points, T_est, T_gt)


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
