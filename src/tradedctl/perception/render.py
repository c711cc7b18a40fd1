"""Predicted depth for many pose hypotheses at once: the one renderer of both trackers.

Both DBOT filters need, every frame, the depth image that each pose hypothesis
(a particle, a sigma point) of each object *would* produce: 100 particles x 7
objects = 700 renders per frame for the particle tracker. DBOT does this with
OpenGL on a GPU, or a CPU rasteriser, on an image downsampled by
``downsampling_factor`` (8: 80x60 pixels).

Method chosen here: **ray casting with open3d's RaycastingScene** (Embree BVH,
float32 rays), one scene per mesh, built once in the mesh's centred frame.
A hypothesis pose ``T_cam_obj`` is applied by moving the *rays* into the
object frame (origin ``R^T(0 - t)``, direction ``R^T d``) instead of moving the
mesh, so one BVH serves every hypothesis and every object instance; all
hypotheses of one object are cast in a single call of N x P rays. Only the
pixels of a region of interest (the object's projected bounding sphere, plus a
margin for the hypotheses' spread) are cast: the rest of the image cannot see
that object. Why not a numpy/torch z-buffer rasteriser: for small objects
covering tens to hundreds of downsampled pixels, per-triangle rasterisation
of 1-2k triangles x 700 hypotheses in numpy costs far more than Embree's
~6 M rays/s per core, and the ray caster is exact (no splatting holes).

Rays go through the *sampled* full-resolution pixel centres (``u = f j + f//2``,
the pixel :func:`downsample_depth` keeps), so no half-pixel bias comes from
downsampling. With direction ``(x, y, 1)`` (z = 1 in the optical frame) the
ray parameter of a hit is the depth z itself.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from tradedctl.scene.camera import CameraModel

__all__ = ["downsample_depth", "PixelGrid", "MeshModel", "DepthRenderer"]


def downsample_depth(depth: np.ndarray, factor: int) -> np.ndarray:
    """Depth at 1/factor resolution: the pixel at offset factor//2 of each block
    (as DBOT, which keeps one pixel per block). NaN stays NaN; zeros and
    negative values become NaN (zeros are never depth, dbot_ros#3)."""
    d = np.asarray(depth, dtype=np.float32)
    o = int(factor) // 2
    s = d[o::factor, o::factor]
    h, w = d.shape[0] // factor, d.shape[1] // factor
    s = np.array(s[:h, :w], dtype=np.float32)
    s[~np.isfinite(s) | (s <= 0)] = np.nan
    return s


@dataclass
class PixelGrid:
    """The downsampled pixel grid of a camera: ray directions (z = 1) of the
    pixels the filters see, flattened row-major (index = row * width + col)."""
    camera: CameraModel
    factor: int

    def __post_init__(self):
        f = int(self.factor)
        if f < 1:
            raise ValueError(f"downsampling_factor must be >= 1, got {self.factor}")
        self.width = self.camera.width // f
        self.height = self.camera.height // f
        u = np.arange(self.width) * f + f // 2
        v = np.arange(self.height) * f + f // 2
        uu, vv = np.meshgrid(u, v)
        self.dirs = np.stack([(uu - self.camera.cx) / self.camera.fx,
                              (vv - self.camera.cy) / self.camera.fy,
                              np.ones_like(uu, dtype=float)], axis=-1).reshape(-1, 3).astype(np.float32)
        #: focal length in downsampled pixels
        self.f_ds = self.camera.fx / f

    @property
    def size(self) -> int:
        return self.width * self.height

    def roi(self, center_cam, radius: float, max_pixels: int = 0, core_radius: float | None = None) -> np.ndarray:
        """Flat indices of the pixels that a sphere (centre in the optical
        frame, radius m) can cover; empty when it is behind the camera or out
        of the image.

        ``max_pixels`` > 0 is a pixel budget: when the object (a disc of
        ``core_radius``, default ``radius``) would cover more, only every
        s-th row and column (on the grid's own lattice, so a pixel keeps its
        identity from frame to frame) is used — a per-object downsampling
        that keeps small objects at full resolution and bounds the cost of
        large ones."""
        # scalar maths with the math module (numpy scalars cost ~20x more; this runs
        # ~20 times a frame), the same values
        x, y, z = (float(q) for q in np.asarray(center_cam, dtype=float).reshape(-1)[:3])
        if not math.isfinite(z) or z <= 0.05:
            return np.zeros(0, dtype=np.int64)
        f = self.factor
        u = (self.camera.fx * x / z + self.camera.cx - f // 2) / f
        v = (self.camera.fy * y / z + self.camera.cy - f // 2) / f
        dist = math.sqrt(x * x + y * y + z * z)
        a = math.asin(min(radius / max(dist, 1e-6), 0.999))
        off = math.acos(min(max(z / dist, -1.0), 1.0))
        r = self.f_ds * (math.tan(min(off + a, 1.5)) - math.tan(off)) + 1.0
        if not (math.isfinite(u) and math.isfinite(v) and math.isfinite(r)):
            return np.zeros(0, dtype=np.int64)
        c0, c1 = math.floor(u - r), math.ceil(u + r) + 1
        r0, r1 = math.floor(v - r), math.ceil(v + r) + 1
        c0, r0 = max(c0, 0), max(r0, 0)
        c1, r1 = min(c1, self.width), min(r1, self.height)
        if c1 <= c0 or r1 <= r0:
            return np.zeros(0, dtype=np.int64)
        step = 1
        if max_pixels and max_pixels > 0:
            rc = self.f_ds * (radius if core_radius is None else core_radius) / max(z, 0.05)
            area = 0.6 * math.pi * rc * rc
            step = max(1, math.ceil(math.sqrt(area / max_pixels)))
        r0, c0 = r0 + (-r0) % step, c0 + (-c0) % step
        return np.add.outer(np.arange(r0, r1, step, dtype=np.int64) * self.width,
                            np.arange(c0, c1, step, dtype=np.int64)).reshape(-1)


class MeshModel:
    """One object's mesh prepared for ray casting: vertices moved to the
    centred frame (origin at the mean of the vertices, DBOT's
    ``center_object_frame``), simplified to at most ``max_triangles``."""

    def __init__(self, mesh, max_triangles: int = 3000, center: bool = True):
        V = np.asarray(mesh.vertices, dtype=np.float64)
        F = np.asarray(mesh.faces, dtype=np.int64)
        if len(V) == 0 or len(F) == 0:
            raise ValueError("mesh has no triangles")
        if len(F) > max_triangles:
            m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F))
            m = m.simplify_quadric_decimation(int(max_triangles))
            V, F = np.asarray(m.vertices), np.asarray(m.triangles)
        #: T_obj_center: the centred frame in the object (mesh) frame, a translation
        self.offset = V.mean(axis=0) if center else np.zeros(3)
        Vc = V - self.offset
        self.vertices = Vc
        self.faces = F
        self.radius = float(np.linalg.norm(Vc, axis=1).max())
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(Vc.astype(np.float32)),
                                 o3d.core.Tensor(F.astype(np.uint32)))

    def T_center_obj(self) -> np.ndarray:
        """Pose of the mesh frame in the centred frame."""
        T = np.eye(4)
        T[:3, 3] = -self.offset
        return T

    def T_obj_center(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = self.offset
        return T


class DepthRenderer:
    """Predicted depth of many hypotheses of one mesh over a set of pixels.

    ``nthreads`` is passed to Embree (0 = all cores; trackers default to 1 so
    that several nodes share 2 cores fairly)."""

    def __init__(self, grid: PixelGrid, nthreads: int = 1):
        self.grid = grid
        self.nthreads = int(nthreads)
        #: rays cast so far (for benchmarks)
        self.rays_cast = 0

    def render(self, model: MeshModel, R: np.ndarray, t: np.ndarray, pixels: np.ndarray,
               mask: np.ndarray | None = None) -> np.ndarray:
        """Depth (N, P) float32 of hypotheses ``T_cam_center = (R (N,3,3), t (N,3))``
        at flat pixel indices ``pixels`` (P,); ``inf`` where the mesh is not hit.
        ``mask`` (N, P) bool: only these rays may hit (the caller knows the
        others cannot); the rest are not cast."""
        mask_in = mask
        R = np.asarray(R, dtype=np.float32).reshape(-1, 3, 3)
        t = np.asarray(t, dtype=np.float32).reshape(-1, 3)
        n, p = len(R), len(pixels)
        if n == 0 or p == 0:
            return np.full((n, p), np.inf, dtype=np.float32)
        d = self.grid.dirs[pixels]                       # (P, 3) camera frame
        # cull: a ray can only hit when its pixel lies in the hypothesis'
        # projected bounding circle; cast just those
        g = self.grid
        # the sphere around the mesh subtends a half-angle a = asin(R / |t|); in the
        # image its points lie within tan(c + a) - tan(c) (c: off-axis angle of its
        # centre) of the projected centre, plus 0.75 px for pixel-centre sampling
        dist = np.linalg.norm(t, axis=1)
        z = t[:, 2]
        ok = z > 1e-3
        zc = np.where(ok, z, 1.0)
        a = np.arcsin(np.clip(model.radius / np.maximum(dist, 1e-6), 0.0, 0.999))
        c = np.arccos(np.clip(zc / np.maximum(dist, 1e-6), -1.0, 1.0))
        reach = np.minimum(c + a, 1.5)
        r_px = g.f_ds * (np.tan(reach) - np.tan(c)) + 0.75
        cu = t[:, 0] / zc
        cv = t[:, 1] / zc
        du = (d[None, :, 0] - cu[:, None]) * g.f_ds
        dv = (d[None, :, 1] - cv[:, None]) * g.f_ds
        mask = du * du + dv * dv <= (r_px * r_px)[:, None]
        mask &= ok[:, None]
        if mask_in is not None:
            mask &= mask_in
        out = np.full((n, p), np.inf, dtype=np.float32)
        flat = np.flatnonzero(mask)
        k = len(flat)
        self.rays_cast += k
        if k == 0:
            return out
        rays = np.empty((k, 6), dtype=np.float32)
        # origin in the object frame: R^T (0 - t); direction: R^T d (one GEMM for all)
        origin = -np.matmul(t[:, None, :], R)[:, 0]                          # (N, 3)
        dirs = np.matmul(d[None], R)                                         # (N, P, 3): d^T R_n, in order
        rays[:, :3] = np.repeat(origin, mask.sum(axis=1), axis=0)
        rays[:, 3:] = dirs.reshape(-1, 3).take(flat, axis=0)
        hit = model.scene.cast_rays(o3d.core.Tensor(rays), nthreads=self.nthreads)["t_hit"].numpy()
        out.reshape(-1)[flat] = hit
        return out

    def render_image(self, models, poses_cam_center) -> tuple[np.ndarray, np.ndarray]:
        """Full downsampled depth (H*W,) of several objects at one pose each
        (z-buffered: nearest wins) and the index (H*W,) of the object seen
        there (-1 = none). ``poses_cam_center``: list of 4x4 T_cam_center."""
        depth = np.full(self.grid.size, np.inf, dtype=np.float32)
        owner = np.full(self.grid.size, -1, dtype=np.int64)
        for i, (m, T) in enumerate(zip(models, poses_cam_center)):
            pix = self.grid.roi(T[:3, 3], m.radius)
            if len(pix) == 0:
                continue
            d = self.render(m, T[None, :3, :3], T[None, :3, 3], pix)[0]
            closer = d < depth[pix]
            depth[pix[closer]] = d[closer]
            owner[pix[closer]] = i
        return depth, owner
