"""Grasp candidate ranking: IK of every candidate's pre-grasp from three
seeds, a collision screen, the approach line solved step by step, and the
survivors sorted by joint distance from the start."""
from __future__ import annotations

import numpy as np

from tradedctl.planning.kinematics import solve_ik_batch
from tradedctl.planning.margins import violating
from tradedctl.scene import baxter


def line(T_a, T_b, n):
    """n+1 poses from T_a to T_b (orientation of T_b; positions on the line)."""
    out = []
    for i in range(n + 1):
        P = T_b.copy()
        P[:3, 3] = T_a[:3, 3] + (i / n) * (T_b[:3, 3] - T_a[:3, 3])
        out.append(P)
    return out


def rank_candidates(kin, model, cfg, dist_tol: float, rest, q0, cands, target_index):
    """[(candidate, q_pre, approach waypoints (A, 7))] sorted by joint distance."""
    if not cands:
        return []
    Tp = np.array([c.T_pre for c in cands])
    M = len(cands)
    seeds = [q0, rest, baxter.named_pose("untuck", cfg.arm)]
    q_pre, ok, _ = solve_ik_batch(kin, np.concatenate([Tp] * len(seeds)),
                                  np.concatenate([np.broadcast_to(s_, (M, 7)) for s_ in seeds]),
                                  iters=40)
    # collision screen of the pre-grasp solutions (every body, every obstacle)
    okk = np.nonzero(ok)[0]
    if len(okk):
        ok[okk[violating(model, cfg, dist_tol, q_pre[okk])]] = False
    best = {}
    for k in np.nonzero(ok)[0]:
        i = int(k % M)
        cost = float(np.sum((q_pre[k] - q0) ** 2))
        if i not in best or cost < best[i][0]:
            best[i] = (cost, q_pre[k])
    if not best:
        return []
    idx = sorted(best, key=lambda i: best[i][0])[:max(2 * cfg.max_candidates, 6)]
    A = cfg.approach_steps
    # approach: IK along the line, the best candidates at once, step by step
    lines = [line(cands[i].T_pre, cands[i].T_grasp, A) for i in idx]
    q_cur = np.array([best[i][1] for i in idx])
    ok_all = np.ones(len(idx), dtype=bool)
    appr = []
    for j in range(1, A + 1):
        q_cur, okj, _ = solve_ik_batch(kin, np.array([l_[j] for l_ in lines]), q_cur, iters=30)
        ok_all &= okj
        appr.append(q_cur.copy())
    appr = np.stack(appr, axis=1)   # (C, A, 7)
    # collision screen at the pre-grasp and the grasp (fingers may touch the target at the grasp)
    fingers = np.array([b.is_finger for b in model.bodies])
    out = []
    cand_ids = [k for k, i in enumerate(idx) if ok_all[k]]
    if not cand_ids:
        return []
    bad = set(int(n) for n in violating(model, cfg, dist_tol, appr[cand_ids, -1],
                                        skip=lambda n, b, o: o == target_index and fingers[b]))
    for k, cid in enumerate(cand_ids):
        if k in bad:
            continue
        i = idx[cid]
        jump = np.abs(np.diff(np.vstack([best[i][1], appr[cid]]), axis=0)).max()
        if jump > 0.5:   # a wrist flip inside the approach: not a straight line
            continue
        out.append((best[i][0], cands[i], best[i][1], appr[cid]))
    out.sort(key=lambda r: r[0])
    return [(c_, qp, ap) for _, c_, qp, ap in out]
