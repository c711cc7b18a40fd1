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
   they rest on (the dominant plane, by RANSAC: :func:`plane_fit_ransac`, in
   inverse depth affine in the image; its normal is the "up" of the search)
   and the points that stand out of it. (A least-squares plane tilts by
   20-30 deg when the objects fill most of the region, a close, steep
   camera; the cup and bowl seen from above were then never found.) Pixels where another tracked object is
   expected (its current mean render, at or in front of the observed
   depth) are masked: touching objects do not steal each other's points.
2. **Hypotheses.** Translations on a grid in the support plane (``step``
   apart, within ``radius`` of the start) x yaw candidates about the
   plane's normal (``0, +-yaw, +-2 yaw, ...``) x two orientations: the
   start's, and the start's *levelled* onto the plane (:func:`levelled`:
   the object axis nearest to the plane's normal turned onto it, i.e. the
   object resting on a face, the nearest such pose to a tilted start),
   plus the start itself. A start 20-30 deg tilted rarely renders its rim
   or top where they are; the coarse score then never ranks it near the
   truth, and a few ICP steps do not untilt it.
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
   on a guess; the tracker then flags it lost). The result is *located*
   when its net score is at least ``located_share`` of its standing
   footprint: the filter may then restart narrow (the particle filter's
   ``located_spread``) instead of searching wide again.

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

__all__ = ["StartupParams", "plane_fit", "plane_fit_ransac", "levelled", "startup_search", "relock",
           "relative_noise", "tolerance"]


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
    ransac_plane: bool = True     # the support plane by RANSAC (else a robust least-squares fit)
    levelled: bool = True         # hypotheses also at the start's orientation levelled onto the plane
    located_share: float = 0.5    # located: net score >= this x the pose's standing footprint
    relock_every: int = 0         # frames between re-locks of a tracked object (0: off); see relock()
    relock_margin: float = 2.0    # a re-lock must beat the filter's pose by this net score
    relock_share: float = 0.05    # ... and by this share of its footprint
    relock_max_turn: float = 15.0  # deg: a re-lock turning the object more is refused
    relock_iterations: int = 6    # ICP steps of a re-lock
    relock_gate: float = 0.02     # m: its first ICP gate (shrinking to 5 mm)
    relock_min_support: float = 0.3  # only objects whose last support was at least this are re-locked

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


def plane_fit_ransac(grid, pix, depth_flat, inlier: float = 0.008, trials: int = 96, seed: int = 0):
    """The dominant plane among the observed pixels ``pix`` (the support the
    objects rest on), in the same form as :func:`plane_fit`: ``trials``
    three-pixel planes scored by their depth residuals truncated at
    ``inlier`` m (plus 0.5 % of the depth) (MSAC), plus one more per pixel
    seen behind the plane (objects stand in front of their support: a box's
    top, the table beyond it, is not it); the best is refined by
    :func:`plane_fit` on its inliers. Unlike a least-squares fit it does not
    tilt when the objects cover more of the region than the table does (a
    close camera, several objects); seeded, so the same frame gives the
    same plane. None when too few pixels."""
    pix = np.asarray(pix)
    if len(pix) < 12:
        return None
    A = np.column_stack([grid.dirs[pix, 0], grid.dirs[pix, 1], np.ones(len(pix))]).astype(np.float64)
    z = depth_flat[pix].astype(np.float64)
    w = 1.0 / z
    rng = np.random.default_rng(seed)
    tri = rng.integers(0, len(pix), (int(trials), 3))
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 0] != tri[:, 2]) & (tri[:, 1] != tri[:, 2])]
    if len(tri) == 0:
        return plane_fit(grid, pix, depth_flat)
    M = A[tri]                                             # (T, 3, 3)
    ok = np.abs(np.linalg.det(M)) > 1e-9
    if not ok.any():
        return plane_fit(grid, pix, depth_flat)
    C = np.linalg.solve(M[ok], w[tri[ok]][..., None])[..., 0]   # (T', 3)
    wb = C @ A.T                                           # (T', N) inverse depth of each plane
    with np.errstate(divide="ignore", invalid="ignore"):
        zp = np.where(wb > 1e-3, 1.0 / wb, np.inf)
    band = inlier + 0.005 * z[None]
    r = np.minimum(np.abs(zp - z[None]) / band, 1.0)
    # MSAC: truncated squared residuals (a plane tilted within the band costs
    # more than the true one); the support is behind what stands on it: a
    # plane with pixels seen behind it (a box's top, the table beyond it) pays
    # for each of them once more
    behind = z[None] > zp + band
    best = int(np.argmin((r * r).sum(axis=1) + behind.sum(axis=1)))
    keep = r[best] < 1.0
    coef = None
    for _ in range(3):
        # refit on the inliers, then take the inliers of the refit (a three-pixel
        # plane is coarse; its band may graze the objects' lowest points)
        if keep.sum() < 12:
            break
        coef = plane_fit(grid, pix[keep], depth_flat)
        if coef is None:
            break
        zq = plane_depth(grid, coef, pix)
        keep = np.abs(zq - z) <= 0.5 * (inlier + 0.005 * z)
    return coef if coef is not None else plane_fit(grid, pix, depth_flat)


def levelled(R, up):
    """``R`` turned by the smallest rotation that brings the object axis
    (+-x, +-y, +-z of the centred frame) nearest to ``up`` onto ``up``: the
    pose of an object resting on one of its faces on the support plane, the
    nearest one to the given, tilted start. (The yaw about ``up`` is kept.)"""
    ax = R.T @ up                                          # up in the object frame
    k = int(np.argmax(np.abs(ax)))
    a = np.zeros(3)
    a[k] = np.sign(ax[k])
    cur = R @ a                                            # that object axis in the camera frame
    v = np.cross(cur, up)
    s, c = np.linalg.norm(v), float(np.dot(cur, up))
    if s < 1e-9:
        return R
    return Rotation.from_rotvec(v / s * np.arctan2(s, c)).as_matrix() @ R


def plane_depth(grid, coef, pix):
    """Depth of the plane ``coef`` (:func:`plane_fit`) at flat pixels ``pix``."""
    wb = np.column_stack([grid.dirs[pix, 0], grid.dirs[pix, 1], np.ones(len(pix))]) @ coef
    return np.where(wb > 1e-3, 1.0 / np.maximum(wb, 1e-3), np.inf)


def relative_noise(depth_hw, min_pixels: int = 50):
    """The depth noise of one frame, relative to the depth (std of dz / z),
    measured on the frame itself: 1.4826 x the median absolute deviation
    (twice; the second time without values beyond 4 spreads) of the second
    differences of inverse depth along the image rows and columns, each
    scaled to ``z dw / sqrt(6)`` (``1/z`` is affine in the image on a plane,
    so its second difference is zero there and ``6 var(w)`` with white
    noise; depth edges, holes and spurious returns are outliers).
    ``depth_hw``: (H, W) metres, NaN = no return. None when fewer than
    ``min_pixels`` triples are seen.

    Why: the pixel tests (support, the start-up score, the re-lock) need a
    depth tolerance at least a few times the sensor's noise. A fixed
    ``tol(z)`` fitted to one sensor (the Kinect's axial model) rejects a
    fifth of a noisier sensor's pixels on the true surface (noise of 0.5 % of
    z: 5 mm at 1 m against a 6 mm tolerance). The residuals of the support
    plane fitted around each object measure the same where that fit is
    good, but read 1.2-1.5 % of z under 0.2 % Kinect noise from a low
    camera (pitch 12 deg: the surround is the neighbours' fronts, not the
    table); the second differences need no model of the scene."""
    d = np.asarray(depth_hw, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = 1.0 / d
    rows = (w[:-2] - 2.0 * w[1:-1] + w[2:]) * d[1:-1]
    cols = (w[:, :-2] - 2.0 * w[:, 1:-1] + w[:, 2:]) * d[:, 1:-1]
    r = np.concatenate([rows.reshape(-1), cols.reshape(-1)]) * (1.0 / np.sqrt(6.0))
    r = r[np.isfinite(r)]
    if len(r) < min_pixels:
        return None
    med = float(np.median(r))
    s = 1.4826 * float(np.median(np.abs(r - med)))
    r2 = r[np.abs(r - med) <= max(4.0 * s, 1e-6)]
    if len(r2) >= min_pixels:
        med = float(np.median(r2))
        s = 1.4826 * float(np.median(np.abs(r2 - med)))
    return s if np.isfinite(s) and s > 0 else None


def tolerance(z, support_tolerance, support_sigma_factor, rel_noise=None, noise_factor: float = 0.0):
    """The per-pixel depth tolerance at depth ``z``: the fixed floor
    ``support_tolerance + support_sigma_factor z^2``, raised to
    ``noise_factor`` x the measured noise ``rel_noise`` x z
    (:func:`relative_noise`) where that is larger (``noise_factor`` 0 or no
    ``rel_noise``: the floor)."""
    z = np.asarray(z, np.float64)
    tol = support_tolerance + support_sigma_factor * z * z
    if rel_noise is not None and noise_factor > 0 and np.isfinite(rel_noise):
        tol = np.maximum(tol, noise_factor * float(rel_noise) * z)
    return tol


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


def _icp(model, R, t, pts, prm, iterations=None, gate0=0.02):
    """Point-to-plane ICP of one hypothesis (R, t: T_cam_center) to the observed points
    (``iterations`` steps, default ``icp_iterations``, the gate shrinking from ``gate0`` to 5 mm)."""
    P, N, tree = _surface_points(model, prm.model_points)
    gates = np.geomspace(gate0, 0.005, max(int(prm.icp_iterations if iterations is None else iterations), 1))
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
                   support_tolerance=0.003, support_sigma_factor=0.003, extra=(), noise_factor=0.0,
                   rel_noise=None):
    """(T_cam_center 4x4, its score, the start's score, located): the best pose around
    ``T0`` (see the module docstring); ``others_depth`` (H*W,): the other
    objects' expected depth (inf: none); ``extra``: more 4x4 candidates
    (refined and scored with the rest, e.g. an earlier pass's result);
    ``noise_factor`` > 0: the fine tolerance is at least that many times the
    frame's measured noise ``rel_noise`` (:func:`tolerance`)."""
    T0 = np.asarray(T0, float)
    reach = model.radius + prm.radius + 0.01
    pix = grid.roi(T0[:3, 3], reach)
    if len(pix) == 0:
        return T0, 0.0, 0.0, False
    pix = pix[np.isfinite(depth_flat[pix])]
    if len(pix) < 10:
        return T0, 0.0, 0.0, False
    y = depth_flat[pix].astype(np.float64)
    tol = tolerance(y, support_tolerance, support_sigma_factor, rel_noise, noise_factor)
    others = others_depth[pix]
    claimed = np.isfinite(others) & (y > others - 0.02)
    coef = plane_fit_ransac(grid, pix[~claimed], depth_flat) if prm.ransac_plane else \
        plane_fit(grid, pix[~claimed], depth_flat)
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
    bases = [T0[:3, :3]]
    if prm.levelled and coef is not None:
        Rl = levelled(T0[:3, :3], up)
        if np.arccos(np.clip((np.trace(Rl.T @ T0[:3, :3]) - 1) / 2, -1, 1)) > np.deg2rad(2.0):
            bases.append(Rl)
    Rs, ts = [], []
    for a, b in offs:
        tt = T0[:3, 3] + a * e1 + b * e2
        for r in Ry:
            for r0 in bases:
                Rs.append(r @ r0)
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
        T, score = T0, s0
    else:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cand_R[w], cand_t[w]
        score = float(sc[w])
    return T, score, s0, _located(renderer, model, T, pix, y, tol, claimed, others, score, prm)


def _located(renderer, model, T, pix, y, tol, claimed, others, score, prm) -> bool:
    """Whether the depth supports ``T`` well: a net score of at least
    ``located_share`` of the pixels where its render stands out, unclaimed,
    in front of the others (and at least ``min_score``)."""
    if score < prm.min_score:
        return False
    d = renderer.render(model, T[None, :3, :3], T[None, :3, 3], pix)[0]
    fp = np.isfinite(d) & (d < others) & ~claimed
    return bool(fp.any() and score >= prm.located_share * np.count_nonzero(fp))


def relock(grid, renderer, model, T, depth_flat, others_depth, prm: StartupParams,
           support_tolerance=0.003, support_sigma_factor=0.003, coef=None, noise_factor=0.0, rel_noise=None):
    """(T_cam_center, its score, the given pose's score): a few ICP steps
    from a tracked object's current pose ``T`` on its standing, unclaimed
    points (as in :func:`startup_search`, without the hypothesis grid),
    kept only when it beats ``T`` by ``relock_margin`` net pixels and
    ``relock_share`` of its footprint (fine score) and turns it by at most
    ``relock_max_turn``.

    Why: a filter's estimate drifts in the directions the depth barely
    constrains frame by frame (the yaw of a teapot or a cup: the spout or
    the handle is a few pixels of a frame's budget, and the particle
    filter's random walk and the occlusion process absorb them), while a
    registration on all the object's points sees them at once. The filter
    keeps its spread; only its mean is moved (``_shift_block``). ``coef``:
    the support plane (:func:`plane_fit` form) when the caller has one (the
    tracker's support test fits it anyway), else it is fitted here; ICP
    runs ``relock_iterations`` steps (the pose is close already).
    ``noise_factor`` > 0: the tolerance is at least that many times the
    frame's measured noise ``rel_noise`` (:func:`tolerance`)."""
    T = np.asarray(T, float)
    pix = grid.roi(T[:3, 3], model.radius + 0.02)
    if len(pix) == 0:
        return T, 0.0, 0.0
    pix = pix[np.isfinite(depth_flat[pix])]
    if len(pix) < 10:
        return T, 0.0, 0.0
    y = depth_flat[pix].astype(np.float64)
    others = others_depth[pix]
    claimed = np.isfinite(others) & (y > others - 0.02)
    if coef is None:
        coef = plane_fit_ransac(grid, pix[~claimed], depth_flat)
    if coef is None:
        return T, 0.0, 0.0
    bg = plane_depth(grid, coef, pix)
    tol = tolerance(y, support_tolerance, support_sigma_factor, rel_noise, noise_factor)
    stand = (y < bg - tol - prm.stand_margin) & ~claimed
    pts = (grid.dirs[pix] * y[:, None])[stand]
    if len(pts) < 6:
        return T, 0.0, 0.0
    R1, t1 = _icp(model, T[:3, :3], T[:3, 3], pts, prm, iterations=prm.relock_iterations, gate0=prm.relock_gate)
    if not (np.all(np.isfinite(R1)) and np.all(np.isfinite(t1))):
        return T, 0.0, 0.0
    d = renderer.render(model, np.stack([T[:3, :3], R1]), np.stack([T[:3, 3], t1]), pix)
    front = np.isfinite(d) & (d < others[None, :])
    match = front & (np.abs(y[None] - d) <= tol[None]) & stand[None]
    behind = front & (y[None] > d + tol[None])
    sc = (match.sum(axis=1) - prm.behind_weight * behind.sum(axis=1)).astype(float)
    # significant: by relock_margin net pixels and relock_share of the footprint (a near-symmetric
    # object's yaw, a cup's, is weakly seen: small score noise must not walk it round);
    # and a bounded turn (a larger one is an ambiguity, not a drift)
    fp = np.count_nonzero(front[0] & ~claimed)
    turn = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3].T @ R1) - 1.0) / 2.0, -1.0, 1.0)))
    if sc[1] < sc[0] + max(prm.relock_margin, prm.relock_share * fp) or turn > prm.relock_max_turn:
        return T, float(sc[0]), float(sc[0])
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R1, t1
    return out, float(sc[1]), float(sc[0])
