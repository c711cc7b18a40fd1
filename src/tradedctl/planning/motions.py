"""The motion builders: a grasp (free motion to the pre-grasp, then a straight
approach) and a retrieve (straight lift, then a free motion to the drop-off),
each an SQP over ``cfg.steps`` waypoints, timed by toppra; and the result
assembly. ``p`` is the ``GraspPlanner`` whose parts (kinematics, collision
model, optimiser, configuration) they use; obstacles are referred to by name.
"""
from __future__ import annotations

import time

import numpy as np

from tradedctl.geometry import invert, make_pose, rot_z, transform_points
from tradedctl.planning import grasps as grasp_lib
from tradedctl.planning.collision import (held_body, object_hull, object_obstacle, robot_fixed_obstacles,
                                         table_obstacle)
from tradedctl.planning.config import PlanResult, failed
from tradedctl.planning.kinematics import solve_ik_batch
from tradedctl.planning.margins import clearance, escape_skip, margin_fn, obstacle_index, start_collision
from tradedctl.planning.optimizer import Goal
from tradedctl.planning.ranking import line, rank_candidates
from tradedctl.planning.timing import time_path
from tradedctl.scene import workspace


def plan_grasp(p, q0, poses, target, direction, t0):
    cfg = p.cfg
    p.model.clear_held()
    obstacles = [table_obstacle()] + [object_obstacle(n, T) for n, T in poses.items()] + \
        robot_fixed_obstacles(cfg.arm)
    p.model.set_obstacles(obstacles)
    ti = obstacle_index(p.model, target)
    err, escape = start_collision(p.model, q0, escapable=(target,))
    if err:
        return failed(err, t0, p.joint_names)
    cands = grasp_lib.grasp_candidates(target, poses[target], direction)
    timing = {}
    ts = time.perf_counter()
    ranked = rank_candidates(p.kin, p.model, cfg, p.opt.opt.dist_tol, p.rest, q0, cands, ti)
    timing["ik"] = time.perf_counter() - ts
    if not ranked:
        return failed(f"goal unreachable: no collision-free IK solution for any of the "
                      f"{len(cands)} {direction} grasp poses of {target}", t0, p.joint_names, timing=timing)
    T, A = cfg.steps, cfg.approach_steps
    k_pre = T - A
    fingers = np.array([b.is_finger for b in p.model.bodies])
    mfn = margin_fn(p.model, cfg)

    def skip(step_mid, b, o):
        step, mid = step_mid
        return o == ti and fingers[b] and (step > k_pre or (step == k_pre and not mid))

    last = None
    for cand, q_pre, q_approach in ranked[:cfg.max_candidates]:
        # initial path: joint interpolation to q_pre, then the IK approach
        s = np.linspace(0, 1, k_pre + 1)[1:, None]
        s = 0.5 - 0.5 * np.cos(np.pi * s)
        X0 = np.vstack([q0 + s * (q_pre - q0), q_approach])
        goals = [Goal(k_pre + i, P) for i, P in enumerate(line(cand.T_pre, cand.T_grasp, A))]
        ts = time.perf_counter()
        res = p.opt.solve(q0, X0, goals, q_rest=q0, skip_fn=escape_skip(escape, skip), margin_fn=mfn)
        timing["sqp"] = timing.get("sqp", 0.0) + time.perf_counter() - ts
        last = res
        if res.success:
            return finish(p, res, t0, timing, exclude=(target,), label=cand.label, T_grasp=cand.T_grasp,
                          approach_start=k_pre, skip=lambda n, b, o: o == ti and fingers[b])
    return failed(f"no collision-free path found ({min(len(ranked), cfg.max_candidates)} "
                  f"grasp candidates tried); last: {last.message}", t0, p.joint_names, timing=timing)


def plan_retrieve(p, q0, poses, target, t0):
    cfg = p.cfg
    T_tcp = p.kin.fk(q0)
    p.model.clear_held()
    others = [object_obstacle(n, T) for n, T in poses.items() if n != target]
    p.model.set_obstacles([table_obstacle()] + others + robot_fixed_obstacles(cfg.arm))
    table = obstacle_index(p.model, "table")
    # the fingers closed on the target may graze a neighbour's estimate (a tracker a few mm
    # off, or objects that touch): shallowly inside one, they escape over the straight lift
    err, escape = start_collision(p.model, q0, escapable=tuple(n for n in poses if n != target))
    if err:
        return failed(err, t0, p.joint_names)
    # the held object cannot start inside the table: a tracker whose estimate the closed
    # fingers pushed lower (they hide the object) is corrected upward, or the lift starts
    # with the held hull in the table and fails as "right_gripper within -x cm of table"
    v_obj, _ = object_hull(target)

    def lowest(T_obj):          # the held hull's lowest point (base z) with the object at T_obj
        return float(transform_points(T_obj, v_obj)[:, 2].min())
    T_held = poses[target].copy()
    T_held[2, 3] += max(0.0, workspace.TABLE_TOP_Z - lowest(T_held))
    T_tcp_obj = invert(T_tcp) @ T_held
    p.model.add_held(held_body(target, T_tcp_obj, p.kin.tcp_link))
    held = np.array([b.is_held for b in p.model.bodies])
    fingers = np.array([b.is_finger for b in p.model.bodies])
    near_tcp = np.array([b.is_gripper for b in p.model.bodies])
    T, L = cfg.steps, cfg.lift_steps
    T_lift = T_tcp.copy()
    T_lift[:3, 3] += [0, 0, cfg.lift_height]
    lift_poses = line(T_tcp, T_lift, L)[1:]
    timing = {}
    ts = time.perf_counter()
    q_l = q0.copy()
    lift_q = []
    for P in lift_poses:
        q_l, ok, _ = solve_ik_batch(p.kin, P[None], q_l[None], iters=40)
        q_l = q_l[0]
        if not ok[0]:
            p.model.clear_held()
            return failed("goal unreachable: the arm cannot lift straight up from here", t0, p.joint_names)
        lift_q.append(q_l.copy())
    # drop-off: the grasp orientation at the drop-off position, yawed if needed, the TCP
    # raised where the held object would hang lower than dropoff_min_height above the
    # table top (tall objects taken high: the jug at its rim, the teapot at its knob)
    drops = []
    for yaw in np.deg2rad([0, 30, -30, 60, -60, 90, -90, 120, -120, 180]):
        D = make_pose(rot_z(yaw) @ T_tcp[:3, :3], cfg.dropoff_position)
        D[2, 3] += max(0.0, workspace.TABLE_TOP_Z + cfg.dropoff_min_height - lowest(D @ T_tcp_obj))
        drops.append(D)
    qd, okd, _ = solve_ik_batch(p.kin, np.array(drops), np.broadcast_to(q_l, (len(drops), 7)), iters=80)
    timing["ik"] = time.perf_counter() - ts
    order = [k for k in np.argsort(np.sum((qd - q_l) ** 2, axis=1)) if okd[k]]
    if not order:
        p.model.clear_held()
        return failed(f"goal unreachable: no IK solution at the drop-off position "
                      f"{tuple(cfg.dropoff_position)}", t0, p.joint_names, timing=timing)
    mfn = margin_fn(p.model, cfg)

    grazed = {o for _, o in escape}

    def skip(step_mid, b, o):
        step, mid = step_mid
        # the held object leaves the table during the lift; fingers at the start
        if o == table and (held[b] or fingers[b]) and step <= 1:
            return True
        # a neighbour the fingers grazed at the start: the hand and the held object slide up
        # past it over the straight lift (the TCP line is fixed there)
        return o in grazed and (held[b] or near_tcp[b]) and step <= L

    def ramp(step_mid, b, o, m):
        # a low grasp starts inside the table margin: the hand, fingers and held
        # object reach it over the straight lift (the lift line is constrained anyway)
        step, mid = step_mid
        if o == table and step <= L and (held[b] or near_tcp[b]):
            return m * max(0.0, (step - (0.5 if mid else 0.0)) / L)
        return m

    last = None
    for k in order[:cfg.max_candidates]:
        n_free = T - L
        s = np.linspace(0, 1, n_free + 1)[1:, None]
        s = 0.5 - 0.5 * np.cos(np.pi * s)
        X0 = np.vstack([np.array(lift_q), q_l + s * (qd[k] - q_l)])
        goals = [Goal(i + 1, P) for i, P in enumerate(lift_poses)] + [Goal(T, drops[k])]
        ts = time.perf_counter()
        res = p.opt.solve(q0, X0, goals, q_rest=q0, skip_fn=escape_skip(escape, skip),
                          margin_fn=mfn, step_margin_fn=ramp)
        timing["sqp"] = timing.get("sqp", 0.0) + time.perf_counter() - ts
        last = res
        if res.success:
            out = finish(p, res, t0, timing, exclude=(), label=f"retrieve yaw {k}", T_grasp=drops[k],
                         approach_start=L, skip=lambda n, b, o: o == table and held[b])
            p.model.clear_held()
            return out
    p.model.clear_held()
    return failed(f"no collision-free retrieve path found; last: {last.message}", t0, p.joint_names,
                  timing=timing)


def finish(p, res, t0, timing, exclude, label, T_grasp, approach_start, skip=None) -> PlanResult:
    """Time the optimised path (toppra), measure its clearance, assemble the result."""
    ts = time.perf_counter()
    try:
        traj = time_path(res.path, p.cfg.arm, p.cfg.velocity_scale, p.cfg.acceleration_scale)
    except ValueError as e:
        return failed(f"timing failed: {e}", t0, p.joint_names, timing=timing)
    timing["toppra"] = time.perf_counter() - ts
    ts = time.perf_counter()
    clear = clearance(p.model, traj.positions, exclude=exclude, skip=skip)
    timing["clearance"] = time.perf_counter() - ts
    return PlanResult(True, f"{label}: {res.message}", traj.times, traj.positions,
                      list(p.joint_names), time.perf_counter() - t0, clear, res.path,
                      traj.velocities, traj.duration, label, T_grasp, approach_start,
                      res.iterations, timing)
