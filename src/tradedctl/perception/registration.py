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
    # layout (H, N, M): the normalisation over the centroids runs along the
    # contiguous last axis
    TY = Y[None] @ R.transpose(0, 2, 1) + t[:, None, :]            # (H, M, 3)

    def neg_half_d2(TY, s2):
        d2 = X[None] @ TY.transpose(0, 2, 1)                        # (H, N, M)
        d2 *= -2.0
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
        P = np.exp(neg_half_d2(TY, s2), out=None)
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


def mesh_pose(points_cam, name: str, up_cam=None, depth=None, camera=None, n_yaw: int = 8,
              n_obs: int = 100, n_model: int = 150, coarse_iters: int = 10, refine_iters: int = 15,
              n_refine: int = 2, refine_scale: float = 1.5, w: float = 0.1, upright: bool = False,
              seed: int = 0) -> MeshPoseResult:
    """Rigid CPD of the masked cloud (camera frame) against the mesh of
    ``name`` from several initial rotations; returns the best
    ``T_camera_object`` (see module doc). ``depth``/``camera`` (the full
    depth image and its CameraModel) enable the free-space score."""
    rng = np.random.default_rng(seed)
    obs_all = clean_cloud(points_cam, name)
    if obs_all.shape[0] < 10:
        raise ValueError(f"only {obs_all.shape[0]} depth points for {name}")
    M_all = model_points(name)
    c_model = M_all.mean(axis=0)

    def sub(A, n):
        return A if A.shape[0] <= n else A[rng.choice(A.shape[0], n, replace=False)]

    obs_c = sub(obs_all, n_obs)
    obs_f = sub(obs_all, int(refine_scale * n_obs))
    Ym_c = sub(M_all, n_model)
    Ym_f = sub(M_all, int(refine_scale * n_model))
    centroid = obs_all.mean(axis=0)
    # the visible surface is in front: push the model centre back a bit
    ray = centroid / np.linalg.norm(centroid)
    radius = 0.25 * float(np.min(spec(name).extents[:2]) + spec(name).extents[2]) / 2
    centre = centroid + ray * radius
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
