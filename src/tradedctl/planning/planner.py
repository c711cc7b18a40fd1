"""The grasp planner: grasp candidates -> IK -> SQP path -> toppra timing.

``GraspPlanner().plan(q_start, object_poses_base, target, direction,
motion)`` returns a ``PlanResult``; bad input (unknown object, direction or
motion, a start state in collision, an unreachable goal, no poses) gives
``success=False`` with the reason, never an exception.

Perceived poses are first stood upright on the table (``grasps.upright_pose``
with ``upright_tolerance``, 90 deg: in the teleoperation task every object
stands, but the particle tracker's orientation of the teapot and the brick
is at times tipped by 20-90 deg while its centre is right within ~2 cm;
a teapot tracked 88 deg tipped was missed with its own tilt and lifted when
stood upright).

* ``grasp``: a free motion to the pre-grasp pose (10 cm back along the
  approach axis, ``grasps.py``), then a straight approach over the last
  ``approach_steps`` waypoints (the TCP pose is constrained on the line at
  each of them). Collisions: every arm body against the table and the other
  objects (``margin``), and against the target too except the fingers
  during the approach (they must go round it).
* ``retrieve``: the target is held (attached to the TCP at the pose it has
  now); a straight lift of ``lift_height`` over the first ``lift_steps``
  waypoints (the hand's, fingers' and held object's margin to the table
  grows from 0 to ``margin`` over them: a low grasp starts inside it), then a free motion to the drop-off pose (``dropoff_position``
  with the grasp orientation, rotated about the vertical if needed, raised
  so that the held object's lowest point stays ``dropoff_min_height`` above
  the table top: a jug held at its rim would otherwise hang at table level
  beside the table), the held object avoiding the table and the others.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from tradedctl.geometry import invert, make_pose, rot_z
from tradedctl.planning import grasps as grasp_lib
from tradedctl.planning.collision import (CollisionModel, held_body, object_hull, object_obstacle,
                                         robot_fixed_obstacles, table_obstacle)
from tradedctl.planning.kinematics import ArmKinematics, pose_errors, solve_ik_batch
from tradedctl.planning.optimizer import Goal, PathOptimizer, SQPOptions
from tradedctl.planning.timing import time_path
from tradedctl.scene import baxter, workspace
from tradedctl.scene.catalogue import OBJECT_NAMES

MOTIONS = ("grasp", "retrieve")


@dataclass
class PlannerConfig:
    arm: str = "right"
    steps: int = 24
    approach_steps: int = 5
    lift_steps: int = 6
    lift_height: float = 0.12
    margin: float = 0.02
    finger_table_margin: float = 0.013
    body_margin: float = 0.01          # arm vs Baxter's own torso / pedestal
    dropoff_position: tuple = (0.45, -0.55, 0.12)
    dropoff_min_height: float = 0.10   # held object's lowest point above the table top at the drop-off
    upright_tolerance: float = 90.0    # deg: perceived poses tilted less are stood upright on the table
    max_candidates: int = 4
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    time_limit: float = 5.0
    max_iters: int = 25

    @classmethod
    def from_dict(cls, d: dict | None):
        d = dict(d or {})
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if "dropoff_position" in known:
            known["dropoff_position"] = tuple(float(v) for v in known["dropoff_position"])
        return cls(**known)


@dataclass
class PlanResult:
    success: bool
    message: str
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    joint_names: list = field(default_factory=list)
    planning_time: float = 0.0
    min_clearance: float = float("nan")
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    duration: float = 0.0
    grasp_label: str = ""
    T_grasp: np.ndarray | None = None
    approach_start: int = -1          # waypoint index where the approach begins (grasp)
    iterations: int = 0
    timing: dict = field(default_factory=dict)


class GraspPlanner:
    def __init__(self, config: PlannerConfig | dict | None = None):
        self.cfg = config if isinstance(config, PlannerConfig) else PlannerConfig.from_dict(config)
        self.kin = ArmKinematics(self.cfg.arm)
        self.model = CollisionModel(self.kin)
        self.opt = PathOptimizer(self.model, SQPOptions(margin=self.cfg.margin,
                                                        time_limit=self.cfg.time_limit,
                                                        max_iters=self.cfg.max_iters))
        self.joint_names = self.kin.joint_names
        self.rest = baxter.named_pose("neutral", self.cfg.arm)
        time_path(np.linspace(self.rest, self.rest + 0.1, 3), self.cfg.arm)  # warm up toppra

    # --- helpers ------------------------------------------------------
    def _fail(self, msg, t0, **kw):
        return PlanResult(False, msg, joint_names=list(self.joint_names),
                          planning_time=time.perf_counter() - t0, **kw)

    def _validate(self, q_start, poses, target, direction, motion):
        if motion not in MOTIONS:
            return f"unknown motion {motion!r}; known: {', '.join(MOTIONS)}"
        if direction not in grasp_lib.DIRECTIONS:
            return f"unknown direction {direction!r}; known: {', '.join(grasp_lib.DIRECTIONS)}"
        if target not in OBJECT_NAMES:
            return f"unknown object {target!r}; known: {', '.join(OBJECT_NAMES)}"
        if not poses:
            return "no object poses received"
        if target not in poses:
            return f"object {target!r} is not among the perceived objects ({', '.join(sorted(poses))})"
        for n, T in poses.items():
            if n not in OBJECT_NAMES:
                return f"unknown object {n!r} in the object poses"
            T = np.asarray(T, dtype=float)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                return f"pose of {n!r} is not a finite 4x4 matrix"
        q = np.asarray(q_start, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            return f"start state must be 7 finite joint positions, got {q.shape}"
        if np.any(q < self.kin.lower - 1e-3) or np.any(q > self.kin.upper + 1e-3):
            bad = [self.joint_names[i] for i in np.nonzero((q < self.kin.lower - 1e-3) |
                                                           (q > self.kin.upper + 1e-3))[0]]
            return f"start state outside the joint limits ({', '.join(bad)})"
        return None

    def _margin_fn(self):
        names = [o.name for o in self.model.obstacles]
        bodies = self.model.bodies

        def fn(b, o):
            if names[o] == "table" and bodies[b].is_finger:
                return self.cfg.finger_table_margin
            if names[o] in ("torso", "pedestal"):
                return self.cfg.body_margin
            return self.cfg.margin
        return fn

    def _violating(self, Q, skip=None):
        """Indices of configurations Q (N, 7) closer to an obstacle than its margin
        (less the optimiser's tolerance): goals the SQP could never meet."""
        fn = self._margin_fn()
        c, _, _ = self.model.distances(Q, self.cfg.margin, skip)
        if not len(c.distance):
            return np.zeros(0, dtype=int)
        # the gripper's bodies are fixed by the TCP pose (strict margin); the arm's other
        # bodies can still move in the null space, so only a near-contact rejects them
        strict = np.array([self.model.bodies[int(b)].is_gripper for b in c.body])
        m = np.array([fn(int(b), int(o)) for b, o in zip(c.body, c.obstacle)]) - self.opt.opt.dist_tol
        m = np.where(strict, m, 0.005)
        return np.unique(c.config[c.distance < m])

    #: A grasp whose start state has the fingers / hand at most this far inside the
    #: target (left at it by a failed attempt; a knocked object) may still move out of it.
    START_ESCAPE_DEPTH = 0.02
    START_ESCAPE_STEPS = 3

    def _start_collision(self, q_start, skip=None, escapable=()):
        """(error message or None, {(body, obstacle)} escape pairs): a start state in
        collision is an error unless only the gripper is shallowly inside obstacles named in
        ``escapable``; those pairs are then left out over the first ``START_ESCAPE_STEPS``
        waypoints."""
        c, _, _ = self.model.distances(np.asarray(q_start)[None], 0.0, skip)
        if not len(c.distance):
            return None, set()
        pairs = set()
        for b, o, d in zip(c.body, c.obstacle, c.distance):
            body, obst = self.model.bodies[int(b)], self.model.obstacles[int(o)]
            if not body.is_gripper or obst.name not in escapable or -d > self.START_ESCAPE_DEPTH:
                k = int(np.argmin(c.distance))
                return (f"start state in collision: {self.model.bodies[c.body[k]].link} penetrates "
                        f"{self.model.obstacles[c.obstacle[k]].name} by {-c.distance[k] * 100:.1f} cm"), set()
            pairs.add((int(b), int(o)))
        return None, pairs

    def _escape_skip(self, pairs, skip=None):
        """``skip`` extended by the start-escape pairs over the first waypoints."""
        if not pairs:
            return skip
        n = self.START_ESCAPE_STEPS

        def fn(step_mid, b, o):
            return (step_mid[0] <= n and (b, o) in pairs) or (skip is not None and skip(step_mid, b, o))
        return fn

    def clearance(self, positions, exclude=(), skip=None, active: float = 0.1) -> float:
        """Smallest robot-obstacle distance (m) along ``positions`` over obstacles
        not in ``exclude`` (capped at ``active``)."""
        P = np.asarray(positions)
        idx = np.unique(np.linspace(0, len(P) - 1, min(len(P), 30)).astype(int))
        c, _, _ = self.model.distances(P[idx], active, skip)
        keep = np.array([self.model.obstacles[o].name not in exclude for o in c.obstacle], dtype=bool)
        d = c.distance[keep] if len(c.distance) else c.distance
        return float(min(d.min(), active)) if len(d) else float(active)

    # --- public -------------------------------------------------------
    def plan(self, q_start, object_poses_base: dict, target: str, direction: str = "top",
             motion: str = "grasp") -> PlanResult:
        t0 = time.perf_counter()
        try:
            err = self._validate(q_start, object_poses_base, target, direction, motion)
            if err:
                return self._fail(err, t0)
            q0 = np.asarray(q_start, dtype=float)
            # objects stand on the table: the tracker's small tilt and height errors removed
            tol = np.deg2rad(self.cfg.upright_tolerance)
            poses = {n: grasp_lib.upright_pose(n, T, tolerance=tol) for n, T in object_poses_base.items()}
            if motion == "grasp":
                return self._plan_grasp(q0, poses, target, direction, t0)
            return self._plan_retrieve(q0, poses, target, t0)
        except Exception as e:  # never let bad data kill the caller
            return self._fail(f"planner error: {type(e).__name__}: {e}", t0)

    def _plan_grasp(self, q0, poses, target, direction, t0):
        cfg = self.cfg
        self.model.clear_held()
        obstacles = [table_obstacle()] + [object_obstacle(n, T) for n, T in poses.items()] + \
            robot_fixed_obstacles(cfg.arm)
        self.model.set_obstacles(obstacles)
        ti = [o.name for o in obstacles].index(target)
        err, escape = self._start_collision(q0, escapable=(target,))
        if err:
            return self._fail(err, t0)
        cands = grasp_lib.grasp_candidates(target, poses[target], direction)
        timing = {}
        ts = time.perf_counter()
        ranked = self._rank_candidates(q0, cands, ti)
        timing["ik"] = time.perf_counter() - ts
        if not ranked:
            return self._fail(f"goal unreachable: no collision-free IK solution for any of the "
                              f"{len(cands)} {direction} grasp poses of {target}", t0, timing=timing)
        T, A = cfg.steps, cfg.approach_steps
        k_pre = T - A
        fingers = np.array([b.is_finger for b in self.model.bodies])
        margin_fn = self._margin_fn()

        def skip(step_mid, b, o):
            step, mid = step_mid
            return o == ti and fingers[b] and (step > k_pre or (step == k_pre and not mid))

        last = None
        for cand, q_pre, q_approach in ranked[:cfg.max_candidates]:
            # initial path: joint interpolation to q_pre, then the IK approach
            s = np.linspace(0, 1, k_pre + 1)[1:, None]
            s = 0.5 - 0.5 * np.cos(np.pi * s)
            X0 = np.vstack([q0 + s * (q_pre - q0), q_approach])
            goals = [Goal(k_pre + i, P) for i, P in enumerate(self._line(cand.T_pre, cand.T_grasp, A))]
            ts = time.perf_counter()
            res = self.opt.solve(q0, X0, goals, q_rest=q0, skip_fn=self._escape_skip(escape, skip),
                                 margin_fn=margin_fn)
            timing["sqp"] = timing.get("sqp", 0.0) + time.perf_counter() - ts
            last = res
            if res.success:
                return self._finish(res, t0, timing, exclude=(target,), label=cand.label,
                                    T_grasp=cand.T_grasp, approach_start=k_pre,
                                    skip=lambda n, b, o: o == ti and fingers[b])
        return self._fail(f"no collision-free path found ({min(len(ranked), cfg.max_candidates)} "
                          f"grasp candidates tried); last: {last.message}", t0, timing=timing)

    def _line(self, T_a, T_b, n):
        """n+1 poses from T_a to T_b (orientation of T_b; positions on the line)."""
        out = []
        for i in range(n + 1):
            P = T_b.copy()
            P[:3, 3] = T_a[:3, 3] + (i / n) * (T_b[:3, 3] - T_a[:3, 3])
            out.append(P)
        return out

    def _rank_candidates(self, q0, cands, target_index):
        """[(candidate, q_pre, approach waypoints (A, 7))] sorted by joint distance."""
        cfg = self.cfg
        if not cands:
            return []
        Tp = np.array([c.T_pre for c in cands])
        M = len(cands)
        seeds = [q0, self.rest, baxter.named_pose("untuck", cfg.arm)]
        q_pre, ok, _ = solve_ik_batch(self.kin, np.concatenate([Tp] * len(seeds)),
                                      np.concatenate([np.broadcast_to(s_, (M, 7)) for s_ in seeds]),
                                      iters=40)
        # collision screen of the pre-grasp solutions (every body, every obstacle)
        okk = np.nonzero(ok)[0]
        if len(okk):
            ok[okk[self._violating(q_pre[okk])]] = False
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
        lines = [self._line(cands[i].T_pre, cands[i].T_grasp, A) for i in idx]
        q_cur = np.array([best[i][1] for i in idx])
        ok_all = np.ones(len(idx), dtype=bool)
        appr = []
        for j in range(1, A + 1):
            q_cur, okj, _ = solve_ik_batch(self.kin, np.array([l[j] for l in lines]), q_cur, iters=30)
            ok_all &= okj
            appr.append(q_cur.copy())
        appr = np.stack(appr, axis=1)   # (C, A, 7)
        # collision screen at the pre-grasp and the grasp (fingers may touch the target at the grasp)
        fingers = np.array([b.is_finger for b in self.model.bodies])
        out = []
        cand_ids = [k for k, i in enumerate(idx) if ok_all[k]]
        if not cand_ids:
            return []
        bad = set(int(n) for n in self._violating(
            appr[cand_ids, -1], skip=lambda n, b, o: o == target_index and fingers[b]))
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

    def _plan_retrieve(self, q0, poses, target, t0):
        cfg = self.cfg
        T_tcp = self.kin.fk(q0)
        self.model.clear_held()
        others = [object_obstacle(n, T) for n, T in poses.items() if n != target]
        self.model.set_obstacles([table_obstacle()] + others + robot_fixed_obstacles(cfg.arm))
        err, escape = self._start_collision(q0)
        if err:
            return self._fail(err, t0)
        self.model.add_held(held_body(target, invert(T_tcp) @ poses[target], self.kin.tcp_link))
        held = np.array([b.is_held for b in self.model.bodies])
        fingers = np.array([b.is_finger for b in self.model.bodies])
        near_tcp = np.array([b.is_gripper for b in self.model.bodies])
        T, L = cfg.steps, cfg.lift_steps
        T_lift = T_tcp.copy()
        T_lift[:3, 3] += [0, 0, cfg.lift_height]
        lift_poses = self._line(T_tcp, T_lift, L)[1:]
        timing = {}
        ts = time.perf_counter()
        q_l = q0.copy()
        lift_q = []
        for P in lift_poses:
            q_l, ok, _ = solve_ik_batch(self.kin, P[None], q_l[None], iters=40)
            q_l = q_l[0]
            if not ok[0]:
                self.model.clear_held()
                return self._fail("goal unreachable: the arm cannot lift straight up from here", t0)
            lift_q.append(q_l.copy())
        # drop-off: the grasp orientation at the drop-off position, yawed if needed, the TCP
        # raised where the held object would hang lower than dropoff_min_height above the
        # table top (tall objects taken high: the jug at its rim, the teapot at its knob)
        T_tcp_obj = invert(T_tcp) @ poses[target]
        v_obj, _ = object_hull(target)
        drops = []
        for yaw in np.deg2rad([0, 30, -30, 60, -60, 90, -90, 120, -120, 180]):
            D = make_pose(rot_z(yaw) @ T_tcp[:3, :3], cfg.dropoff_position)
            M = D @ T_tcp_obj
            low = float((v_obj @ M[:3, :3].T + M[:3, 3])[:, 2].min())
            D[2, 3] += max(0.0, workspace.TABLE_TOP_Z + cfg.dropoff_min_height - low)
            drops.append(D)
        qd, okd, _ = solve_ik_batch(self.kin, np.array(drops), np.broadcast_to(q_l, (len(drops), 7)),
                                    iters=80)
        timing["ik"] = time.perf_counter() - ts
        order = [k for k in np.argsort(np.sum((qd - q_l) ** 2, axis=1)) if okd[k]]
        if not order:
            self.model.clear_held()
            return self._fail(f"goal unreachable: no IK solution at the drop-off position "
                              f"{tuple(cfg.dropoff_position)}", t0, timing=timing)
        margin_fn = self._margin_fn()

        def skip(step_mid, b, o):
            step, mid = step_mid
            # the held object leaves the table during the lift; fingers at the start
            return o == 0 and (held[b] or fingers[b]) and step <= 1

        def ramp(step_mid, b, o, m):
            # a low grasp starts inside the table margin: the hand, fingers and held
            # object reach it over the straight lift (the lift line is constrained anyway)
            step, mid = step_mid
            if o == 0 and step <= L and (held[b] or near_tcp[b]):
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
            res = self.opt.solve(q0, X0, goals, q_rest=q0, skip_fn=self._escape_skip(escape, skip),
                                 margin_fn=margin_fn, step_margin_fn=ramp)
            timing["sqp"] = timing.get("sqp", 0.0) + time.perf_counter() - ts
            last = res
            if res.success:
                out = self._finish(res, t0, timing, exclude=(), label=f"retrieve yaw {k}",
                                   T_grasp=drops[k], approach_start=L,
                                   skip=lambda n, b, o: o == 0 and held[b])
                self.model.clear_held()
                return out
        self.model.clear_held()
        return self._fail(f"no collision-free retrieve path found; last: {last.message}", t0,
                          timing=timing)

    def _finish(self, res, t0, timing, exclude, label, T_grasp, approach_start, skip=None):
        ts = time.perf_counter()
        try:
            traj = time_path(res.path, self.cfg.arm, self.cfg.velocity_scale,
                             self.cfg.acceleration_scale)
        except ValueError as e:
            return self._fail(f"timing failed: {e}", t0, timing=timing)
        timing["toppra"] = time.perf_counter() - ts
        ts = time.perf_counter()
        clear = self.clearance(traj.positions, exclude=exclude, skip=skip)
        timing["clearance"] = time.perf_counter() - ts
        return PlanResult(True, f"{label}: {res.message}", traj.times, traj.positions,
                          list(self.joint_names), time.perf_counter() - t0, clear, res.path,
                          traj.velocities, traj.duration, label, T_grasp, approach_start,
                          res.iterations, timing)
