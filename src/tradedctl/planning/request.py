"""Request validation: what a plan request must be before any planning (the
motion, direction and object known, the poses finite 4x4, the start state 7
finite joint positions inside the limits). One message per first problem."""
from __future__ import annotations

import numpy as np

from tradedctl.planning import grasps as grasp_lib
from tradedctl.scene.catalogue import OBJECT_NAMES

MOTIONS = ("grasp", "retrieve")


def validate(kin, q_start, poses, target, direction, motion):
    """None when the request can be planned, else why not."""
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
    if np.any(q < kin.lower - 1e-3) or np.any(q > kin.upper + 1e-3):
        bad = [kin.joint_names[i] for i in np.nonzero((q < kin.lower - 1e-3) | (q > kin.upper + 1e-3))[0]]
        return f"start state outside the joint limits ({', '.join(bad)})"
    return None
