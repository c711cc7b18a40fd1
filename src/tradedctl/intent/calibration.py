"""Calibration of the intent probabilities and the choice of the calibrated
goal rule's thresholds, both on a validation split (never the test family).

* :func:`fit_temperature`: temperature scaling (Guo et al. 2017): one scalar
  T per head minimising the negative log-likelihood of the validation frames
  (a 1-D search over log T; written here because it is ten lines).
* :func:`ece` / :func:`reliability`: expected calibration error over
  confidence bins (15 equal-width bins) and the reliability diagram's points.
* :func:`fit_geometry`: the mixing of the network's object logits with the goal
  geometry (:func:`tradedctl.intent.setmodel.goal_geometry`): a scale and one weight
  per term minimising the NLL of the object (a conditional logit, L-BFGS in torch).
* :func:`choose_rule`: the :class:`~tradedctl.intent.goal.CalibratedGoalRule`
  thresholds (p_object, p_direction, stable_frames) that make the validation
  goals right most often, the earliest among those within 0.5 % of the best.
"""
from __future__ import annotations

import itertools

import numpy as np

from tradedctl.intent.goal import CalibratedGoalRule


def softmax(z, T=1.0):
    z = np.asarray(z, dtype=np.float64) / T
    z = z - z.max(-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(-1, keepdims=True)


def nll(logits_list, labels, T):
    tot, n = 0.0, 0
    for z, y in zip(logits_list, labels):
        p = softmax(z, T)
        tot -= np.log(np.clip(p[np.arange(len(p)), y], 1e-12, 1)).sum()
        n += len(p)
    return tot / max(n, 1)


def fit_temperature(logits_list, labels) -> float:
    """T minimising the NLL; ``logits_list``: arrays (n_i, C_i) (the number of classes
    may differ between items: scenes of different object counts), ``labels``: (n_i,)."""
    grid = np.exp(np.linspace(np.log(0.2), np.log(10.0), 61))
    vals = [nll(logits_list, labels, T) for T in grid]
    j = int(np.argmin(vals))
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
    fine = np.exp(np.linspace(np.log(lo), np.log(hi), 41))
    return float(fine[int(np.argmin([nll(logits_list, labels, T) for T in fine]))])


def fit_geometry(logits_list, geometry_list, labels, net_scale0: float = 1.0):
    """(net_scale, weights) minimising the NLL of ``labels`` under softmax(net_scale * logits +
    geometry . weights); ``logits_list``: arrays (n_i, N_i), ``geometry_list``: (n_i, N_i, k)."""
    import torch
    data = [(torch.as_tensor(np.asarray(z, np.float64)), torch.as_tensor(np.asarray(g, np.float64)),
             torch.as_tensor(np.asarray(y, np.int64))) for z, g, y in zip(logits_list, geometry_list, labels)]
    k = data[0][1].shape[-1]
    a = torch.tensor(float(net_scale0), dtype=torch.float64, requires_grad=True)
    w = torch.zeros(k, dtype=torch.float64, requires_grad=True)
    n = max(sum(len(y) for _, _, y in data), 1)
    opt = torch.optim.LBFGS([a, w], max_iter=200, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = sum(torch.nn.functional.cross_entropy(a * z + g @ w, y, reduction="sum") for z, g, y in data) / n
        loss.backward()
        return loss
    opt.step(closure)
    return float(a.detach()), [float(x) for x in w.detach()]


def reliability(conf, correct, bins: int = 15):
    """(bin centre, mean confidence, accuracy, count) per non-empty bin."""
    conf, correct = np.asarray(conf, float), np.asarray(correct, float)
    edges = np.linspace(0, 1, bins + 1)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (conf > a) & (conf <= b) if a > 0 else (conf >= a) & (conf <= b)
        if m.any():
            out.append(((a + b) / 2, conf[m].mean(), correct[m].mean(), int(m.sum())))
    return out


def ece(conf, correct, bins: int = 15) -> float:
    """Expected calibration error (%), confidence = the arg-max probability."""
    n = len(conf)
    return 100.0 * sum(c * abs(mc - acc) for _, mc, acc, c in reliability(conf, correct, bins)) / max(n, 1)


def first_fire(rule: CalibratedGoalRule, po, pd, travel=None, direction_ok=None):
    """Vectorised ``rule.first`` on one episode's probabilities (same answer)."""
    n = len(po)
    oi, di = po.argmax(1), pd.argmax(1)
    rows = np.arange(n)
    ev = rows + 1 > rule.min_frames
    if travel is not None:
        ev &= np.asarray(travel) >= rule.min_travel
    ev = np.maximum.accumulate(ev)
    ok = ev & (po.max(1) >= rule.p_object) & (pd.max(1) >= rule.p_direction)
    if direction_ok is not None and rule.direction_gate:
        ok &= np.asarray(direction_ok, bool)
    pair = oi * 2 + di
    brk = np.ones(n, bool)
    brk[1:] = (~ok[1:]) | (~ok[:-1]) | (pair[1:] != pair[:-1])
    start = np.maximum.accumulate(np.where(brk, rows, 0))
    hit = np.nonzero(ok & (rows - start + 1 >= rule.stable))[0]
    return int(hit[0]) if len(hit) else None


def goal_outcome(rule, po, pd, travel, obj, direction, hand=None, objects=None, shown=None):
    """(decided row or None, object right, direction right) of the rule on one episode's
    calibrated probabilities ``po`` (n, N), ``pd`` (n, 2); undecided: the last frame's
    arg-max is the goal (as the supervisor's Late fallback)."""
    oi, di = po.argmax(1), pd.argmax(1)
    if isinstance(rule, CalibratedGoalRule):
        from tradedctl.intent.setmodel import goal_evidence
        if shown is None and hand is not None:
            shown = goal_evidence(hand, objects, oi, di)
        j = first_fire(rule, po, pd, travel, shown)
    else:
        j = rule.first(list(zip(oi.tolist(), di.tolist())))
    k = len(po) - 1 if j is None else j
    return j, bool(oi[k] == obj), bool(di[k] == direction)


def choose_rule(items, min_frames=90, min_travel=0.05, direction_gate=True, p_objects=(0.6, 0.7, 0.8, 0.85, 0.9, 0.95),
                p_directions=(0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.98), stables=(18, 36, 54, 72)):
    """Thresholds of the calibrated rule from validation ``items``: (po, pd, travel,
    obj, direction, index, n_frames, hand features, object features[, object heights[, the
    network's own arg-max object per frame, with a goal geometry]]) per episode. The goal counts as right when it
    was decided before the end with the right object and direction. Returns
    (the rule's dict, its validation both-right %, decided %, mean decision fraction)."""
    from tradedctl.intent.setmodel import goal_evidence
    shown = [goal_evidence(it[7], it[8], it[0].argmax(1), it[1].argmax(1), heights=it[9] if len(it) > 9 else None,
                           net_obj=it[10] if len(it) > 10 else None) for it in items]   # rule-independent
    best = []
    for po_t, pd_t, st in itertools.product(p_objects, p_directions, stables):
        rule = CalibratedGoalRule(st, po_t, pd_t, min_frames, min_travel, direction_gate)
        right, decided, frac = [], [], []
        for (po, pd, tr, obj, d, index, n_frames, hand, objects, *_), sh in zip(items, shown):
            j, ok_o, ok_d = goal_outcome(rule, po, pd, tr, obj, d, hand, objects, sh)
            decided.append(j is not None)
            right.append(j is not None and ok_o and ok_d)
            frac.append(index[j] / (n_frames - 1) if j is not None else 1.0)
        best.append((100 * np.mean(right), 100 * np.mean(decided), float(np.mean(frac)), rule.to_dict()))
    top = max(b[0] for b in best)
    ok = [b for b in best if b[0] >= top - 0.5]
    b = min(ok, key=lambda b: b[2])
    return b[3], b[0], b[1], b[2]
