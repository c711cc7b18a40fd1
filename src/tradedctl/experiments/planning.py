"""Planner benchmark: ``python -m tradedctl.experiments.planning [--seed N] [--queries 200]``.

Seeded random tabletop queries: 3-7 catalogue objects placed by the sim's
own scene sampler (``scene.scenes.place``, what ``World.set_scene`` and the
teleoperation task use) and settled in the sim, a random target and
direction, the right arm starting at the sim's start pose (``ready``).
Queries whose goal has no obstacle-free IK solution for any grasp candidate
are dropped and counted (with the reason). On the kept queries: our
planner (SQP on OSQP + fcl + toppra) and the naive baseline (IK + straight
joint interpolation), each trajectory checked independently in pybullet
(``planning/check.py``: the sim's own collision shapes, <= 1 cm joint-space
steps, any contact = failure). After each successful grasp the retrieve
motion (lift + drop-off, holding the target) is planned and checked too.
KOMO (PyPI ``robotic`` 0.4.2, ``planning/komo.py``) runs on the same
queries with Baxter's right arm built in rai, from the same grasp pose and
IK start as ours (its time is problem set-up + solve, without that IK);
``--no-komo`` or a missing package skips it.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _pct(a):
    return 100.0 * float(np.mean(a)) if len(a) else float("nan")


def _q(a, p):
    return float(np.percentile(a, p)) if len(a) else float("nan")


def sample_queries(n, seed, planner, quick=False):
    """Yield (index, names, scene seed, target, direction) with reachability screening."""
    from tradedctl.scene.catalogue import OBJECT_NAMES
    rng = np.random.default_rng(seed)
    i = 0
    while True:
        k = int(rng.integers(3, 8))
        names = list(rng.choice(OBJECT_NAMES, size=k, replace=False))
        target = str(rng.choice(names))
        direction = str(rng.choice(["top", "right"]))
        yield i, names, int(rng.integers(0, 2 ** 31 - 1)), target, direction
        i += 1


def reachable(planner, q0, poses, target, direction):
    """Obstacle-free IK check of the grasp candidates: (ok, reason)."""
    from tradedctl.planning import grasps as grasp_lib
    from tradedctl.planning.kinematics import solve_ik_batch
    cands = grasp_lib.grasp_candidates(target, poses[target], direction)
    kin = planner.kin
    Tp = np.array([c.T_pre for c in cands])
    ok = np.zeros(len(cands), dtype=bool)
    qp = np.zeros((len(cands), 7))
    for seed_q in (q0, planner.rest):
        q, o, _ = solve_ik_batch(kin, Tp, np.broadcast_to(seed_q, (len(cands), 7)), iters=80)
        qp[o & ~ok] = q[o & ~ok]
        ok |= o
    if not ok.any():
        return False, "pre-grasp"
    q_g, ok_g, _ = solve_ik_batch(kin, np.array([c.T_grasp for c in cands]), qp, iters=60)
    if not (ok & ok_g).any():
        return False, "grasp"
    return True, ""


def run_komo(komo, planner, checker, q0, poses, target, direction):
    """KOMO on one query from our best grasp candidate and its IK; checked like ours."""
    from tradedctl.planning import grasps as grasp_lib
    from tradedctl.planning.collision import object_obstacle, robot_fixed_obstacles, table_obstacle
    from tradedctl.planning.timing import time_path
    from tradedctl.planning.margins import obstacle_index
    from tradedctl.planning.ranking import rank_candidates
    out = dict(komo_planned=False, komo_success=False, komo_contact_free=False, komo_time=float("nan"))
    planner.model.clear_held()
    obst = [table_obstacle()] + [object_obstacle(n, T) for n, T in poses.items()] + \
        robot_fixed_obstacles(planner.cfg.arm)
    planner.model.set_obstacles(obst)
    ranked = rank_candidates(planner.kin, planner.model, planner.cfg, planner.opt.opt.dist_tol, planner.rest, q0,
                             grasp_lib.grasp_candidates(target, poses[target], direction),
                             obstacle_index(planner.model, target))
    if not ranked:
        out["komo_message"] = "no collision-free IK for its start"
        return out
    cand, q_pre, appr = ranked[0]
    try:
        c0 = time.process_time()
        ok, path, dt, msg = komo.plan(q0, poses, target, cand.T_pre, cand.T_grasp, q_pre, appr[-1])
        out["komo_cpu"] = time.process_time() - c0
    except Exception as e:
        out["komo_message"] = f"KOMO error: {e}"
        return out
    out["komo_time"] = dt
    out["komo_message"] = msg
    out["komo_planned"] = bool(ok)
    if ok:
        try:
            tr = time_path(np.vstack([q0, path]), planner.cfg.arm)
        except ValueError as e:
            out["komo_message"] = f"toppra: {e}"
            out["komo_planned"] = False
            return out
        okc, _, what, dmin = checker.check(tr.positions, target, cand.T_grasp)
        out.update(komo_contact_free=okc, komo_contact=what, komo_duration=tr.duration,
                   komo_clearance_pb=dmin, komo_success=bool(okc))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description="planner benchmark (ours / naive / KOMO)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("results/planning"))
    ap.add_argument("--quick", action="store_true", help="20 queries")
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--no-retrieve", action="store_true")
    ap.add_argument("--no-komo", action="store_true")
    a = ap.parse_args(argv)
    try:
        import torch
        torch.set_num_threads(1)
    except Exception:
        pass
    from tqdm import tqdm

    from tradedctl.planning.check import PybulletChecker
    from tradedctl.planning.naive import plan_naive
    from tradedctl.planning.planner import GraspPlanner
    from tradedctl.scene import baxter
    from tradedctl.scene.scenes import place
    from tradedctl.sim.world import START_POSE, World

    n_q = 20 if a.quick else a.queries
    a.out.mkdir(parents=True, exist_ok=True)
    planner = GraspPlanner()
    world = World(seed=a.seed)
    checker = PybulletChecker(world)
    q0 = baxter.named_pose(START_POSE, "right")
    komo = None
    komo_note = "robotic not installed (pip install robotic==0.4.2)"
    if not a.no_komo:
        from tradedctl.planning import komo as komo_mod
        if komo_mod.available():
            komo = komo_mod.KomoBaxter(planner.kin)
    else:
        komo_note = "skipped (--no-komo)"
    rows = []
    dropped = {"unplaceable": 0, "pre-grasp": 0, "grasp": 0}
    gen = sample_queries(n_q, a.seed, planner)
    bar = tqdm(total=n_q, desc="planning queries")
    while len(rows) < n_q:
        i, names, sseed, target, direction = next(gen)
        try:
            poses = place(names, sseed)
        except ValueError:
            dropped["unplaceable"] += 1
            continue
        poses = checker.set_scene(poses)
        ok, why = reachable(planner, q0, poses, target, direction)
        if not ok:
            dropped[why] += 1
            continue
        world.set_joint_positions(dict(zip(planner.joint_names, q0)))
        row = dict(query=len(rows), n_objects=len(names), objects=" ".join(names), target=target,
                   direction=direction, scene_seed=sseed)
        for tag, fn in (("ours", lambda: planner.plan(q0, poses, target, direction, "grasp")),
                        ("naive", lambda: plan_naive(planner, q0, poses, target, direction))):
            c0 = time.process_time()
            r = fn()
            row[f"{tag}_cpu"] = time.process_time() - c0
            row[f"{tag}_planned"] = r.success
            row[f"{tag}_time"] = r.planning_time
            row[f"{tag}_message"] = r.message
            if r.success:
                okc, ns, what, dmin = checker.check(r.positions, target, r.T_grasp)
                row[f"{tag}_contact_free"] = okc
                row[f"{tag}_contact"] = what
                row[f"{tag}_duration"] = r.duration
                row[f"{tag}_clearance_fcl"] = r.min_clearance
                row[f"{tag}_clearance_pb"] = dmin
                row[f"{tag}_samples"] = ns
            else:
                row[f"{tag}_contact_free"] = False
            row[f"{tag}_success"] = bool(r.success and row[f"{tag}_contact_free"])
            if tag == "ours" and r.success and not a.no_retrieve:
                q_end = r.positions[-1]
                rr = planner.plan(q_end, poses, target, direction, "retrieve")
                row["retrieve_planned"] = rr.success
                row["retrieve_time"] = rr.planning_time
                row["retrieve_message"] = rr.message
                okr = False
                if rr.success:
                    okr, _, what, _ = checker.check(rr.positions, None, None, held=target)
                    row["retrieve_contact"] = what
                row["retrieve_success"] = bool(rr.success and okr)
        if komo is not None:
            row.update(run_komo(komo, planner, checker, q0, poses, target, direction))
        rows.append(row)
        bar.update(1)
        post = {t: f"{_pct([r[t + '_success'] for r in rows]):.0f}%" for t in ("ours", "naive", "komo")
                if t + "_success" in row}
        bar.set_postfix(**post)
    bar.close()

    # --- summary ------------------------------------------------------
    def summary(tag):
        if f"{tag}_planned" not in rows[0]:        # not run (--no-komo, or KOMO missing)
            return None
        succ = [r[f"{tag}_success"] for r in rows]
        planned = [r[f"{tag}_planned"] for r in rows]
        contact = [r[f"{tag}_planned"] and not r[f"{tag}_contact_free"] for r in rows]
        t = np.array([r[f"{tag}_time"] for r in rows if np.isfinite(r.get(f"{tag}_time", np.nan))])
        dur = np.array([r[f"{tag}_duration"] for r in rows if f"{tag}_duration" in r])
        clr = np.array([r.get(f"{tag}_clearance_pb", np.nan) for r in rows if r[f"{tag}_success"]])
        clf = np.array([r.get(f"{tag}_clearance_fcl", np.nan) for r in rows if r[f"{tag}_success"]])
        cpu = np.array([r[f"{tag}_cpu"] for r in rows if np.isfinite(r.get(f"{tag}_cpu", np.nan))])
        return dict(success=_pct(succ), planned=_pct(planned), contacts=int(np.sum(contact)),
                    median=_q(t, 50), median_cpu=_q(cpu, 50), p90_cpu=_q(cpu, 90), p90=_q(t, 90), max=float(t.max()) if len(t) else float("nan"),
                    duration=_q(dur, 50), clearance=float(np.nanmin(clr)) if len(clr) else float("nan"),
                    clearance_fcl=float(np.nanmin(clf)) if len(clf) and not np.all(np.isnan(clf)) else float("nan"))

    S = {t: summary(t) for t in ("ours", "naive", "komo")}
    ret = [r["retrieve_success"] for r in rows if "retrieve_success" in r]
    ret_t = np.array([r["retrieve_time"] for r in rows if r.get("retrieve_planned")])
    n_drop = dropped["pre-grasp"] + dropped["grasp"]
    print()
    print(f"planning benchmark: {len(rows)} queries (seed {a.seed}); dropped as kinematically "
          f"unreachable (obstacle-free IK): {n_drop} (no IK for the pre-grasp: {dropped['pre-grasp']}, "
          f"for the grasp: {dropped['grasp']}); unplaceable scenes skipped: {dropped['unplaceable']}")
    hdr = f"{'planner':28s} {'success%':>8s} {'planned%':>8s} {'contacts':>8s} {'median s':>8s} " \
          f"{'p90 s':>7s} {'max s':>7s} {'dur s':>6s} {'min clr m':>9s} {'cpu med s':>9s} {'cpu p90 s':>9s}"
    print(hdr)
    print(f"{'paper (KOMO in RAI)':28s} {'n/r':>8s} {'n/r':>8s} {'n/r':>8s} {'n/r':>8s} {'n/r':>7s} "
          f"{'n/r':>7s} {'n/r':>6s} {'n/r':>9s}")
    print(f"{'ref. KOMO Baxter top (sec7)':28s} {78.6:8.1f} {'':>8s} {0:8d} {0.11:8.3f} {'':>7s} {'':>7s} "
          f"{'':>6s} {'':>9s}")
    print(f"{'ref. KOMO Baxter side (sec7)':28s} {0.0:8.1f} {'':>8s} {'':>8s} {'':>8s} {'':>7s} {'':>7s} "
          f"{'':>6s} {'':>9s}")
    for tag, label in (("ours", "ours (SQP/OSQP+fcl+toppra)"), ("naive", "naive (IK + joint interp.)"),
                       ("komo", "KOMO (robotic 0.4.2)")):
        s = S[tag]
        if s is None:
            print(f"{label:28s} not run: {komo_note}")
            continue
        print(f"{label:28s} {s['success']:8.1f} {s['planned']:8.1f} {s['contacts']:8d} {s['median']:8.3f} "
              f"{s['p90']:7.3f} {s['max']:7.3f} {s['duration']:6.2f} {s['clearance']:9.4f} "
              f"{s['median_cpu']:9.3f} {s['p90_cpu']:9.3f}")
    if ret:
        print(f"retrieve after our grasps: {_pct(ret):.1f}% contact-free success of {len(ret)}, "
              f"median {_q(ret_t, 50):.3f} s")
    for d in ("top", "right"):
        sub = [r["ours_success"] for r in rows if r["direction"] == d]
        print(f"  ours {d:5s}: {_pct(sub):.1f}% of {len(sub)}")
    fails = [r for r in rows if not r["ours_success"]]
    for r in fails[:10]:
        print(f"  ours failed q{r['query']} {r['target']}/{r['direction']}: "
              f"{r['ours_message'] if not r['ours_planned'] else r.get('ours_contact', '')}")
    print("note: 'ref.' rows are the reference's own KOMO-on-Baxter measurement "
          "(baxter-planning-intent.md sec. 7, 50 queries, not these); the paper reports no planner figures "
          "(n/r). KOMO times here exclude the IK start it is given; ours include IK, SQP, toppra and "
          "the clearance check. Wall times depend on the machine's load (shared cores); 'cpu' is the "
          "process CPU time of the call (OMP_NUM_THREADS=1).")

    with open(a.out / "queries.csv", "w", newline="") as f:
        keys = sorted({k for r in rows for k in r})
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    (a.out / "summary.json").write_text(json.dumps(dict(S=S, dropped=dropped), indent=1))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for tag in [t for t in ("ours", "naive", "komo") if S[t] is not None]:
            t = [r[f"{tag}_time"] for r in rows if np.isfinite(r.get(f"{tag}_time", np.nan))]
            ax[0].hist(t, bins=30, alpha=0.6, label=tag)
            c = [r.get(f"{tag}_clearance_pb", np.nan) for r in rows if r.get(f"{tag}_planned")]
            ax[1].hist(np.clip(np.array(c, dtype=float), -0.01, 0.05), bins=30, alpha=0.6, label=tag)
        ax[0].set_xlabel("planning time (s)")
        ax[1].set_xlabel("min clearance in pybullet (m, clipped at 5 cm)")
        for x in ax:
            x.legend()
        fig.tight_layout()
        fig.savefig(a.out / "planning.png", dpi=100)
    except Exception as e:  # plots are a bonus
        print(f"plot failed: {e}")
    s = S["ours"]
    k = S["komo"] or dict(success=float("nan"), median=float("nan"))
    print(f"RESULT success_rate={s['success']:.1f} median_s={s['median']:.4f} p90_s={s['p90']:.4f} "
          f"max_s={s['max']:.4f} median_cpu_s={s['median_cpu']:.4f} min_clearance={s['clearance']:.4f} queries={len(rows)} "
          f"contacts={s['contacts']} duration_s={s['duration']:.3f} dropped_unreachable={n_drop} "
          f"naive_success_rate={S['naive']['success']:.1f} naive_median_s={S['naive']['median']:.4f} "
          f"retrieve_success_rate={_pct(ret) if ret else float('nan'):.1f} "
          f"komo_success_rate={k['success']:.1f} komo_median_s={k['median']:.4f} "
          f"komo_median_cpu_s={k.get('median_cpu', float('nan')):.4f}")


if __name__ == "__main__":
    main()
