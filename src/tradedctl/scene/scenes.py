"""Seeded scenes: a random, stable, non-overlapping placement of objects.

Each object stands upright on the table (object frame on the table top,
z up, which is stable for every catalogue mesh) with a random yaw, its
centre inside ``workspace.PLACEMENT_X/Y``. Footprints are the 2D convex
hulls of the meshes' vertices, rotated by the yaw; two footprints must be
at least ``workspace.PLACEMENT_GAP`` apart. The 2D convex-polygon
separation test is written here (a few lines of separating-axis /
vertex-segment distance) because shapely is not in the environment.

The same ``(names, seed)`` always gives the same scene.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull

from tradedctl.geometry import make_pose, rot_z
from tradedctl.scene import workspace
from tradedctl.scene.catalogue import load_mesh, spec

#: Placement attempts per object and restarts of a whole scene.
TRIES_PER_OBJECT = 200
RESTARTS = 50


@lru_cache(maxsize=None)
def footprint(name: str) -> np.ndarray:
    """Counter-clockwise convex hull (K, 2) of the object's xy footprint (object frame)."""
    v = np.asarray(load_mesh(name).vertices)[:, :2]
    h = ConvexHull(v)
    return v[h.vertices].copy()


def _seg_dist(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1) if p.ndim == 2 else np.linalg.norm(p - (a + t * ab))


def polygon_distance(A: np.ndarray, B: np.ndarray) -> float:
    """Distance between two convex polygons (0 when they overlap)."""
    for P in (A, B):
        n = len(P)
        for i in range(n):
            e = P[(i + 1) % n] - P[i]
            ax = np.array([-e[1], e[0]])
            pa, pb = A @ ax, B @ ax
            if pa.max() < pb.min() or pb.max() < pa.min():
                break
        else:
            continue
        break
    else:
        return 0.0  # no separating axis: they overlap
    d = np.inf
    for P, Q in ((A, B), (B, A)):
        n = len(Q)
        for i in range(n):
            d = min(d, float(_seg_dist(P, Q[i], Q[(i + 1) % n]).min()))
    return d


def place(names, seed: int, x_range=workspace.PLACEMENT_X, y_range=workspace.PLACEMENT_Y,
          gap: float = workspace.PLACEMENT_GAP) -> dict:
    """``{name: T_base_obj}`` for a seeded random placement of ``names``.

    ValueError for unknown or repeated names, or when the objects cannot be
    placed (after ``RESTARTS`` restarts).
    """
    names = list(names)
    for n in names:
        spec(n)  # raises ValueError for unknown names
    if len(set(names)) != len(names):
        raise ValueError(f"repeated object names in {names}")
    rng = np.random.default_rng(seed)
    # big objects first: they are the hard ones to fit
    order = sorted(names, key=lambda n: -np.ptp(footprint(n), axis=0).prod())
    for _ in range(RESTARTS):
        placed = {}
        polys = []
        for n in order:
            fp = footprint(n)
            for _ in range(TRIES_PER_OBJECT):
                x, y = rng.uniform(*x_range), rng.uniform(*y_range)
                yaw = rng.uniform(-np.pi, np.pi)
                R = rot_z(yaw)[:2, :2]
                poly = fp @ R.T + [x, y]
                if all(polygon_distance(poly, q) >= gap for q in polys):
                    polys.append(poly)
                    placed[n] = make_pose(rot_z(yaw), (x, y, workspace.TABLE_TOP_Z))
                    break
            else:
                break
        if len(placed) == len(names):
            return {n: placed[n] for n in names}
    raise ValueError(f"cannot place {names} with seed {seed} in x {x_range}, y {y_range} "
                     f"(gap {gap} m) after {RESTARTS} restarts")
