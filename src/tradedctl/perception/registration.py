"""Initial object poses from a masked depth cloud: ``mask_pose`` and
``mesh_pose`` (paper, "Automated Object Tracker Initialization").

* ``mask_pose``: the centroid of the masked depth points plus the paper's
  2 cm offset along the camera z axis (the visible surface is in front of
  the object's centre), no rotation (identity in the camera frame).
* ``mesh_pose``: rigid coherent point drift (Myronenko & Song 2010) of the
  masked cloud against points sampled from the labelled mesh, initialised
  at the centroid, run from several initial rotations; the hypothesis that
  best explains the depth image wins.

CPD is written here (``cpd_rigid``, ~40 lines of numpy; the tests check
it against ``pycpd.RigidRegistration``) for two reasons: pycpd 2.0.0
always estimates a scale, which shrinks the model onto a partial view, and
it runs one hypothesis at a time in Python; a batched fixed-scale version
runs all initial rotations of an object as one array program, which is
what keeps seven objects within the 1 s budget (probreg needs a source
build here). The observed cloud is CPD's data ``X`` and the posed model
points are the GMM centroids ``Y``: every observed point must be explained
by some model point, model points on the hidden back side simply get no
responsibility — that is what makes it work on single-view, partial data.

Robustness to symmetric and partial views:
* several initial rotations: yaw steps about the table's up axis when the
  caller knows it (``up_cam``, the base z axis in the camera frame — the
  objects rest on the table), else the 24 rotations of the cube group;
* a coarse pass (few points, few iterations) for every hypothesis, then the
  best few are refined with more points;
* hypotheses are scored by the mean observed-to-model distance plus a
  free-space term: posed model points that face the camera and project
  into the image must not lie clearly in front of the measured depth there
  (which rejects poses that put e.g. a handle where the camera sees table).
  Symmetric objects give equally good hypotheses; any of them is right
  under ADD-S.

Symmetry-aware orientation (issue 17: the yaw of the teapot's spout and
handle, the jug's and cup's handles and the lego studs). With the depth
image, the camera and the detection mask at hand, every hypothesis is also
scored by *rendering* it (:func:`render_score`): the densely sampled posed
mesh is splatted into a z-buffer over the mask's neighbourhood (at a cell
size matched to the point spacing) and compared with the measured depth
pixel by pixel: inside the mask the depth must agree (truncated at 2 cm),
mask pixels the model does not cover are unexplained, and model pixels
outside the mask where the camera sees *farther* than the model (table,
floor, nothing) are free-space violations; where something nearer hides
the model (an arm, a neighbour) nothing is charged, so partly hidden
objects keep their score. A handle or spout put on the wrong side costs
both its unexplained pixels and its violations, which the mean 3-D
distance hardly sees (a handle is ~5 % of the points). With the up axis
known the search runs over 24 yaws (15 deg) projected upright, the best
few are refined by CPD and rescored, and the winner is polished by a local
yaw search (+-8 deg). Written here rather than taken from a renderer
(pyrender/OpenGL) because it must run a few hundred hypotheses a second on
a CPU inside the 1 s budget; a point z-buffer in numpy does.

The handle term (issue 17, session 8). A handle is thin (the cup's is 1 cm wide, ~5 % of the
surface) and the detector's mask often leaves it out, so the per-cell score above hardly sees it:
a handle outside the mask costs nothing where the camera sees it and nothing where it is hidden,
and the yaws that hide it behind the body tied with the true one (the cup's rotation p90 was
28-93 deg). The symmetry-breaking features (:func:`feature_index`: the surface points outside the
body of revolution, found from the mesh) are therefore scored on their own, at their own pixels
of the full-resolution depth, mask or not: exposed feature points where the depth agrees support
the pose, exposed points where the camera sees past them (table, floor) violate it, points hidden
behind the body or behind a nearer surface say nothing. Where no yaw shows the feature, the yaws
that keep it hidden (judged with the camera's actual pose and the measured depth) explain the
view equally well: the middle of their run is taken, the choice that bounds the error by half the
run, after a finer look at the run's ends, where a handle that just peeks out past the body fixes
the yaw.

Silhouette alignment (issue 17, session 10). The coarse yaws are placed by translation-only ICP,
which slides along a partial view (a brick half hidden or half masked, a cup cut by a neighbour):
the nearest-point fit hardly changes while the model moves 1-3 cm, and the best coarse yaw then
explains the mask badly. Where even the best one leaves the render term above ``ALIGN_GATE``, every
yaw is moved, round by round, by :meth:`RenderContext.visible_shift` (the mask's cells' centroid
minus that of the cells where the posed model is seen and not hidden by a nearer surface; both
pixel-uniform on the same grid) and keeps the best-scoring translation it has had.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tradedctl.geometry import make_pose
from tradedctl.scene.catalogue import load_mesh, spec

MASK_Z_OFFSET = 0.02


#: exp(x) is exactly 0.0 in float64 for every x below this (the least subnormal is exp(-744.4))
EXP_ZERO = -746.0
#: cpd_rigid's E-step exponentials in float32 (the exponent computed in float64, its exp rounded to
#: float32: numpy's float32 exp is vectorised, ~6.5x faster here; entries below exp(-103) become 0,
#: against the outlier term's (2 pi sigma^2)^1.5 w / (1 - w) M / N of 1e-8 or more). Session 11:
#: 15 iterations for 3 poses x 150 x 225 points 62 -> 34 ms; on the cached detections of world
#: seeds 120-123 (head and pitch 30, 560 entries) the poses move by at most 3.8e-9 (37 entries over
#: 1e-9, none over 1e-6: no choice of a candidate changed); False: the float64 exps (EXP_ZERO)
CPD_EXP32 = True


def cpd_rigid(X, Y, R0, t0, iterations: int = 20, w: float = 0.1, sigma2=None):
    """Rigid CPD (Myronenko & Song 2010, Fig. 2) with the scale fixed at 1,
    run for a batch of H initial poses at once.

    X (N, 3) data (the observed cloud), Y (M, 3) GMM centroids (model
    points, object frame), R0 (H, 3, 3) / t0 (H, 3) initial poses mapping
    Y into X's frame (``x ~ R y + t``). Returns (R (H, 3, 3), t (H, 3),
    sigma2 (H,)). Same E-step (uniform outlier weight ``w``) and M-step as
    ``pycpd.RigidRegistration``, minus the scale update (see module doc)."""
    X = np.asarray(X, float)
    Y = np.asarray(Y, float)
    R = np.array(R0, float).reshape(-1, 3, 3)
    t = np.array(t0, float).reshape(-1, 3)
    N, D = X.shape
    M = Y.shape[0]
    xx = np.sum(X * X, axis=1)
    # -2 X: the cross term comes out of the product already scaled (a power of two: the same
    # numbers, bit for bit, one pass over the (H, N, M) array fewer)
    Xm2 = -2.0 * X
    # layout (H, N, M): the normalisation over the centroids runs along the
    # contiguous last axis
    TY = Y[None] @ R.transpose(0, 2, 1) + t[:, None, :]            # (H, M, 3)

    def neg_half_d2(TY, s2):
        d2 = Xm2[None] @ TY.transpose(0, 2, 1)                      # (H, N, M)
        d2 += xx[None, :, None]
        d2 += np.sum(TY * TY, axis=2)[:, None, :]
        np.maximum(d2, 0.0, out=d2)
        d2 *= (-0.5 / s2)[:, None, None]
        return d2

    if sigma2 is None:
        s2 = -2.0 * neg_half_d2(TY, np.full(R.shape[0], 1.0)).mean(axis=(1, 2)) / D
    else:
        s2 = np.full(R.shape[0], float(sigma2))
    for _ in range(int(iterations)):
        e = neg_half_d2(TY, s2)
        if CPD_EXP32:
            P = np.exp(e.astype(np.float32)).astype(np.float64)
        else:
            # float64: exp underflows to exactly 0 below EXP_ZERO, and libm's underflow path is ~3x
            # slower than its normal one: those entries are left 0 (the same P, bit for bit;
            # session 11: 15 iterations for 3 poses x 150 x 225 points, 72 -> 62 ms)
            P = np.zeros_like(e)
            np.exp(e, out=P, where=e > EXP_ZERO)
        c = (2.0 * np.pi * s2) ** (D / 2.0) * w / (1.0 - w) * M / N
        den = P.sum(axis=2) + c[:, None]                            # (H, N)
        den[den == 0] = np.finfo(float).eps
        P /= den[:, :, None]
        Pt1 = P.sum(axis=2)                                         # (H, N)
        P1 = P.sum(axis=1)                                          # (H, M)
        Np = np.maximum(Pt1.sum(axis=1), 1e-12)                     # (H,)
        muX = (Pt1 @ X) / Np[:, None]
        muY = (P1 @ Y) / Np[:, None]
        PY = P @ Y                                                  # (H, N, 3)
        A = np.einsum("nd,hne->hde", X, PY) - Np[:, None, None] * muX[:, :, None] * muY[:, None, :]
        U, _, Vt = np.linalg.svd(A)
        C = np.ones((R.shape[0], 3))
        C[:, 2] = np.linalg.det(U @ Vt)
        R = (U * C[:, None, :]) @ Vt
        t = muX - np.einsum("hij,hj->hi", R, muY)
        TY = Y[None] @ R.transpose(0, 2, 1) + t[:, None, :]
        xPx = np.einsum("hn,hn->h", Pt1, np.sum((X[None] - muX[:, None, :]) ** 2, axis=2))
        yPy = np.einsum("hm,hm->h", P1, np.sum((Y[None] - muY[:, None, :]) ** 2, axis=2))
        trRA = np.einsum("hij,hij->h", R, A)
        s2 = np.maximum((xPx - 2.0 * trRA + yPy) / (Np * D), 1e-8)
    return R, t, s2


@lru_cache(maxsize=None)
def model_points(name: str, n: int = 2000, seed: int = 0) -> np.ndarray:
    """(n, 3) points sampled uniformly on the object's mesh surface (object
    frame), with their outward normals as ``model_normals``. Cached."""
    return _sample(name, n, seed)[0]


@lru_cache(maxsize=None)
def _sample(name, n, seed):
    import trimesh
    mesh = load_mesh(name)
    pts, fidx = trimesh.sample.sample_surface(mesh, n, seed=seed)
    normals = mesh.face_normals[fidx]
    return np.asarray(pts, float), np.asarray(normals, float)


def model_normals(name: str, n: int = 2000, seed: int = 0) -> np.ndarray:
    return _sample(name, n, seed)[1]


#: Dense model points for render_score, and the truncation / margins of its terms (m).
RENDER_POINTS = 8000
RENDER_TRUNC = 0.02
RENDER_MARGIN = 0.01
#: The symmetry-breaking features of an object without symmetry (the cup's handle, the teapot's
#: spout and handle, the jug's handle and spout): the surface points farther from the z axis than
#: the body's radius at their height plus FEATURE_GAP (see feature_index); their evidence is
#: ``RenderContext._features`` (tolerances in m: a feature point counts as the model's nearest
#: surface within FEATURE_SELF, agrees with the depth within FEATURE_AGREE, is seen past where even
#: the nearest depth within FEATURE_WINDOW pixels is FEATURE_FREE farther, and, in front of the
#: body, is told from it only where the body is FEATURE_TOLD behind it). Scored with
#: FEATURE_WEIGHT (m per share of the feature points). The feature counts as seen where some yaw's
#: support exceeds its violations by FEATURE_SEEN; else the yaws that keep it hidden (exposed share
#: below FEATURE_HIDDEN) are equally good and the middle of their run is taken, unless a finer look
#: at the run's ends finds the feature peeking out (support above violations by FEATURE_PEEK); a
#: run shorter than FEATURE_RUN coarse steps is no hidden feature (a poor view of a teapot). Where
#: no hidden run is taken, the FEATURE_HALF best coarse basins are also tried half a step either
#: side. Chosen on the development scenes of ``initialization`` seeds 5 and 100-103 (cached
#: detections; never the report seeds 0 and 1).
FEATURE_GAP = 0.005
FEATURE_SELF = 0.004
FEATURE_AGREE = 0.01
FEATURE_FREE = 0.015
FEATURE_TOLD = 0.02
FEATURE_WINDOW = 5
FEATURE_WEIGHT = 0.03
FEATURE_SEEN = 0.03
FEATURE_HIDDEN = 0.03
FEATURE_PEEK = 0.01
FEATURE_RUN = 3
FEATURE_HALF = 4


@lru_cache(maxsize=None)
def _render_points(name: str):
    """Dense surface points and their mean spacing (m) for splatting."""
    import trimesh
    pts, nrm = _sample(name, RENDER_POINTS, 1)
    area = float(load_mesh(name).area)
    return pts, nrm, float(np.sqrt(area / RENDER_POINTS))


@lru_cache(maxsize=None)
def _feature_points(name: str):
    """(indices into the dense render points, the body's radius at each one's height) of ``name``'s
    symmetry-breaking features, or None (see :func:`feature_index`)."""
    if spec(name).symmetry != "none":
        return None
    pts = _render_points(name)[0]
    r = np.hypot(pts[:, 0], pts[:, 1])
    # the body's radius at each height (1 cm slices): the median over 30-degree sectors of the
    # sector's outermost point (an inner wall, a handle or a spout in a few sectors do not move it)
    level = np.floor(pts[:, 2] / 0.01).astype(int)
    sector = np.floor((np.arctan2(pts[:, 1], pts[:, 0]) + np.pi) / (np.pi / 6)).astype(int) % 12
    body = np.full(len(pts), np.inf)
    for h in np.unique(level):
        at = level == h
        outer = [r[at & (sector == k)].max() for k in range(12) if np.count_nonzero(at & (sector == k)) >= 3]
        if len(outer) >= 6:
            body[at] = np.median(outer)
    idx = np.nonzero(r > body + FEATURE_GAP)[0]
    return (idx, body[idx]) if len(idx) else None


def feature_index(name: str):
    """Indices into the dense render points of ``name``'s symmetry-breaking features: the points
    farther from the z axis than the body's radius at their height plus FEATURE_GAP; None for an
    object with a declared symmetry (or none found)."""
    f = _feature_points(name)
    return None if f is None else f[0]


def feature_surface(name: str):
    """(points (F, 3), outward normals (F, 3)) of ``name``'s features in the object frame, or None."""
    idx = feature_index(name)
    if idx is None:
        return None
    pts, nrm, _ = _render_points(name)
    return pts[idx], nrm[idx]


class RenderContext:
    """The measured depth and mask around one detection, on a grid of cells matched to the model's
    point spacing (see the module doc); ``score(R, t)`` for a batch of poses."""

    def __init__(self, name, depth, camera, mask, centroid):
        self.name = name
        pts, nrm, spacing = _render_points(name)
        self.pts, self.nrm = pts.astype(np.float32), nrm.astype(np.float32)   # float32: ~2x faster
        self.pts_t, self.nrm_t = np.ascontiguousarray(self.pts.T), np.ascontiguousarray(self.nrm.T)
        z = max(float(centroid[2]), 0.2)
        self.s = s = max(1, int(np.ceil(1.25 * spacing * camera.fx / z)))
        h, w = depth.shape
        r_px = 0.75 * float(np.linalg.norm(spec(name).extents)) * camera.fx / z
        ys, xs = np.nonzero(mask)
        u0 = int(max(0, min(xs.min(), camera.project(centroid[None])[0, 0] - r_px) - 2 * s))
        v0 = int(max(0, min(ys.min(), camera.project(centroid[None])[0, 1] - r_px) - 2 * s))
        u1 = int(min(w, max(xs.max() + 1, camera.project(centroid[None])[0, 0] + r_px) + 2 * s))
        v1 = int(min(h, max(ys.max() + 1, camera.project(centroid[None])[0, 1] + r_px) + 2 * s))
        self.u0, self.v0 = u0, v0
        self.d = np.asarray(depth[v0:v1:s, u0:u1:s], float)
        self.m = np.asarray(mask[v0:v1:s, u0:u1:s], bool)
        self.gh, self.gw = self.d.shape
        self.camera = camera
        self.n_mask = max(1, int(self.m.sum()))
        d = np.where(np.isfinite(self.d), self.d, np.inf)   # no return: seen "infinitely far"
        self.d_inf = d
        # the cells' viewing rays (x / z, y / z at the sampled pixel), and the mask's cells that
        # clean_cloud keeps (within the object's half diagonal + 1 cm of the cleaned cloud's mean
        # ``centroid``: a mask that spills onto a nearer occluder does not pull the silhouette)
        self._cell_x = (u0 + s * np.arange(self.gw) - camera.cx) / camera.fx
        self._cell_y = (v0 + s * np.arange(self.gh) - camera.cy) / camera.fy
        dm = np.where(np.isfinite(self.d), self.d, 0.0)
        cells = np.stack([self._cell_x[None, :] * dm, self._cell_y[:, None] * dm, dm], axis=2)
        near = np.linalg.norm(cells - np.asarray(centroid, float), axis=2) < 0.5 * float(np.linalg.norm(spec(name).extents)) + 0.01
        self._mc = self.m & np.isfinite(self.d) & near
        self._mc_sum = cells[self._mc].sum(axis=0)
        self._mc_n = int(self._mc.sum())
        f = _feature_points(name)
        self.fidx, self.fbody = (None, None) if f is None else f
        if self.fidx is not None:
            # the features are thin (a 1 cm handle is a few pixels): they are read at their own
            # pixel of the full-resolution depth, and "seen past" only where even the nearest
            # surface within FEATURE_WINDOW pixels is farther
            from scipy.ndimage import minimum_filter
            full = np.asarray(depth[v0:v1, u0:u1], float)
            full = np.where(np.isfinite(full), full, np.inf)
            self.fd = full
            self.fd_near = minimum_filter(full, size=int(FEATURE_WINDOW), mode="nearest")
            self.fm = np.asarray(mask[v0:v1, u0:u1], bool)

    def visible_shift(self, R, t) -> np.ndarray:
        """(H, 3) the move that puts each pose's visible silhouette on the mask: the centroid of the
        mask's cells (back-projected at the measured depth) minus the centroid of the cells where
        the posed model would be seen (at the model's depth; cells where a nearer measured surface
        hides the model are left out, so an occluder does not pull). Both are pixel-uniform on the
        same grid, which the observed cloud's nearest-point fit (sliding along a partial view of a
        long brick or a cut body) is not."""
        R = np.asarray(R, float).reshape(-1, 3, 3)
        t = np.asarray(t, float).reshape(-1, 3)
        return self._shift(self.zbuffer(R, t))

    def _shift(self, zb):
        seen = np.isfinite(zb) & ~(self.d_inf[None] < zb - RENDER_TRUNC)
        cnt = seen.sum(axis=(1, 2))
        zs = np.where(seen, zb, np.float32(0.0))
        model = np.stack([np.einsum("hij,j->h", zs, self._cell_x), np.einsum("hij,i->h", zs, self._cell_y),
                          zs.sum(axis=(1, 2))], axis=1) / np.maximum(cnt, 1)[:, None]
        # the observed side: the mask's kept cells, and the cells outside the mask where the model
        # is seen and the depth agrees (a mask that leaves part of the object out)
        with np.errstate(invalid="ignore"):      # inf - inf where neither sees anything
            extra = seen & ~self._mc[None] & (np.abs(self.d_inf[None] - zb) < RENDER_TRUNC)
        de = np.where(extra, self.d_inf[None], 0.0)
        ne = extra.sum(axis=(1, 2)) + self._mc_n
        obs = (self._mc_sum[None] + np.stack([np.einsum("hij,j->h", de, self._cell_x),
                                              np.einsum("hij,i->h", de, self._cell_y), de.sum(axis=(1, 2))],
                                             axis=1)) / np.maximum(ne, 1)[:, None]
        out = obs - model
        out[(cnt == 0) | (ne == 0)] = 0.0
        return out

    def _project(self, R, t):
        """Posed dense points of a batch of poses: depth z (H, n), grid cells (iu, iv), the mask
        ``ok`` of the points that face the camera and fall on the grid, and their x, y (H, n)."""
        cam, s = self.camera, self.s
        H = R.shape[0]
        # one matrix product for every pose and coordinate: rows c * H + h of (3H, 3) @ (3, n) are
        # coordinate c of pose h (a batched (H, n, 3) @ (3, 3) product is several times slower)
        Rs = np.ascontiguousarray(R.transpose(1, 0, 2).reshape(3 * H, 3), dtype=np.float32)
        P = (Rs @ self.pts_t).reshape(3, H, -1)
        P += t.T.astype(np.float32)[:, :, None]
        Nn = (Rs @ self.nrm_t).reshape(3, H, -1)
        x, y, z = P[0], P[1], P[2]
        # back faces cannot be nearest: culled (with a tolerance for thin parts and bad normals)
        front = Nn[0] * x + Nn[1] * y + Nn[2] * z < 0.2 * z
        zc = np.maximum(z, np.float32(1e-3))
        iu = np.floor(x * np.float32(cam.fx / s) / zc + np.float32((cam.cx - self.u0 + 0.5) / s)).astype(np.int64)
        iv = np.floor(y * np.float32(cam.fy / s) / zc + np.float32((cam.cy - self.v0 + 0.5) / s)).astype(np.int64)
        ok = front & (iu >= 0) & (iu < self.gw) & (iv >= 0) & (iv < self.gh) & (z > 0.05)
        return z, iu, iv, ok, (x, y)

    def zbuffer(self, R, t, projected=None):
        """(H, gh, gw) nearest model depth per cell (inf = no model)."""
        z, iu, iv, ok, _ = self._project(R, t) if projected is None else projected
        H = R.shape[0]
        zb = np.full(H * self.gh * self.gw, np.inf, np.float32)
        hidx = np.broadcast_to(np.arange(H)[:, None], z.shape)
        flat = ((hidx * self.gh + iv) * self.gw + iu)[ok]
        # z-buffer: the nearest point of each cell. np.minimum.at (numpy >= 1.25 made ufunc.at fast:
        # with numpy 2.4, 36 poses x 8000 points, 5.3-6.2 ms against 18.6-20.9 ms for sorting far to
        # near and a fancy assignment, session 11); the same buffer, bit for bit
        np.minimum.at(zb, flat, z[ok])
        return zb.reshape(H, self.gh, self.gw)

    def terms(self, R, t, shift: bool = False):
        """The render score (H,) of :meth:`score` and the feature evidence (:class:`FeatureTerms`,
        None for an object without features) of a batch of poses, from one projection; with
        ``shift``, also :meth:`visible_shift` (H, 3) from the same z-buffer."""
        R = np.asarray(R, float).reshape(-1, 3, 3)
        t = np.asarray(t, float).reshape(-1, 3)
        proj = self._project(R, t)
        zb = self.zbuffer(R, t, proj)
        sil = np.isfinite(zb)
        d = self.d_inf[None]
        m = self.m[None]
        both = sil & m
        err = np.where(both, np.minimum(np.abs(np.where(np.isfinite(d), d, 10.0) - zb), RENDER_TRUNC)
                       / RENDER_TRUNC, 0.0)
        unexplained = m & ~sil
        violation = sil & ~m & (d > zb + RENDER_MARGIN)
        tot = err.sum(axis=(1, 2)) + unexplained.sum(axis=(1, 2)) + violation.sum(axis=(1, 2))
        out = (tot / self.n_mask, self._features(zb, proj, R, t))
        return out + (self._shift(zb),) if shift else out

    def score(self, R, t) -> np.ndarray:
        """(H,) render score: mean per mask cell of the depth disagreement (truncated, 0..1),
        the unexplained mask cells (1 each) and the free-space violations (1 each)."""
        return self.terms(R, t)[0]

    def _features(self, zb, proj, R, t):
        """Where the posed feature points (handle, spout) would be seen, what the camera saw there:
        a feature point is *exposed* where it is the model's nearest surface in its cell (not behind
        the body) and the measured depth there is not nearer (nothing hides it); exposed points are
        *supported* where the measured depth agrees (within FEATURE_AGREE, mask or not: a detector's
        mask often drops a thin handle) and *violated* where the camera sees past them (farther by
        FEATURE_FREE: the table, the floor). Counts as shares of the object's feature points."""
        if self.fidx is None:
            return None
        z, iu, iv, ok = (a[:, self.fidx] for a in proj[:4])
        x, y = (a[:, self.fidx] for a in proj[4])
        H = z.shape[0]
        iu_c, iv_c = np.clip(iu, 0, self.gw - 1), np.clip(iv, 0, self.gh - 1)
        hidx = np.broadcast_to(np.arange(H)[:, None], z.shape)
        zb_at = zb[hidx, iv_c, iu_c]
        front = ok & (z <= zb_at + FEATURE_SELF)
        zc = np.maximum(z, np.float32(1e-3))
        cam = self.camera
        pu = np.round(x * np.float32(cam.fx) / zc + np.float32(cam.cx - self.u0)).astype(np.int64)
        pv = np.round(y * np.float32(cam.fy) / zc + np.float32(cam.cy - self.v0)).astype(np.int64)
        pu = np.clip(pu, 0, self.fd.shape[1] - 1)
        pv = np.clip(pv, 0, self.fd.shape[0] - 1)
        d = self.fd[pv, pu]
        dn = self.fd_near[pv, pu]
        exposed = front & ~(d < z - FEATURE_AGREE)
        agree = (np.abs(d - z) < FEATURE_AGREE) | (np.abs(dn - z) < FEATURE_AGREE)
        # outside the mask a feature is supported only off the body: a detector's mask leaves out a
        # thin handle sticking out past the body, but not one in front of the body, where a
        # surface at the handle's depth outside the mask is something else hiding the object
        # (the body is taken as the body of revolution; the test is the viewing ray's closest
        # approach to the object's axis beyond the point, in the table plane)
        c_o = -np.einsum("hji,hj->hi", R, t)                        # camera centre, object frame
        p_o = self.pts[self.fidx]
        dxy = p_o[None, :, :2] - c_o[:, None, :2]
        s_ = -np.sum(p_o[None, :, :2] * dxy, axis=2) / np.maximum(np.sum(dxy * dxy, axis=2), 1e-12)
        closest = np.hypot(*(p_o[None, :, :2] + np.maximum(s_, 0.0)[..., None] * dxy).transpose(2, 0, 1))
        before_body = (s_ > 0) & (closest < self.fbody[None])
        # in front of the body a feature point is told from the body only where the body's surface
        # is more than FEATURE_TOLD behind it along the ray (the ray enters the body's circle at
        # p + e (p - c), at depth z (1 + e)); nearer than that, agreement says nothing
        a2 = np.maximum(np.sum(dxy * dxy, axis=2), 1e-12)
        b2 = np.sum(p_o[None, :, :2] * dxy, axis=2)
        c2 = np.sum(p_o[:, :2] ** 2, axis=1)[None] - self.fbody[None] ** 2
        e = (-b2 - np.sqrt(np.maximum(b2 * b2 - a2 * c2, 0.0))) / a2
        told = ~before_body | (z * e > FEATURE_TOLD)
        support = exposed & agree & told & (self.fm[pv, pu] | ~before_body)
        viol = exposed & np.isfinite(dn) & (dn > z + FEATURE_FREE)
        n = float(len(self.fidx))
        return FeatureTerms(exposed.sum(1) / n, support.sum(1) / n, viol.sum(1) / n)


@dataclass
class FeatureTerms:
    """Per hypothesis (H,): the shares of the feature points exposed to the camera, supported by the
    measured depth and violated by it (see ``RenderContext._features``)."""
    exposed: np.ndarray
    support: np.ndarray
    viol: np.ndarray

    def cost(self) -> np.ndarray:
        return self.viol - self.support


def mask_pose(points_cam, z_offset: float = MASK_Z_OFFSET) -> np.ndarray:
    """Centroid of the masked points + ``z_offset`` along camera z, identity
    rotation; a 4x4 ``T_camera_object``."""
    P = np.asarray(points_cam, dtype=float).reshape(-1, 3)
    if P.shape[0] == 0:
        raise ValueError("no depth points in the mask")
    c = P.mean(axis=0)
    c[2] += z_offset
    return make_pose(np.eye(3), c)


def clean_cloud(points_cam, name: str) -> np.ndarray:
    """Drop mask-edge outliers: points farther from the median than the
    object's half diagonal (plus a margin)."""
    P = np.asarray(points_cam, dtype=float).reshape(-1, 3)
    if P.shape[0] < 10:
        return P
    r = 0.5 * float(np.linalg.norm(spec(name).extents)) + 0.01
    med = np.median(P, axis=0)
    keep = np.linalg.norm(P - med, axis=1) < r
    return P[keep] if keep.sum() >= 10 else P


def _cube_group():
    rots = []
    for R in Rotation.create_group("O").as_matrix():
        rots.append(R)
    return np.array(rots)


def _up_rotations(up_cam, n_yaw):
    """Rotations R_cam_obj whose object z axis is ``up_cam``, at n_yaw yaws."""
    z = np.asarray(up_cam, float)
    z = z / np.linalg.norm(z)
    a = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = a - z * (a @ z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    B = np.column_stack([x, y, z])
    out = []
    for k in range(n_yaw):
        c, s = np.cos(2 * np.pi * k / n_yaw), np.sin(2 * np.pi * k / n_yaw)
        out.append(B @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]))
    return np.array(out)


@dataclass
class MeshPoseResult:
    T: np.ndarray          # 4x4 T_camera_object
    score: float           # lower is better (m)
    fit: float             # mean observed-to-model distance (m)
    hypotheses: int
    #: how far the yaw can be trusted (deg): where the symmetry-breaking feature (the cup's handle) is
    #: not seen and a run of yaws that keep it hidden explain the view equally well, half that run's
    #: width (the middle is returned, so the yaw error is at most this); 180 where the yaws that keep
    #: it hidden form two disjoint runs (a neighbour hides it too: the view does not say which run);
    #: 0 where the view fixes the yaw (up to the object's declared symmetry)
    yaw_spread: float = 0.0


def _score(T, name, obs, obs_tree_unused, depth, camera, n_model=400, margin=0.01):
    pts = model_points(name)[:n_model]
    nrm = model_normals(name)[:n_model]
    R, t = T[:3, :3], T[:3, 3]
    P = pts @ R.T + t
    fit = float(np.mean(cKDTree(P).query(obs, k=1)[0]))
    viol = 0.0
    if depth is not None and camera is not None:
        N = nrm @ R.T
        front = np.einsum("ij,ij->i", N, P) < 0  # normal faces the camera
        Q = P[front & (P[:, 2] > 0.05)]
        if Q.shape[0]:
            uv = camera.project(Q)
            u = np.round(uv[:, 0]).astype(int)
            v = np.round(uv[:, 1]).astype(int)
            h, w = depth.shape
            ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
            d = np.full(Q.shape[0], np.nan)
            d[ok] = depth[v[ok], u[ok]]
            good = np.isfinite(d)
            if good.any():
                viol = float(np.mean(Q[good, 2] < d[good] - margin))
    return fit + 0.02 * viol, fit


#: Yaw steps of the rendered search by symmetry class: (range of distinct yaws deg, step deg).
YAW_SEARCH = {"none": (360.0, 10.0), "z2": (180.0, 10.0), "cube": (90.0, 15.0), "z": (90.0, 45.0),
              "full": (90.0, 45.0)}
RENDER_WEIGHT = 0.03


#: The least score margin of the plateau of equally good yaws (mesh_pose_rendered; 0.002 in session 2,
#: lowered on the development scenes of ``initialization --seed 5``: it swallowed a barely seen handle)
PLATEAU_FLOOR = 0.001
#: The final yaw polish (coordinate descent, deg per step size, at most POLISH_MOVES moves each).
POLISH_DEG = (8.0, 4.0, 2.0, 1.0)
POLISH_MOVES = 3


#: Silhouette alignment of the coarse yaws (mesh_pose_rendered, session 10): where even the best
#: coarse yaw leaves the render term above ALIGN_GATE (a partial view the ICP slid along), ALIGN_ROUNDS
#: rounds of RenderContext.visible_shift, each followed by ALIGN_ICP translation-ICP steps, and each
#: yaw keeps its best-scoring translation. Chosen on the cached pitch-30 detections of
#: ``initialization`` development seeds 120-127 (527 objects; seeds 130-137 held out): rounds 0 ->
#: 3 took the lego's rotation p90 81.3 -> 14.4 deg (teapot 1.7, cup 34.4 -> 23.0, jug 4.1 the same);
#: 2 rounds 17.4; gate 0.3 cup 27.6 (a hidden-handle cup moved) at more CPU, gate 0.6 lego 14.7 but
#: cup 34.4 and teapot 1.9 (a spilled teapot and a cup not reached). Tried first, on seeds 122-123
#: with an earlier form of the shift (the whole mask, no cells outside it): unconditional alignment
#: replacing the ICP's translation, 2 rounds: two teapots 87-101 deg off (masks spilling onto a
#: neighbour) and ~0.3 s more CPU for 7 objects.
ALIGN_ROUNDS = 3
ALIGN_ICP = 1
ALIGN_GATE = 0.4


def circular_runs(flags) -> list:
    """The runs of True in a circular sequence (the coarse yaws): [(start, length)], a run that
    wraps past the end starting at its first index before the end (its indices are start,
    start + 1, ... mod len); [(0, n)] when all are True, [] when none."""
    f = np.asarray(flags, bool)
    n = len(f)
    if not f.any():
        return []
    if f.all():
        return [(0, n)]
    k0 = int(np.argmin(f))        # a False: the runs are read from there, so none is cut in two
    out, start = [], None
    for i in range(1, n + 1):
        j = (k0 + i) % n
        if f[j] and start is None:
            start = j
        if not f[j] and start is not None:
            out.append((start, (j - start) % n))
            start = None
    return out


def _yaw_about(R, z) -> float:
    """Yaw (deg) of the object's x axis about the unit axis ``z`` (against a fixed reference)."""
    x = R[:, 0] - z * (R[:, 0] @ z)
    a = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = a - z * (a @ z)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(z, e1)
    return float(np.degrees(np.arctan2(x @ e2, x @ e1)))


def _wrap_deg(d, span) -> float:
    """``d`` wrapped into (-span/2, span/2]."""
    return float((d + span / 2.0) % span - span / 2.0)


@lru_cache(maxsize=None)
def _model_tree(name: str):
    """cKDTree of ``model_points(name)`` in the object frame (cached): observed points are mapped
    into the object frame per hypothesis, so no tree is built per pose."""
    return cKDTree(model_points(name))


def _nearest(name, obs, R, t, upper=np.inf):
    """Observed points (N, 3) against a batch of poses: (distances (H, N), offsets obs - nearest
    posed model point (H, N, 3)). With ``upper``, a point whose nearest model point is not within
    it gets the distance inf and an offset that means nothing (the tree search is cut there: the
    translation ICP skips such pairs anyway)."""
    H, N = R.shape[0], obs.shape[0]
    obs_o = (obs[None] - t[:, None, :]) @ R                                    # R^T (x - t)
    pts = model_points(name)
    d, j = _model_tree(name).query(obs_o.reshape(-1, 3), k=1, distance_upper_bound=upper)
    if np.isfinite(upper):
        j = np.minimum(j, len(pts) - 1)       # "none within upper" is index len(pts)
    near_o = pts[j].reshape(H, N, 3)
    off = (obs_o - near_o) @ R.transpose(0, 2, 1)
    return d.reshape(H, N), off


def _translate_icp(name, obs, R, t, iterations=4, max_d=0.02):
    """Translation-only ICP for a batch of poses (rotation kept): t moves by the mean offset of
    the observed points to their nearest posed model points (pairs farther than ``max_d`` skipped)."""
    t = np.array(t, float)
    for _ in range(iterations):
        # the search is bounded just beyond max_d (the same pairs within max_d, the same offsets;
        # session 11: 6.9 -> 3.7 ms for 3600 points of 36 yaws on a 2000-point tree, far pairs pruned)
        d, off = _nearest(name, obs, R, t, upper=max_d * (1.0 + 1e-9))
        ok = d < max_d
        cnt = np.maximum(ok.sum(1), 1)
        t += (off * ok[..., None]).sum(1) / cnt[:, None]
    return t


def _fit(name, obs, R, t):
    """(H,) mean observed-to-model distance of a batch of poses."""
    return _nearest(name, obs, R, t)[0].mean(axis=1)


def _clouds(points_cam, name, seed, n_obs, refine_scale, n_model, coarse_model: bool = True):
    """The point sets of one pose search, subsampled with ``seed`` in one fixed order:
    the cleaned observation (coarse ``obs_c``, finer ``obs_f``), the model (coarse
    ``Ym_c`` unless ``coarse_model`` is False, finer ``Ym_f``), the model's centroid,
    the observation's centroid, and the starting centre (the visible surface is in
    front: the centroid pushed back along the viewing ray). ValueError for < 10 points."""
    from types import SimpleNamespace
    rng = np.random.default_rng(seed)
    obs_all = clean_cloud(points_cam, name)
    if obs_all.shape[0] < 10:
        raise ValueError(f"only {obs_all.shape[0]} depth points for {name}")
    M_all = model_points(name)

    def sub(A, n):
        return A if A.shape[0] <= n else A[rng.choice(A.shape[0], n, replace=False)]

    obs_c = sub(obs_all, n_obs)
    obs_f = sub(obs_all, int(refine_scale * n_obs))
    Ym_c = sub(M_all, n_model) if coarse_model else None
    Ym_f = sub(M_all, int(refine_scale * n_model))
    centroid = obs_all.mean(axis=0)
    ray = centroid / np.linalg.norm(centroid)
    radius = 0.25 * float(np.min(spec(name).extents[:2]) + spec(name).extents[2]) / 2
    return SimpleNamespace(obs_c=obs_c, obs_f=obs_f, Ym_c=Ym_c, Ym_f=Ym_f, c_model=M_all.mean(axis=0),
                           centroid=centroid, centre=centroid + ray * radius)


#: resting_height: the observed top (97th percentile of the points' heights) may stand at most
#: this above the object's upright height over the table read around the mask (m)
REST_TOL = 0.02


def resting_height(points_cam, name, up_cam, depth, camera, mask):
    """The table's height under a detection (``shape_labels.table_height``; along the unit
    ``up_cam``, camera frame) when the object seems to stand on it, else None: no observed point
    (2nd percentile of the heights) more than 1 cm below the table, and the observed top (97th
    percentile) at most the object's upright height plus :data:`REST_TOL` above it (a lifted
    object, or a table misread, fails one of them). The lowest points are not required to touch
    the table: a bulging body (teapot, jug) or a neighbour in front hides the base."""
    from tradedctl.perception.shape_labels import table_height
    table, _ = table_height(np.asarray(mask, bool), np.asarray(depth), camera, up_cam)
    if not np.isfinite(table):
        return None
    h = np.asarray(points_cam, float).reshape(-1, 3) @ up_cam
    low, top = float(np.percentile(h, 2)), float(np.percentile(h, 97))
    ok = low >= table - 0.01 and top <= table + float(spec(name).extents[2]) + REST_TOL
    return float(table) if ok else None


def mesh_pose_rendered(points_cam, name, up_cam, depth, camera, mask, upright=True, n_obs=100,
                       refine_scale=1.5, n_model=150, refine_iters=15, w=0.1, seed=0,
                       render_weight=RENDER_WEIGHT, polish_deg=POLISH_DEG, polish_moves: int = POLISH_MOVES,
                       polish_others: bool = True, plateau_tol: float = 0.1,
                       on_table: bool = True, feature_weight: float = FEATURE_WEIGHT,
                       debug: dict | None = None) -> MeshPoseResult:
    """The symmetry-aware search (module doc): yaws about ``up_cam`` over the object's distinct range
    (:data:`YAW_SEARCH` by ``ObjectSpec.symmetry``), translation-only ICP each, scored by the mean
    distance plus ``render_weight`` x :class:`RenderContext` score; the best three refined by CPD
    (kept upright when ``upright``) and a local yaw polish (coordinate descent over
    :data:`POLISH_DEG`) of the best and of the best candidate at another yaw."""
    c = _clouds(points_cam, name, seed, n_obs, refine_scale, n_model, coarse_model=False)
    obs_c, obs_f, Ym_f, c_model, centroid, centre = c.obs_c, c.obs_f, c.Ym_f, c.c_model, c.centroid, c.centre
    ctx = RenderContext(name, np.asarray(depth), camera, np.asarray(mask, bool), centroid)
    z = np.asarray(up_cam, float) / np.linalg.norm(up_cam)
    table = resting_height(points_cam, name, z, depth, camera, mask) if (upright and on_table) else None

    def snap(t):
        # an object resting upright on the table has its frame's origin on the table top
        if table is None:
            return t
        return t + (table - t @ z)[:, None] * z[None]

    def ticp(R, t, obs, iterations=4):
        for _ in range(iterations):
            t = snap(_translate_icp(name, obs, R, t, iterations=1))
        return t
    span, step = YAW_SEARCH.get(spec(name).symmetry, YAW_SEARCH["none"])
    n = max(1, int(round(span / step)))
    base = _up_rotations(z, 1)[0]
    yaws = np.radians(step) * np.arange(n)
    Rz = Rotation.from_rotvec(yaws[:, None] * z[None]).as_matrix()
    R = Rz @ base
    t = centre[None] - np.einsum("hij,j->hi", R, c_model)
    t = ticp(R, t, obs_c)

    def at_yaws(deg):
        # extra yaw hypotheses (degrees about the up axis), placed and ICP'd like the coarse ones
        Re = Rotation.from_rotvec(np.radians(np.asarray(deg, float))[:, None] * z[None]).as_matrix() @ base
        return Re, ticp(Re, centre[None] - np.einsum("hij,j->hi", Re, c_model), obs_c)

    def evals(R, t, obs, shift=False):
        r, f, *sh = ctx.terms(R, t, shift=shift)
        s = _fit(name, obs, R, t) + render_weight * r
        if f is not None and feature_weight:
            s = s + feature_weight * f.cost()
        return (s, (f, sh[0], r)) if shift else (s, f)

    def scores(R, t, obs):
        return evals(R, t, obs)[0]

    def keep_upright(R, t):
        if not upright:
            return R, t
        Ts = [upright_projection(make_pose(R[k], t[k]), z, c_model) for k in range(len(R))]
        return np.array([T[:3, :3] for T in Ts]), snap(np.array([T[:3, 3] for T in Ts]))

    sc, (ft, sh, rc) = evals(R, t, obs_c, shift=True)
    rounds = int(ALIGN_ROUNDS) if rc.min() > ALIGN_GATE else 0
    ta, sha = t, sh
    for _ in range(rounds):
        # no yaw explains the mask well (a partial view: the ICP above slides along it): the yaws
        # again, moved round by round so that their silhouette lies on the mask; each yaw keeps
        # the best translation it has had
        ta = ticp(R, snap(ta + sha), obs_c, iterations=ALIGN_ICP)
        sa, (fa, sha, ra) = evals(R, ta, obs_c, shift=True)
        b = sa < sc
        t, sc = np.where(b[:, None], ta, t), np.where(b, sa, sc)
        if ft is not None:
            ft = FeatureTerms(*(np.where(b, u, v) for u, v in zip((fa.exposed, fa.support, fa.viol),
                                                                  (ft.exposed, ft.support, ft.viol))))
    top = list(np.argsort(sc)[:3])
    plateau = None
    run_half = 0.0
    if debug is not None:
        debug.update(yaws=np.degrees(yaws), coarse=sc.copy(), features=ft, R=R.copy(), t=t.copy())
    by_feature = ft is not None and bool(feature_weight)
    if by_feature and span >= 360.0 and n >= 12:
        b = int(np.argmin(sc))
        hidden = ft.exposed < FEATURE_HIDDEN
        # seen: some yaw's feature pixels agree with the depth more than they contradict it
        if -ft.cost().min() < FEATURE_SEEN and hidden.any() and not hidden.all():
            # the feature (the cup's handle) is not seen: every yaw that keeps it out of the camera's
            # sight (behind the body, behind a nearer surface) explains the view equally well, so
            # take the middle of the run of hidden yaws around the best hidden one (the yaw error
            # is then at most half the run)
            b = int(np.argmin(np.where(hidden, sc, np.inf)))
            lo = hi = 0
            while lo < n and hidden[(b - lo - 1) % n]:
                lo += 1
            while hi < n and hidden[(b + hi + 1) % n]:
                hi += 1
            if lo + hi + 1 >= FEATURE_RUN:
                plateau = int(round(b + (hi - lo) / 2.0)) % n
                run_half = (lo + hi + 1) * step / 2.0
                top = [plateau] + [k for k in np.argsort(sc) if not hidden[k]][:2]
                if any(length >= FEATURE_RUN and (b - start) % n >= length for start, length in circular_runs(hidden)):
                    # another run of hidden yaws, apart from this one (a neighbour hides the handle
                    # there too): the view cannot tell the two runs apart, so the yaw is not known
                    run_half = 180.0
            if plateau is not None and FEATURE_PEEK > 0 and lo + hi + 1 < n:
                # at the run's ends the handle starts to peek out past the body: a finer look
                # there (quarter steps); a yaw whose handle pixels the camera sees (support above
                # violation by FEATURE_PEEK) fixes the yaw better than the run's middle
                q = step / 4.0
                ends = ((b - lo) * step, (b + hi) * step)
                Re, te = at_yaws([e + q * j for e in ends for j in (-3, -2, -1, 1, 2, 3)])
                se, fe = evals(Re, te, obs_c)
                R, t = np.concatenate([R, Re]), np.concatenate([t, te])
                sc = np.concatenate([sc, se])
                net = np.concatenate([ft.support - ft.viol, fe.support - fe.viol])
                hid_all = np.concatenate([hidden, fe.exposed < 2 * FEATURE_HIDDEN])
                peek = np.nonzero((net >= FEATURE_PEEK) & hid_all)[0]
                if len(peek):
                    plateau = int(peek[np.argmin(sc[peek])])
                    run_half = 0.0     # the peeking feature fixes the yaw
                    top = [plateau] + [k for k in np.argsort(sc[:n]) if not hidden[k]][:2]
    elif span >= 360.0 and n >= 12:
        # a feature that breaks the symmetry (the cup's handle) hidden behind the body leaves a
        # run of equally good yaws: take the middle of the run around the best, not a random
        # point of it (the yaw error is then at most half the run, usually far less)
        tol = max(PLATEAU_FLOOR, plateau_tol * float(np.median(sc) - sc.min()))
        good = sc <= sc.min() + tol
        b = int(np.argmin(sc))
        lo = hi = 0
        while lo < n // 2 and good[(b - lo - 1) % n]:
            lo += 1
        while hi < n // 2 and good[(b + hi + 1) % n]:
            hi += 1
        if lo + hi + 1 >= 3 and lo + hi + 1 < n:
            plateau = (b + (hi - lo) // 2) % n
            run_half = (lo + hi + 1) * step / 2.0
            top = [plateau] + [k for k in np.argsort(sc) if not good[k]][:2]
    if plateau is None and by_feature and FEATURE_HALF > 0 and n >= 12:
        # the feature terms are sharp (a spout 12 cm out moves 1 cm per 5 deg): the best few
        # basins of the coarse yaws (local minima) are looked at half a step either side too
        m = sc[:n]
        minima = [k for k in np.argsort(m) if m[k] <= m[(k - 1) % n] and m[k] <= m[(k + 1) % n]]
        base_k = minima[:int(FEATURE_HALF)]
        Re, te = at_yaws([(k + h) * step for k in base_k for h in (-0.5, 0.5)])
        R, t = np.concatenate([R, Re]), np.concatenate([t, te])
        sc = np.concatenate([sc, scores(Re, te, obs_c)])
        top = list(np.argsort(sc)[:3])
    Rr, tr, _ = cpd_rigid(obs_f, Ym_f, R[top], t[top], refine_iters, w=w, sigma2=1e-4)
    Rr, tr = keep_upright(Rr, tr)
    Rc = np.concatenate([R[top], Rr])
    tc = np.concatenate([t[top], tr])
    sc = scores(Rc, tc, obs_f)
    k = int(np.argmin(sc))
    spread = 0.0
    if plateau is not None and by_feature:
        # the feature is unseen: the middle of the hidden run (as found, or refined by CPD when the
        # refinement kept its yaw), unless another candidate shows the feature and scores better
        y0 = _yaw_about(R[plateau], z)
        mids = [j for j in (0, len(top)) if abs(_wrap_deg(_yaw_about(Rc[j], z) - y0, 360.0)) <= step / 2]
        j = min(mids, key=lambda j: sc[j])
        _, fc = ctx.terms(Rc[k][None], tc[k][None])
        if not (sc[k] < sc[j] and fc.support[0] >= FEATURE_SEEN):
            k = j
            polish_deg = ()
            spread = run_half
    elif plateau is not None:
        j = len(top)     # the refined middle of the run, unless another yaw is clearly better
        if sc[j] <= sc[k] + max(PLATEAU_FLOOR, plateau_tol * float(np.median(sc) - sc.min())):
            k = j
            polish_deg = ()
            spread = run_half
    def polish(R_best, t_best, s_best):
        # coordinate descent on the yaw: at each step size, move while a turn either way scores better
        for deg in polish_deg:
            for _ in range(polish_moves):
                angs = np.radians([-deg, deg])
                Rp = Rotation.from_rotvec(angs[:, None] * z[None]).as_matrix() @ R_best
                c_cam = R_best @ c_model + t_best
                tp = c_cam[None] - np.einsum("hij,j->hi", Rp, c_model)
                tp = ticp(Rp, tp, obs_f, iterations=2)
                sp = scores(Rp, tp, obs_f)
                j = int(np.argmin(sp))
                if sp[j] >= s_best:
                    break
                R_best, t_best, s_best = Rp[j], tp[j], float(sp[j])
        return R_best, t_best, s_best

    R_best, t_best, s_best = polish(Rc[k], tc[k], float(sc[k]))
    if polish_deg and polish_others:
        # the runner-up of another yaw (more than 2 coarse steps away) is polished too: the
        # coarse grid may have put the right yaw's basin just below another one's
        yaw_k = _yaw_about(Rc[k], z)
        for j in np.argsort(sc):
            if j == k or abs(_wrap_deg(_yaw_about(Rc[j], z) - yaw_k, span)) <= 2 * step:
                continue
            Rj, tj, sj = polish(Rc[j], tc[j], float(sc[j]))
            if sj < s_best:
                R_best, t_best, s_best = Rj, tj, sj
            break
    T = make_pose(R_best, t_best)
    return MeshPoseResult(T, s_best, float(_fit(name, obs_f, R_best[None], t_best[None])[0]), n, float(spread))


def mesh_pose(points_cam, name: str, up_cam=None, depth=None, camera=None, n_yaw: int = 8,
              n_obs: int = 100, n_model: int = 150, coarse_iters: int = 10, refine_iters: int = 15,
              n_refine: int = 2, refine_scale: float = 1.5, w: float = 0.1, upright: bool = False,
              seed: int = 0, mask=None, render_weight: float = RENDER_WEIGHT,
              feature_weight: float = FEATURE_WEIGHT) -> MeshPoseResult:
    """Rigid CPD of the masked cloud (camera frame) against the mesh of
    ``name`` from several initial rotations; returns the best
    ``T_camera_object`` (see module doc). ``depth``/``camera`` (the full
    depth image and its CameraModel) enable the free-space score. With the
    detection ``mask`` too and ``up_cam`` known, the symmetry-aware yaw
    search of :func:`mesh_pose_rendered` runs instead (module doc)."""
    if mask is not None and depth is not None and camera is not None and up_cam is not None \
            and np.count_nonzero(mask) >= 10:
        return mesh_pose_rendered(points_cam, name, up_cam, depth, camera, mask, upright=upright,
                                  n_obs=n_obs, refine_scale=refine_scale, n_model=n_model,
                                  refine_iters=refine_iters, w=w, seed=seed, render_weight=render_weight,
                                  feature_weight=feature_weight)
    c = _clouds(points_cam, name, seed, n_obs, refine_scale, n_model)
    obs_c, obs_f, Ym_c, Ym_f, c_model, centre = c.obs_c, c.obs_f, c.Ym_c, c.Ym_f, c.c_model, c.centre
    rots = _up_rotations(up_cam, n_yaw) if up_cam is not None else _cube_group()

    t0 = centre[None, :] - np.einsum("hij,j->hi", rots, c_model)
    R, t, _ = cpd_rigid(obs_c, Ym_c, rots, t0, coarse_iters, w=w)
    hyps = []
    for k in range(len(R)):
        T = make_pose(R[k], t[k])
        hyps.append((_score(T, name, obs_c, None, depth, camera)[0], T))
    hyps.sort(key=lambda h: h[0])
    top = hyps[:n_refine]
    R, t, _ = cpd_rigid(obs_f, Ym_f, np.array([T[:3, :3] for _, T in top]),
                        np.array([T[:3, 3] for _, T in top]), refine_iters, w=w, sigma2=1e-4)
    best = None
    for k in range(len(R)):
        T = make_pose(R[k], t[k])
        s, f = _score(T, name, obs_f, None, depth, camera)
        if best is None or s < best.score:
            best = MeshPoseResult(T, s, f, len(rots))
    if upright and up_cam is not None:
        T = upright_projection(best.T, up_cam, c_model)
        s, f = _score(T, name, obs_f, None, depth, camera)
        if s <= best.score + 0.002:
            best = MeshPoseResult(T, s, f, best.hypotheses)
    return best


def upright_projection(T, up_cam, centre_obj) -> np.ndarray:
    """The pose nearest to ``T`` whose object z axis is ``up_cam``, turned
    about the object point ``centre_obj`` (which stays where it was)."""
    z = np.asarray(up_cam, float)
    z = z / np.linalg.norm(z)
    R = T[:3, :3]
    x = R[:, 0] - z * (R[:, 0] @ z)
    if np.linalg.norm(x) < 1e-6:        # x along up: use y to fix the yaw
        y = R[:, 1] - z * (R[:, 1] @ z)
        y /= np.linalg.norm(y)
        x = np.cross(y, z)
    x /= np.linalg.norm(x)
    Ru = np.column_stack([x, np.cross(z, x), z])
    c_cam = R @ centre_obj + T[:3, 3]
    return make_pose(Ru, c_cam - Ru @ centre_obj)
