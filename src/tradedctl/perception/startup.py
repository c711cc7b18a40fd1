"""The start-up (and re-lock) stage both trackers share: a local
multi-hypothesis registration of one object's pose around the given start.

Why: a track started 4-6 cm and 20-30 deg off (a hand-placed marker, a
detector, a re-detection after a grasp) often does not overlap the object's
own image at all: a 4 cm cube seen from 1.2 m covers ~5 x 5 downsampled
pixels. Neither filter's local update (particles diffusing 2.5 mm a frame, a
linearisation around the Gaussian's mean) can then find it, and both drift
onto the table or a neighbour. A short search over the whole start-error
region can, once, in tens of milliseconds per object.

The stage, on one (downsampled) depth frame:

1. **The scene around the object.** The observed pixels of a region of
   interest (the object's sphere grown by the search radius), the surface
   they rest on (a robust plane, in inverse depth affine in the image:
   :func:`plane_fit`; its normal is the "up" of the search) and the
   points that stand out of it. Pixels where another tracked object is
   expected (its current mean render, at or in front of the observed
   depth) are masked: touching objects do not steal each other's points.
2. **Hypotheses.** Translations on a grid in the support plane (``step``
   apart, within ``radius`` of the start) x yaw candidates about the
   plane's normal (``0, +-yaw, +-2 yaw, ...``), plus the start itself.
3. **Coarse score** of all of them with one ray-casting call: +1 per pixel
   whose depth matches the render *and* stands out of the plane, -2 per
   pixel seen behind the render (free space the hypothesis would fill).
   Pixels the other objects cover are left out. This is the same robust,
   rendered-depth evidence the trackers' ``support`` uses, with a coarse
   depth tolerance (``coarse_tolerance``, 1.5 cm): a hypothesis on a 2 cm
   grid, 20 deg off, matches nothing within the fine tolerance.
4. **Refinement** of the best ``keep`` by a few point-to-plane ICP steps
   (data to model: each standing, unmasked observed point near the
   hypothesis to its nearest point of the mesh, with the mesh's normals;
   the gate shrinks 2 cm -> 5 mm; damped normal equations so that a
   symmetric object's free rotation stays put), then **rescored**; the
   winner is the best refined hypothesis (fine tolerance, that of
   ``support``), or the start when nothing beats it or the winner's score
   is below ``min_score`` (an object the camera hardly sees is not moved
   on a guess; the tracker then flags it lost).

Written here instead of taken from a library (open3d's ICP) because the
point sets are tiny (tens to hundreds of points), the hypotheses must share
one masked point set and one rendered score, and the gate, damping and
batching are specific to this use; numpy and scipy's cKDTree suffice.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

__all__ = ["StartupParams", "plane_fit", "startup_search"]


@dataclass
class StartupParams:
    """``initial_search/*`` of the trackers' yaml."""
    enabled: bool = False
    radius: float = 0.06          # m: translations searched within this of the start
    step: float = 0.02            # m: grid spacing
    yaw: float = 25.0             # deg: yaw candidate spacing
    yaw_steps: int = 1            # candidates 0, +-yaw, ... +-yaw_steps*yaw
    keep: int = 10                # coarse hypotheses refined
    coarse_tolerance: float = 0.015  # m: the coarse score's depth tolerance (at least)
    icp_iterations: int = 8
    passes: int = 2               # over all objects at a start (later passes see the others' results)
    model_points: int = 1500
    stand_margin: float = 0.004   # m beyond the support tolerance: stands out of the plane
    behind_weight: float = 2.0
    min_score: float = 3.0        # a winner must score at least this (net matched pixels) to move the start

    @classmethod
    def from_params(cls, p: dict | None) -> "StartupParams":
        from tradedctl.params import dataclass_from
        return dataclass_from(cls, p)


def plane_fit(grid, ring, depth_flat, iters: int = 3, outlier: float = 2.0):
    """A robust plane through the observed ``ring`` pixels, in inverse depth
    affine in the image (``1/z = a x + b y + c`` with ``(x, y, 1)`` the
    pixel's ray; ``(a, b, c)`` is the plane's normal over its distance):
    ``iters`` least-squares fits, each dropping residuals over ``outlier``
    x their median. The coefficients (3,), or None when too few pixels."""
    if len(ring) < 12:
        return None
    A = np.column_stack([grid.dirs[ring, 0], grid.dirs[ring, 1], np.ones(len(ring))]).astype(np.float64)
    w = 1.0 / depth_flat[ring].astype(np.float64)
    keep = np.ones(len(ring), bool)
    coef = None
    for _ in range(iters):
        coef = np.linalg.lstsq(A[keep], w[keep], rcond=None)[0]
        res = np.abs(A @ coef - w)
        keep = res <= max(outlier * np.median(res[keep]), 1e-4)
        if keep.sum() < 8:
            return None
    return coef


def plane_depth(grid, coef, pix):
    """Depth of the plane ``coef`` (:func:`plane_fit`) at flat pixels ``pix``."""
    wb = np.column_stack([grid.dirs[pix, 0], grid.dirs[pix, 1], np.ones(len(pix))]) @ coef
    return np.where(wb > 1e-3, 1.0 / np.maximum(wb, 1e-3), np.inf)


def _surface_points(model, n, seed=0):
    """(n, 3) points and normals on the model's surface (centred frame), cached on the model."""
    key = ("_startup_points", n)
    cache = getattr(model, "_startup_cache", None)
    if cache is None:
        cache = model._startup_cache = {}
    if key not in cache:
        V, F = model.vertices, model.faces
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        cr = np.cross(b - a, c - a)
        area = np.linalg.norm(cr, axis=1)
        ok = area > 1e-12
        a, b, c, cr, area = a[ok], b[ok], c[ok], cr[ok], area[ok]
        rng = np.random.default_rng(seed)
        f = rng.choice(len(area), n, p=area / area.sum())
        r1, r2 = rng.random(n), rng.random(n)
        s = np.sqrt(r1)
        P = (1 - s)[:, None] * a[f] + (s * (1 - r2))[:, None] * b[f] + (s * r2)[:, None] * c[f]
        N = cr[f] / area[f, None]
        cache[key] = (P, N, cKDTree(P))
    return cache[key]


def _rot_about(axis, ang):
    return Rotation.from_rotvec(np.outer(ang, axis)).as_matrix()


def _score(renderer, model, R, t, pix, y, tol, stand, others, behind_weight):
    d = renderer.render(model, R, t, pix)
    front = np.isfinite(d) & (d < others[None, :])
    match = front & (np.abs(y[None] - d) <= tol[None]) & stand[None]
    behind = front & (y[None] > d + tol[None])
    return match.sum(axis=1) - behind_weight * behind.sum(axis=1)


def _icp(model, R, t, pts, prm):
    """Point-to-plane ICP of one hypothesis (R, t: T_cam_center) to the observed points."""
    P, N, tree = _surface_points(model, prm.model_points)
    gates = np.geomspace(0.02, 0.005, max(int(prm.icp_iterations), 1))
    reach = model.radius + 0.01
    for gate in gates:
        near = np.linalg.norm(pts - t, axis=1) <= reach
        if near.sum() < 6:
            break
        q = (pts[near] - t) @ R                       # observed points in the centred frame
        dist, j = tree.query(q, distance_upper_bound=gate)
        ok = np.isfinite(dist)
        if ok.sum() < 6:
            break
        q, m, n = q[ok], P[j[ok]], N[j[ok]]
        A = np.column_stack([np.cross(m, n), n])
        b = np.sum(n * (q - m), axis=1)
        H = A.T @ A
        lam = 1e-3 * np.trace(H) / 6 + 1e-9
        x = np.linalg.solve(H + lam * np.eye(6), A.T @ b)
        if not np.all(np.isfinite(x)):
            break
        dR = Rotation.from_rotvec(x[:3]).as_matrix()
        # model point m moves to dR m + v in the centred frame
        t = t + R @ x[3:]
        R = R @ dR
    return R, t


def startup_search(grid, renderer, model, T0, depth_flat, others_depth, prm: StartupParams,
                   support_tolerance=0.003, support_sigma_factor=0.003, extra=()):
    """(T_cam_center 4x4, its score, the start's score): the best pose around
    ``T0`` (see the module docstring); ``others_depth`` (H*W,): the other
    objects' expected depth (inf: none); ``extra``: more 4x4 candidates
    (refined and scored with the rest, e.g. an earlier pass's result)."""
    T0 = np.asarray(T0, float)
    reach = model.radius + prm.radius + 0.01
    pix = grid.roi(T0[:3, 3], reach)
    if len(pix) == 0:
        return T0, 0.0, 0.0
    pix = pix[np.isfinite(depth_flat[pix])]
    if len(pix) < 10:
        return T0, 0.0, 0.0
    y = depth_flat[pix].astype(np.float64)
    tol = support_tolerance + support_sigma_factor * y * y
    others = others_depth[pix]
    claimed = np.isfinite(others) & (y > others - 0.02)
    coef = plane_fit(grid, pix[~claimed], depth_flat)
    if coef is not None:
        bg = plane_depth(grid, coef, pix)
        stand = y < bg - tol - prm.stand_margin
        up = coef / np.linalg.norm(coef)
    else:
        stand = np.ones(len(pix), bool)
        up = T0[:3, 2]
    # up points from the plane towards the camera
    if np.dot(up, T0[:3, 3]) > 0:
        up = -up
    # the other objects' points neither match nor attract this one
    stand = stand & ~claimed
    pts = (grid.dirs[pix] * y[:, None])[stand]
    # hypotheses
    e1 = np.cross(up, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.3:
        e1 = np.cross(up, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    k = int(np.floor(prm.radius / prm.step + 1e-9))
    offs = [(i * prm.step, j * prm.step) for i in range(-k, k + 1) for j in range(-k, k + 1)
            if np.hypot(i, j) * prm.step <= prm.radius + 1e-9]
    yaws = np.deg2rad(prm.yaw) * np.arange(-prm.yaw_steps, prm.yaw_steps + 1)
    Ry = _rot_about(up, yaws)
    Rs, ts = [], []
    for a, b in offs:
        tt = T0[:3, 3] + a * e1 + b * e2
        for r in Ry:
            Rs.append(r @ T0[:3, :3])
            ts.append(tt)
    R = np.asarray(Rs)
    t = np.asarray(ts)
    tol_c = np.maximum(tol, prm.coarse_tolerance)
    s = _score(renderer, model, R, t, pix, y, tol_c, stand, others, prm.behind_weight)
    s0 = float(_score(renderer, model, T0[None, :3, :3], T0[None, :3, 3], pix, y, tol, stand, others,
                      prm.behind_weight)[0])
    best = np.argsort(-s, kind="stable")[:max(1, int(prm.keep))]
    starts = [(R[h], t[h]) for h in best] + [(T0[:3, :3], T0[:3, 3])]
    starts += [(np.asarray(E)[:3, :3], np.asarray(E)[:3, 3]) for E in extra]
    cand_R, cand_t = [T0[:3, :3]] + [r for r, _ in starts[len(best) + 1:]], [T0[:3, 3]] + [x for _, x in starts[len(best) + 1:]]
    for r0, t0 in starts:
        if len(pts) >= 6:
            r0, t0 = _icp(model, r0, t0, pts, prm)
        cand_R.append(r0)
        cand_t.append(t0)
    cand_R, cand_t = np.asarray(cand_R), np.asarray(cand_t)
    # the refined ones must stay in the searched region
    inside = np.linalg.norm(cand_t - T0[:3, 3], axis=1) <= prm.radius + 0.02
    sc = _score(renderer, model, cand_R, cand_t, pix, y, tol, stand, others, prm.behind_weight).astype(float)
    sc[~inside] = -np.inf
    w = int(np.argmax(sc))
    if sc[w] <= s0 or sc[w] < prm.min_score:
        return T0, s0, s0
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = cand_R[w], cand_t[w]
    return T, float(sc[w]), s0
