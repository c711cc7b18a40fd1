"""The naive baseline: IK to the goal + straight joint interpolation.

The same grasp candidates and IK as the planner, the candidate whose
pre-grasp IK is nearest the start in joint space, then the path
q_start -> q_pre (straight in joint space) -> the IK approach waypoints,
timed by the same toppra. No collision avoidance at all: it shows what the
optimisation buys.
"""
from __future__ import annotations

import time

import numpy as np

from tradedctl.planning import grasps as grasp_lib
from tradedctl.planning.kinematics import solve_ik_batch
from tradedctl.planning.planner import GraspPlanner, PlanResult
from tradedctl.planning.timing import time_path


def plan_naive(planner: GraspPlanner, q_start, object_poses_base, target, direction) -> PlanResult:
    t0 = time.perf_counter()
    err = planner.validate(q_start, object_poses_base, target, direction, "grasp")
    if err:
        return planner.fail(err, t0)
    q0 = np.asarray(q_start, dtype=float)
    cands = grasp_lib.grasp_candidates(target, object_poses_base[target], direction)
    kin = planner.kin
    q_pre, ok, _ = solve_ik_batch(kin, np.array([c.T_pre for c in cands]),
                                  np.broadcast_to(q0, (len(cands), 7)), iters=60)
    q_g, ok_g, _ = solve_ik_batch(kin, np.array([c.T_grasp for c in cands]), q_pre, iters=40)
    ok &= ok_g & (np.abs(q_g - q_pre).max(axis=1) < 0.5)
    if not ok.any():
        return planner.fail("goal unreachable: no IK solution", t0)
    i = int(np.argmin(np.where(ok, np.sum((q_pre - q0) ** 2, axis=1), np.inf)))
    n1 = planner.cfg.steps - planner.cfg.approach_steps
    s = np.linspace(0, 1, n1 + 1)[:, None]
    path = np.vstack([q0 + s * (q_pre[i] - q0),
                      q_pre[i] + np.linspace(0, 1, planner.cfg.approach_steps + 1)[1:, None] * (q_g[i] - q_pre[i])])
    try:
        traj = time_path(path, planner.cfg.arm)
    except ValueError as e:
        return planner.fail(f"timing failed: {e}", t0)
    return PlanResult(True, f"naive {cands[i].label}", traj.times, traj.positions,
                      list(planner.joint_names), time.perf_counter() - t0, float("nan"), path,
                      traj.velocities, traj.duration, cands[i].label, cands[i].T_grasp, n1)
