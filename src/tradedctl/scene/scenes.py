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
RESTARTS = 30


@lru_cache(maxsize=None)
def footprint(name: str) -> np.ndarray:
    """Counter-clockwise convex hull (K, 2) of the object's xy footprint (object frame)."""
    v = np.asarray(load_mesh(name).vertices)[:, :2]
    h = ConvexHull(v)
    return v[h.vertices].copy()


def _points_to_segments(P, Q):
    """Smallest distance from the points P (n, 2) to the closed polygon Q's edges (m, 2)."""
    a = Q
    ab = np.roll(Q, -1, axis=0) - Q                                   # (m, 2)
    ap = P[:, None, :] - a[None]                                      # (n, m, 2)
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(ap - t[..., None] * ab, axis=-1).min())


def polygon_distance(A: np.ndarray, B: np.ndarray) -> float:
    """Distance between two convex polygons (0 when they overlap)."""
    E = np.vstack([np.roll(A, -1, axis=0) - A, np.roll(B, -1, axis=0) - B])
    N = np.column_stack([-E[:, 1], E[:, 0]])                          # every edge normal
    pa, pb = A @ N.T, B @ N.T
    if not np.any((pa.max(0) < pb.min(0)) | (pb.max(0) < pa.min(0))):
        return 0.0                                                    # no separating axis: overlap
    return min(_points_to_segments(A, B), _points_to_segments(B, A))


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
    radius = {n: float(np.linalg.norm(footprint(n), axis=1).max()) for n in names}
    for _ in range(RESTARTS):
        placed = {}
        polys = []   # (centre, bounding radius, polygon)
        for n in order:
            fp = footprint(n)
            for _ in range(TRIES_PER_OBJECT):
                x, y = rng.uniform(*x_range), rng.uniform(*y_range)
                yaw = rng.uniform(-np.pi, np.pi)
                R = rot_z(yaw)[:2, :2]
                poly = fp @ R.T + [x, y]
                c = np.array([x, y])
                # bounding circles far apart: no polygon test needed
                if all(np.linalg.norm(c - c2) >= radius[n] + r2 + gap or polygon_distance(poly, q) >= gap
                       for c2, r2, q in polys):
                    polys.append((c, radius[n], poly))
                    placed[n] = make_pose(rot_z(yaw), (x, y, workspace.TABLE_TOP_Z))
                    break
            else:
                break
        if len(placed) == len(names):
            return {n: placed[n] for n in names}
    raise ValueError(f"cannot place {names} with seed {seed} in x {x_range}, y {y_range} "
                     f"(gap {gap} m) after {RESTARTS} restarts")
