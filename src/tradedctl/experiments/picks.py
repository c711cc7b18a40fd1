"""Physical pick benchmark: ``python -m tradedctl.experiments.picks [--seed N] [--scenes 30] [--quick]``.

What the traded-control episode (``control/episode.py``) does for each
decided goal, without perception and intent: seeded scenes of 3 random
catalogue objects (``World.set_scene``), every object x direction in turn
(the scene reset before each pick, the arm at the sim's start pose), the
planner given the ground-truth poses plus tracker-like noise (a few mm in
position, a few degrees of tilt and yaw), then grasp plan -> execute ->
close -> retrieve plan (lift, drop-off off the table) -> execute; lifted
when the object origin ends > 8 cm above the table top (the episode's
rule). Prints the lifted rate per object x direction and the failure
reasons; ``RESULT lifted=... n=...``.
"""
from __future__ import annotations

import argparse
import json
import re
import os
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

#: Tracker-like pose noise: position sigma (m), tilt sigma (rad), yaw sigma (rad).
POS_SIGMA = 0.004
TILT_SIGMA = np.deg2rad(2.0)
YAW_SIGMA = np.deg2rad(3.0)


def noisy_pose(T, rng, pos_sigma=POS_SIGMA, tilt_sigma=TILT_SIGMA, yaw_sigma=YAW_SIGMA):
    from tradedctl.geometry import make_pose
    from scipy.spatial.transform import Rotation
    rv = np.array([rng.normal(0, tilt_sigma), rng.normal(0, tilt_sigma), rng.normal(0, yaw_sigma)])
    R = Rotation.from_rotvec(rv).as_matrix() @ T[:3, :3]
    return make_pose(R, T[:3, 3] + rng.normal(0, pos_sigma, 3))


def run_pick(world, planner, names, scene_seed, target, direction, rng, noise=None):
    """One pick; returns (lifted, stage, message)."""
    from tradedctl.control.episode import LIFTED_HEIGHT
    from tradedctl.scene import baxter
    from tradedctl.scene.workspace import TABLE_TOP_Z
    arm = "right"
    jn = baxter.arm_joint_names(arm)
    world.reset_robot(arm)
    truth = world.set_scene(names, seed=scene_seed)
    poses = {n: noisy_pose(T, rng, **(noise or {})) for n, T in truth.items()}
    q = world.joint_positions()
    plan = planner.plan(np.array([q[n] for n in jn]), poses, target, direction, "grasp")
    if not plan.success:
        return False, "grasp plan", plan.message
    ok, msg = world.execute_trajectory(plan.joint_names, plan.times, plan.positions)
    if not ok:
        return False, "grasp exec", msg
    ok, msg = world.set_gripper(arm, closed=True)
    held = world.held_object(arm)
    q = world.joint_positions()
    ret = planner.plan(np.array([q[n] for n in jn]), poses, target, direction, "retrieve")
    if not ret.success:
        world.set_gripper(arm, closed=False)
        return False, "retrieve plan", ret.message
    ok, msg = world.execute_trajectory(ret.joint_names, ret.times, ret.positions)
    T = world.object_poses().get(target)
    lifted = bool(ok and T is not None and T[2, 3] > TABLE_TOP_Z + LIFTED_HEIGHT)
    world.set_gripper(arm, closed=False)
    if lifted:
        return True, "ok", ""
    if not ok:
        return False, "retrieve exec", msg
    return False, "not lifted", f"held={held} z={T[2, 3] - TABLE_TOP_Z:.3f}" if T is not None else "gone"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenes", type=int, default=30)
    ap.add_argument("--quick", action="store_true", help="6 scenes")
    ap.add_argument("--objects", default="", help="comma list: only picks of these targets")
    ap.add_argument("--directions", default="top,right")
    ap.add_argument("--pos-sigma", type=float, default=POS_SIGMA, help="m, perceived-pose noise")
    ap.add_argument("--tilt-deg", type=float, default=np.rad2deg(TILT_SIGMA), help="deg, tilt noise sigma")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="planner config override (YAML value), e.g. dropoff_min_height=-9")
    ap.add_argument("--out", default="results/picks")
    a = ap.parse_args(argv)
    import torch
    torch.set_num_threads(1)
    from tqdm import tqdm

    from tradedctl.control.episode import DROPOFF_POSITION
    from tradedctl.planning.planner import GraspPlanner
    from tradedctl.scene.catalogue import OBJECT_NAMES
    from tradedctl.sim.world import World

    n_scenes = 6 if a.quick else a.scenes
    only = set(filter(None, a.objects.split(",")))
    dirs = a.directions.split(",")
    rng = np.random.default_rng(a.seed)
    jobs = []
    for s in range(n_scenes):
        names = sorted(rng.choice(OBJECT_NAMES, 3, replace=False).tolist())
        for t in names:
            if only and t not in only:
                continue
            for d in dirs:
                jobs.append((names, a.seed * 1000 + s, t, d))
    import yaml
    cfg = {"dropoff_position": DROPOFF_POSITION}
    for kv in a.set:
        k, v = kv.split("=", 1)
        cfg[k] = yaml.safe_load(v)
    planner = GraspPlanner(cfg)
    noise = dict(pos_sigma=a.pos_sigma, tilt_sigma=np.deg2rad(a.tilt_deg), yaw_sigma=YAW_SIGMA)
    world = World(seed=a.seed, noise=False)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    by = defaultdict(list)
    reasons = Counter()
    for names, ss, t, d in tqdm(jobs, desc="picks"):
        try:
            lifted, stage, msg = run_pick(world, planner, names, ss, t, d, rng, noise)
        except ValueError as e:   # unplaceable scene
            lifted, stage, msg = False, "scene", str(e)
            continue
        by[(t, d)].append(lifted)
        if not lifted:
            reasons[f"{t}/{d} {stage}: " + re.sub(r"-?\d+(\.\d+)?", "#", msg)[:110]] += 1
        rows.append(dict(scene=ss, objects=names, target=t, direction=d, lifted=lifted, stage=stage,
                         message=msg))
    world.close()
    (out / "picks.json").write_text(json.dumps(rows, indent=1))
    print(f"{'object':10s} {'dir':6s} {'lifted':>8s} {'n':>4s}")
    print(f"{'paper':10s} {'-':6s} {'n/r':>8s} {'-':>4s}   (the paper reports no pick success rate)")
    for (t, d), v in sorted(by.items()):
        print(f"{t:10s} {d:6s} {100 * np.mean(v):7.1f}% {len(v):4d}")
    print("failures:")
    for r, c in reasons.most_common():
        print(f"  {c:3d}  {r}")
    _plot(by, out / "picks.png")
    allv = [x for v in by.values() for x in v]
    rate = 100 * float(np.mean(allv)) if allv else float("nan")
    per_dir = " ".join(f"lifted_{d}={100 * np.mean([x for (t, dd), v in by.items() if dd == d for x in v]):.1f}"
                       for d in dirs if any(dd == d for _, dd in by))
    print(f"RESULT lifted={rate:.1f} {per_dir} n={len(allv)}")


def _plot(by, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    keys = sorted(by)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.bar(range(len(keys)), [100 * np.mean(by[k]) for k in keys],
           color=["tab:blue" if d == "top" else "tab:orange" for _, d in keys])
    ax.set_xticks(range(len(keys)), [f"{t}\n{d} ({len(by[(t, d)])})" for t, d in keys], fontsize=7)
    ax.set_ylabel("lifted (%)")
    ax.set_ylim(0, 105)
    ax.set_title("picks lifted per object x direction")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
