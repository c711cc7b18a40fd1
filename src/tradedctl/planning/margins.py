"""The margin policy: how close each robot body may come to each obstacle,
the collision screens built on it, and the start-collision escape.

Margins: ``finger_table_margin`` for a finger against the table, ``body_margin``
against Baxter's own torso and pedestal, ``margin`` for everything else.
Obstacles are referred to by name (``obstacle_index``), never by position.
"""
from __future__ import annotations

import numpy as np

#: A grasp whose start state has the fingers / hand at most this far inside the
#: target (left at it by a failed attempt; a knocked object) may still move out of it.
START_ESCAPE_DEPTH = 0.02
START_ESCAPE_STEPS = 3


def obstacle_index(model, name: str) -> int:
    """Index of the obstacle called ``name`` in the model's current obstacles."""
    return [o.name for o in model.obstacles].index(name)


def margin_fn(model, cfg):
    """``fn(body, obstacle) -> margin`` (m) for the model's current obstacles."""
    names = [o.name for o in model.obstacles]
    bodies = model.bodies

    def fn(b, o):
        if names[o] == "table" and bodies[b].is_finger:
            return cfg.finger_table_margin
        if names[o] in ("torso", "pedestal"):
            return cfg.body_margin
        return cfg.margin
    return fn


def violating(model, cfg, dist_tol: float, Q, skip=None):
    """Indices of configurations Q (N, 7) closer to an obstacle than its margin
    (less the optimiser's tolerance ``dist_tol``): goals the SQP could never meet."""
    fn = margin_fn(model, cfg)
    c, _, _ = model.distances(Q, cfg.margin, skip)
    if not len(c.distance):
        return np.zeros(0, dtype=int)
    # the gripper's bodies are fixed by the TCP pose (strict margin); the arm's other
    # bodies can still move in the null space, so only a near-contact rejects them
    strict = np.array([model.bodies[int(b)].is_gripper for b in c.body])
    m = np.array([fn(int(b), int(o)) for b, o in zip(c.body, c.obstacle)]) - dist_tol
    m = np.where(strict, m, 0.005)
    return np.unique(c.config[c.distance < m])


def start_collision(model, q_start, skip=None, escapable=()):
    """(error message or None, {(body, obstacle)} escape pairs): a start state in
    collision is an error unless only the gripper is shallowly inside obstacles named in
    ``escapable``; those pairs are then left out over the first ``START_ESCAPE_STEPS``
    waypoints."""
    c, _, _ = model.distances(np.asarray(q_start)[None], 0.0, skip)
    if not len(c.distance):
        return None, set()
    pairs = set()
    for b, o, d in zip(c.body, c.obstacle, c.distance):
        body, obst = model.bodies[int(b)], model.obstacles[int(o)]
        if not body.is_gripper or obst.name not in escapable or -d > START_ESCAPE_DEPTH:
            k = int(np.argmin(c.distance))
            return (f"start state in collision: {model.bodies[c.body[k]].link} penetrates "
                    f"{model.obstacles[c.obstacle[k]].name} by {-c.distance[k] * 100:.1f} cm"), set()
        pairs.add((int(b), int(o)))
    return None, pairs


def escape_skip(pairs, skip=None):
    """``skip`` extended by the start-escape pairs over the first waypoints."""
    if not pairs:
        return skip
    n = START_ESCAPE_STEPS

    def fn(step_mid, b, o):
        return (step_mid[0] <= n and (b, o) in pairs) or (skip is not None and skip(step_mid, b, o))
    return fn


def clearance(model, positions, exclude=(), skip=None, active: float = 0.1) -> float:
    """Smallest robot-obstacle distance (m) along ``positions`` over obstacles
    not in ``exclude`` (capped at ``active``)."""
    P = np.asarray(positions)
    idx = np.unique(np.linspace(0, len(P) - 1, min(len(P), 30)).astype(int))
    c, _, _ = model.distances(P[idx], active, skip)
    keep = np.array([model.obstacles[o].name not in exclude for o in c.obstacle], dtype=bool)
    d = c.distance[keep] if len(c.distance) else c.distance
    return float(min(d.min(), active)) if len(d) else float(active)
