"""Grasp candidate ranking: IK of every candidate's pre-grasp from three
seeds, a collision screen, the approach line solved step by step from each
distinct pre-grasp arm, and the survivors sorted by joint distance from the start."""
from __future__ import annotations

import numpy as np

from tradedctl.planning.kinematics import solve_ik_batch
from tradedctl.planning.margins import violating
from tradedctl.scene import baxter

SAME_ARM = 0.05     # rad: two IK solutions closer than this in every joint are one arm


def line(T_a, T_b, n):
    """n+1 poses from T_a to T_b (orientation of T_b; positions on the line)."""
    out = []
    for i in range(n + 1):
        P = T_b.copy()
        P[:3, 3] = T_a[:3, 3] + (i / n) * (T_b[:3, 3] - T_a[:3, 3])
        out.append(P)
    return out


def rank_candidates(kin, model, cfg, dist_tol: float, rest, q0, cands, target_index):
    """[(candidate, q_pre, approach waypoints (A, 7))] sorted by joint distance.

    A candidate keeps every distinct collision-free pre-grasp solution (one per seed at
    most) into the approach screen, nearest first, and is kept with the nearest one whose
    approach is clear: the nearest pre-grasp can be an elbow-up arm whose straight descent
    grazes the object, while another seed's arm descends cleanly to the same grasp."""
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
    sols = {}                   # candidate -> [(cost, q_pre)], nearest first, distinct arms
    for k in np.nonzero(ok)[0]:
        sols.setdefault(int(k % M), []).append((float(np.sum((q_pre[k] - q0) ** 2)), q_pre[k]))
    for i, lst in sols.items():
        lst.sort(key=lambda r: r[0])
        sols[i] = [r for j, r in enumerate(lst)
                   if all(np.abs(r[1] - o[1]).max() > SAME_ARM for o in lst[:j])]
    if not sols:
        return []
    idx = sorted(sols, key=lambda i: sols[i][0][0])[:max(2 * cfg.max_candidates, 6)]
    rows = [(i, cost, q) for i in idx for cost, q in sols[i]]
    A = cfg.approach_steps
    # approach: IK along the line, every row at once, step by step
    lines = [line(cands[i].T_pre, cands[i].T_grasp, A) for i, _, _ in rows]
    q_cur = np.array([q for _, _, q in rows])
    ok_all = np.ones(len(rows), dtype=bool)
    appr = []
    for j in range(1, A + 1):
        q_cur, okj, _ = solve_ik_batch(kin, np.array([l_[j] for l_ in lines]), q_cur, iters=30)
        ok_all &= okj
        appr.append(q_cur.copy())
    appr = np.stack(appr, axis=1)   # (rows, A, 7)
    # collision screen at the pre-grasp and the grasp (fingers may touch the target at the grasp)
    fingers = np.array([b.is_finger for b in model.bodies])
    row_ids = [r for r in range(len(rows)) if ok_all[r]]
    if not row_ids:
        return []
    bad = set(int(n) for n in violating(model, cfg, dist_tol, appr[row_ids, -1],
                                        skip=lambda n, b, o: o == target_index and fingers[b]))
    out = {}
    for k, r in enumerate(row_ids):
        i, cost, qp = rows[r]
        if k in bad or i in out:    # rows of a candidate come nearest first
            continue
        jump = np.abs(np.diff(np.vstack([qp, appr[r]]), axis=0)).max()
        if jump > 0.5:   # a wrist flip inside the approach: not a straight line
            continue
        out[i] = (cost, cands[i], qp, appr[r])
    return [(c_, qp, ap) for _, c_, qp, ap in sorted(out.values(), key=lambda r: r[0])]
