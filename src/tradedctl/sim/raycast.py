"""Depth of the head camera by ray casting the sim's own meshes at the sim's own poses.

pybullet's renderers need ~0.2-0.3 s of CPU for a 640x480 frame on this CPU
(EGL on mesa llvmpipe, or TinyRenderer), so a camera rate of 30 Hz is out
of reach with them. A depth camera needs no shading: ``RaycastCamera`` casts
one ray per pixel (direction ``(x, y, 1)`` in the optical frame, so the ray
parameter of a hit is the depth z) with open3d's ``RaycastingScene`` (Embree
BVH), the ray caster the trackers already use (``perception.render``).

What is cast is exactly what pybullet draws, read from the same sources:

* the robot: every link's URDF ``<visual>`` (meshes, boxes, cylinders,
  spheres), or its ``<collision>`` when it has no visual (pybullet draws
  those then), posed by the sim's own forward kinematics
  (``World.link_poses``);
* the objects: ``meshes/<name>.obj`` at ``World.object_poses``;
* every other body of the world (floor, table, legs): read back from
  pybullet's visual shape data and base poses.

Speed: one BVH per link / object, built once in its own frame; a pose is
applied by moving the *rays* into that frame (``R^T (o - t)``, ``R^T d``).
The floor, table, legs and the robot links that no arm joint moves form a
*static layer* rendered once (and again only if one of them moves). Each
frame then casts, per moving link and object, only the pixels inside its
projected hull (a 26-sided k-DOP of the mesh, clipped at the near plane
first, so that a link beside the camera does not get a huge window), kept as
flat pixel indices built row by row from the hull's half-planes; the nearest
hit is kept (a z-buffer over parts is the same as the nearest hit of one
scene). Parts that moved are cast nearest first and skip the pixels already
nearer than their nearest possible depth (occlusion culling); a part at the
pose of its last complete cast reuses it. The arms at the start pose are out
of view and cost nothing; what is cast per frame scales with what moves.

Where the time went (profiled, right arm reaching over the table): not in
Embree: at ~0.1-0.3 us a ray, decimating every arm link to <= 1000 or 3000
triangles (from up to 38 k) changed nothing measurable, so the meshes stay
the visual ones; the per-part windows did (a link cut by the near plane got
its box's clipped outline, up to 170 k pixels for ~7 k visible ones), and
per-pixel numpy passes over rectangular windows (masks, compositing), which
now run over the window's own pixels only.

Collada: pybullet reads the Baxter ``.DAE`` meshes itself; no Collada reader
is in the venv (trimesh needs pycollada, open3d's assimp build does not read
these), so :func:`load_collada` is a minimal one (triangles / polylist /
polygons, node matrices, translate / rotate / scale, unit, up axis): enough
for Rethink's files, checked against pybullet's render by the tests.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import numpy as np
import open3d as o3d

from tradedctl.geometry import invert, make_pose, pose_from_pq, rpy_matrix
from tradedctl.scene import baxter
from tradedctl.scene.camera import CameraModel

__all__ = ["load_collada", "robot_geometry", "RaycastCamera"]


def _strip(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _rot(axis, deg):
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + s * K + (1 - c) * K @ K
    return T


def _node_transform(node) -> np.ndarray:
    T = np.eye(4)
    for ch in node:
        tag = _strip(ch.tag)
        vals = [float(v) for v in (ch.text or "").split()]
        if tag == "matrix":
            T = T @ np.array(vals).reshape(4, 4)
        elif tag == "translate":
            M = np.eye(4)
            M[:3, 3] = vals
            T = T @ M
        elif tag == "rotate":
            T = T @ _rot(vals[:3], vals[3])
        elif tag == "scale":
            T = T @ np.diag(vals + [1.0])
    return T


@lru_cache(maxsize=None)
def load_collada(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (N, 3) m, triangles (M, 3)) of a Collada file, in the file's
    Z-up frame (node transforms, unit and up axis applied). See the module docstring."""
    root = ET.parse(path).getroot()
    for el in root.iter():
        el.tag = _strip(el.tag)
    unit = root.find("asset/unit")
    scale = float(unit.get("meter", 1.0)) if unit is not None else 1.0
    up = (root.findtext("asset/up_axis") or "Z_UP").strip()
    geoms = {}
    for g in root.iter("geometry"):
        mesh = g.find("mesh")
        if mesh is None:
            continue
        arrays = {s.get("id"): np.array((s.findtext("float_array") or "").split(), dtype=float)
                  for s in mesh.findall("source")}
        strides = {}
        for s in mesh.findall("source"):
            acc = s.find("technique_common/accessor")
            strides[s.get("id")] = int(acc.get("stride", 3)) if acc is not None else 3
        verts = {}
        for v in mesh.findall("vertices"):
            for inp in v.findall("input"):
                if inp.get("semantic") == "POSITION":
                    sid = inp.get("source").lstrip("#")
                    verts[v.get("id")] = arrays[sid].reshape(-1, strides[sid])[:, :3]
        V_all, F_all, base = [], [], 0
        for prim in list(mesh):
            kind = prim.tag
            if kind not in ("triangles", "polylist", "polygons"):
                continue
            inputs = prim.findall("input")
            n_off = max(int(i.get("offset", 0)) for i in inputs) + 1
            vin = [i for i in inputs if i.get("semantic") == "VERTEX"]
            if not vin:
                continue
            V = verts[vin[0].get("source").lstrip("#")]
            voff = int(vin[0].get("offset", 0))
            if kind == "polygons":
                polys = [np.array(p_.text.split(), dtype=np.int64).reshape(-1, n_off)[:, voff]
                         for p_ in prim.findall("p") if p_.text]
            else:
                idx = np.array(" ".join(p_.text or "" for p_ in prim.findall("p")).split(),
                               dtype=np.int64).reshape(-1, n_off)[:, voff]
                if kind == "triangles":
                    polys = None
                    F = idx.reshape(-1, 3)
                else:
                    counts = np.array(prim.findtext("vcount").split(), dtype=np.int64)
                    if np.all(counts == 3):
                        polys, F = None, idx.reshape(-1, 3)
                    else:
                        polys = np.split(idx, np.cumsum(counts)[:-1])
            if polys is not None:   # fan triangulation
                F = np.array([(q[0], q[k], q[k + 1]) for q in polys for k in range(1, len(q) - 1)],
                             dtype=np.int64).reshape(-1, 3)
            V_all.append(V)
            F_all.append(F + base)
            base += len(V)
        if V_all:
            geoms[g.get("id")] = (np.vstack(V_all), np.vstack(F_all))
    out_V, out_F, n = [], [], 0

    def walk(node, T):
        nonlocal n
        T = T @ _node_transform(node)
        for ig in node.findall("instance_geometry"):
            gid = ig.get("url", "").lstrip("#")
            if gid in geoms:
                V, F = geoms[gid]
                out_V.append(V @ T[:3, :3].T + T[:3, 3])
                out_F.append(F + n)
                n += len(V)
        for ch in node.findall("node"):
            walk(ch, T)

    scenes = list(root.iter("visual_scene"))
    if scenes:
        for node in scenes[0].findall("node"):
            walk(node, np.eye(4))
    else:
        for V, F in geoms.values():
            out_V.append(V)
            out_F.append(F + n)
            n += len(V)
    if not out_V:
        raise ValueError(f"{path}: no triangles")
    V = np.vstack(out_V) * scale
    if up == "Y_UP":
        V = V @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float).T
    elif up == "X_UP":
        V = V @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=float).T
    return V, np.vstack(out_F)


def _box(size):
    h = np.asarray(size, dtype=float) / 2
    V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return V, F


def _cylinder(radius, length, n=64):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    V = np.vstack([np.column_stack([ring, np.full(n, -length / 2)]),
                   np.column_stack([ring, np.full(n, length / 2)]),
                   [[0, 0, -length / 2], [0, 0, length / 2]]])
    F = []
    for i in range(n):
        j = (i + 1) % n
        F += [[i, j, n + j], [i, n + j, n + i], [2 * n, j, i], [2 * n + 1, n + i, n + j]]
    return V, np.array(F)


def _sphere(radius):
    m = o3d.geometry.TriangleMesh.create_sphere(radius=float(radius), resolution=24)
    return np.asarray(m.vertices), np.asarray(m.triangles)


def _origin(el) -> np.ndarray:
    o = el.find("origin") if el is not None else None
    xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
    rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
    return make_pose(rpy_matrix(*rpy), xyz)


def _geometry(el) -> tuple[np.ndarray, np.ndarray] | None:
    g = el.find("geometry")
    if g is None or len(g) == 0:
        return None
    g = g[0]
    if g.tag == "mesh":
        fn = g.get("filename", "")
        if fn.startswith("file://"):
            fn = fn[7:]
        s = np.array([float(v) for v in g.get("scale", "1 1 1").split()])
        if fn.lower().endswith(".dae"):
            V, F = load_collada(fn)
        else:
            import trimesh
            m = trimesh.load(fn, force="mesh", process=False)
            V, F = np.asarray(m.vertices), np.asarray(m.faces)
        return V * s, F
    if g.tag == "box":
        return _box([float(v) for v in g.get("size").split()])
    if g.tag == "cylinder":
        return _cylinder(float(g.get("radius")), float(g.get("length")))
    if g.tag == "sphere":
        return _sphere(float(g.get("radius")))
    return None


@lru_cache(maxsize=None)
def robot_geometry(urdf: str | None = None) -> dict:
    """``{link: (vertices (N, 3) in the link frame, triangles)}`` of what pybullet draws of
    each link of the URDF: its visuals, or its collisions when it has none."""
    root = ET.parse(str(urdf or baxter.urdf_path())).getroot()
    out = {}
    for link in root.findall("link"):
        els = link.findall("visual") or link.findall("collision")
        Vs, Fs, n = [], [], 0
        for el in els:
            g = _geometry(el)
            if g is None:
                continue
            T = _origin(el)
            V, F = g
            Vs.append(V @ T[:3, :3].T + T[:3, 3])
            Fs.append(F + n)
            n += len(V)
        if Vs:
            out[link.get("name")] = (np.vstack(Vs), np.vstack(Fs))
    return out


#: the 12 edges of a box given by its 8 corners in _Part's order (index bits: 4 = +x, 2 = +y, 1 = +z)
_EDGES = np.array([(i, i | b) for i in range(8) for b in (1, 2, 4) if not i & b])


def _kdop_vertices(V, R) -> np.ndarray:
    """Vertices (<= ~50) of a 26-sided polytope (a k-DOP, axes of the frame ``R``) that holds
    every point of ``V``: a few points whose projection bounds the part's image, tighter
    than a box. Falls back to the box corners."""
    D = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], dtype=float) - 1.0
    D = D[[tuple(-x for x in d) > tuple(d) for d in D.tolist()]]     # 13 directions (one of each +-pair)
    D = (D / np.linalg.norm(D, axis=1, keepdims=True)) @ R.T
    proj = V @ D.T
    lo, hi = proj.min(axis=0) - 1e-4, proj.max(axis=0) + 1e-4
    try:
        from scipy.spatial import HalfspaceIntersection
        hs = np.vstack([np.column_stack([D, -hi]), np.column_stack([-D, lo])])   # A x + b <= 0
        X = HalfspaceIntersection(hs, ((lo + hi) / 2) @ np.linalg.pinv(D).T).intersections
        X = np.unique(np.round(X, 7), axis=0)
        if np.all(np.isfinite(X)) and len(X) >= 4 and np.all(X @ D.T <= hi + 1e-6):
            return X
    except Exception:
        pass
    lo3, hi3 = V.min(axis=0), V.max(axis=0)
    return np.array([[x, y, z] for x in (lo3[0], hi3[0]) for y in (lo3[1], hi3[1]) for z in (lo3[2], hi3[2])])


def finish_clean(depth, seg, cam: CameraModel):
    """``(depth, seg, valid pixels, their depths, their noise sigma)`` of a clean cast
    (flat arrays; ``depth`` becomes NaN outside ``[near, far]``, in place)."""
    depth[~((depth >= cam.near) & (depth <= cam.far))] = np.nan
    ok = np.flatnonzero(np.isfinite(depth))
    z0 = depth[ok]
    return depth, seg, ok, z0, cam.noise_sigma(z0).astype(np.float32)


def add_noise(depth, seg, ok, z0, sigma, rng, cam: CameraModel):
    """(H, W) copies of the clean flat (``depth``, ``seg``) with the camera's Kinect noise
    (``CameraModel.noise_sigma``: ``sigma`` of the valid pixels ``ok`` at depths ``z0``)
    when ``rng`` is given; the clean arrays themselves stay clean."""
    depth, seg = depth.copy(), seg.copy()
    if rng is not None:
        z = z0 + rng.standard_normal(len(z0), dtype=np.float32) * sigma
        z[~((z >= cam.near) & (z <= cam.far))] = np.nan
        depth[ok] = z
    return depth.reshape(cam.height, cam.width), seg.reshape(cam.height, cam.width)


class _Part:
    """One rigid triangle set with its own BVH, in its own frame."""

    def __init__(self, V, F, class_id: int = 0):
        V = np.asarray(V, dtype=np.float64)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)),
                                 o3d.core.Tensor(np.asarray(F, dtype=np.uint32)))
        # an oriented bounding box (tight for long arm links): its corners bound the part's image
        lo, hi = V.min(axis=0), V.max(axis=0)
        R, c, e = np.eye(3), (lo + hi) / 2, hi - lo
        try:
            obb = o3d.geometry.OrientedBoundingBox.create_from_points(o3d.utility.Vector3dVector(V))
            if np.prod(obb.extent) < np.prod(e):
                R, c, e = np.asarray(obb.R), np.asarray(obb.center), np.asarray(obb.extent)
        except Exception:
            pass
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        self.corners = c + (signs * (e / 2 + 1e-4)) @ R.T
        self.hull = _kdop_vertices(V, R)
        #: the hull's edges (pairs of indices into ``hull``; triangulated faces, so a few
        #: diagonals too, which is harmless): where the near plane cuts the polytope
        try:
            from scipy.spatial import ConvexHull
            S = ConvexHull(self.hull).simplices
            E = np.vstack([S[:, [0, 1]], S[:, [1, 2]], S[:, [2, 0]]])
            self.hull_edges = np.unique(np.sort(E, axis=1), axis=0)
        except Exception:
            self.hull, self.hull_edges = self.corners, _EDGES
        self.class_id = int(class_id)
        #: the last cast: (T_cam_part, window, hit depth patch or None, full, reusable)
        self.cache = None


def _arm_links(urdf: str | None = None) -> set:
    """Links moved by an arm or gripper joint (the rest of the robot is static)."""
    J = baxter.joints()
    moving = {n for n, j in J.items() if getattr(j, "type", "fixed") != "fixed"
              and n.startswith(("right_", "left_", "r_gripper", "l_gripper"))}
    parent_joint = {j.child: (n, j.parent) for n, j in J.items()}
    out = set()
    for link in robot_geometry(urdf):
        cur = link
        while cur in parent_joint:
            jn, par = parent_joint[cur]
            if jn in moving:
                out.add(link)
                break
            cur = par
    return out


class RaycastCamera:
    """Depth + segmentation of a ``World``'s head camera by ray casting; see the module docstring.

    ``render(link_poses, object_poses)`` (both ``{name: T_base_*}``) returns
    ``(depth (H, W) float32 m with NaN = no return or outside [near, far],
    seg (H, W) int32 catalogue class id)``. ``nthreads``: Embree threads (0 = all).
    ``rows``: ``(first, last, step)``: cast only the image rows ``first, first + step, ...``
    below ``last`` (the other pixels stay empty), so that several processes share a frame
    (``sim.async_raycast``: process k of n casts rows k, k + n, ...); per pixel the cast
    is the whole image's."""

    def __init__(self, world, camera: CameraModel | None = None, nthreads: int = 1, clip_near: float | None = None,
                 rows: tuple | None = None):
        import pybullet as p
        from tradedctl.sim.world import RENDER_NEAR
        #: nothing nearer than this is seen (pybullet's near clipping plane)
        self.clip_near = float(RENDER_NEAR if clip_near is None else clip_near)
        #: a part whose pose (4x4 entries) moved less than this since its last cast reuses it
        self.reuse_tol = 1e-6
        from tradedctl.scene.catalogue import spec
        self.camera = cam = camera or world.camera
        self.nthreads = int(nthreads)
        self.T_camera_base = invert(cam.T_base_camera)
        u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
        self.dirs = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(u.shape)],
                             axis=-1).astype(np.float32).reshape(-1, 3)   # (H W, 3) camera frame, row-major
        r = (0, cam.height, 1) if rows is None else tuple(int(x) for x in rows) + (1,) * (3 - len(rows))
        self.rows = (max(0, r[0]), min(cam.height, r[1]), max(1, r[2]))
        band = np.arange(*self.rows)
        #: the flat indices of the pixels this caster casts (row-major)
        self.pixels = (band[:, None] * cam.width + np.arange(cam.width)[None, :]).ravel()
        self._all_pixels = self.pixels
        # static bodies of the world (floor, table, legs): from pybullet itself
        self.world_parts = []
        skip = {world.robot} | set(world.bodies.values())
        for i in range(p.getNumBodies(physicsClientId=world.cid)):
            b = p.getBodyUniqueId(i, physicsClientId=world.cid)
            if b in skip:
                continue
            pos, quat = p.getBasePositionAndOrientation(b, physicsClientId=world.cid)
            T_base_body = world.T_base_world @ pose_from_pq(pos, quat)
            for vs in p.getVisualShapeData(b, physicsClientId=world.cid):
                if vs[1] != -1:
                    continue
                if vs[2] == p.GEOM_BOX:
                    V, F = _box(vs[3])
                elif vs[2] == p.GEOM_MESH:
                    import trimesh
                    m = trimesh.load(vs[4].decode(), force="mesh", process=False)
                    V, F = np.asarray(m.vertices) * np.asarray(vs[3]), np.asarray(m.faces)
                else:
                    continue
                T = T_base_body @ pose_from_pq(vs[5], vs[6])
                self.world_parts.append(_Part(V @ T[:3, :3].T + T[:3, 3], F))
        self.link_parts = {n: _Part(V, F) for n, (V, F) in robot_geometry().items()}
        self.moving_links = _arm_links()
        self.static_links = [n for n in self.link_parts if n not in self.moving_links]
        self._spec = spec
        self.object_parts = {}
        self._static = None            # (depth, seg) of the static layer
        self._static_poses = None      # the static links' poses it was rendered at
        #: the last clean image, for a frame in which nothing moved: (part ids, depth, seg,
        #: valid pixels, their depths, their noise sigma)
        self._composed = None
        self._last_names = None        # the parts of the last cast (nothing moved: it holds)
        #: rays cast by the last render (for benchmarks)
        self.last_rays = 0

    def _object_part(self, name):
        if name not in self.object_parts:
            import trimesh
            sp = self._spec(name)
            m = trimesh.load(str(sp.mesh_path), force="mesh", process=False)
            self.object_parts[name] = _Part(np.asarray(m.vertices), np.asarray(m.faces), sp.class_id)
        return self.object_parts[name]

    def _window(self, part: _Part, T_cam_part):
        """``(pixels, zmin)``: the flat indices (row-major, int64) of the pixels that can see
        ``part`` (those inside its projected hull grown by 1.5 px) and the part's nearest
        possible depth; None when it cannot be seen. The hull (a k-DOP of the mesh) is
        clipped at the near plane first, so a link beside the camera, partly behind it,
        still gets a tight window."""
        cam = self.camera
        H, W = cam.height, cam.width
        zn = self.clip_near
        P = part.hull @ T_cam_part[:3, :3].T + T_cam_part[:3, 3]
        front = P[:, 2] > zn
        if not front.any():
            return None
        zmin = max(float(P[:, 2].min()), zn)
        if not front.all():
            a, b = P[part.hull_edges[:, 0]], P[part.hull_edges[:, 1]]
            cross = (a[:, 2] > zn) != (b[:, 2] > zn)
            s = (zn - a[cross, 2]) / (b[cross, 2] - a[cross, 2])
            P = np.vstack([P[front], a[cross] + s[:, None] * (b[cross] - a[cross])])
        u = cam.fx * P[:, 0] / P[:, 2] + cam.cx
        v = cam.fy * P[:, 1] / P[:, 2] + cam.cy
        grow = 1.5
        c0, c1 = max(int(np.floor(u.min() - grow)), 0), min(int(np.ceil(u.max() + grow)), W - 1)
        first, last, step = self.rows
        r0, r1 = max(int(np.floor(v.min() - grow)), first), min(int(np.ceil(v.max() + grow)), last - 1)
        r0 = first + -(-(r0 - first) // step) * step               # the band's first row >= r0
        if c1 < c0 or r1 < r0:
            return None
        rows = np.arange(r0, r1 + 1, step)
        lo = np.full(len(rows), float(c0))
        hi = np.full(len(rows), float(c1))
        try:
            from scipy.spatial import ConvexHull
            # per row, the interval of u the hull's half-planes leave: a u + b v + d <= grow
            eq = ConvexHull(np.column_stack([u, v])).equations
            rhs = -(eq[:, 1][None, :] * rows[:, None] + (eq[:, 2] - grow)[None, :])
            ea = eq[:, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                bound = rhs / ea[None, :]
            lo = np.maximum(lo, np.max(np.where(ea < -1e-12, bound, -np.inf), axis=1))
            hi = np.minimum(hi, np.min(np.where(ea > 1e-12, bound, np.inf), axis=1))
            flat = np.abs(ea) <= 1e-12
            if flat.any():
                hi[np.any(rhs[:, flat] < 0, axis=1)] = -np.inf     # 0 <= rhs fails: row outside
        except Exception:
            pass                                                   # degenerate hull: the rectangle
        lo_i = np.ceil(lo).astype(np.int64)
        n = np.maximum(np.floor(hi).astype(np.int64) - lo_i + 1, 0)
        total = int(n.sum())
        if total == 0:
            return None
        start = rows * W + lo_i                                    # flat index of each row's first pixel
        before = np.cumsum(n) - n
        pix = np.repeat(start - before, n) + np.arange(total)
        return pix, zmin

    def _cast_front(self, scene, rays, max_layers: int = 4):
        """Ray parameter of the nearest *front-facing* hit (inf = none). OpenGL, as pybullet
        draws, culls back faces: a ray that starts inside a mesh (cut by the near plane)
        sees through its inside, so a back-face hit is cast again from just beyond it."""
        r = scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.nthreads)
        t = r["t_hit"].numpy()
        nrm = r["primitive_normals"].numpy()
        back = np.einsum("ij,ij->i", nrm, rays[:, 3:]) > 0
        back &= np.isfinite(t)
        if not back.any():
            return t
        t = t.copy()
        done = np.zeros_like(t)
        for _ in range(max_layers):
            idx = np.flatnonzero(back)
            if len(idx) == 0:
                break
            step = t[idx] + 1e-5
            done[idx] += step
            sub = rays[idx].copy()
            sub[:, :3] += step[:, None] * sub[:, 3:]
            r = scene.cast_rays(o3d.core.Tensor.from_numpy(sub), nthreads=self.nthreads)
            ts, ns = r["t_hit"].numpy(), r["primitive_normals"].numpy()
            t[idx] = ts
            back[:] = False
            back[idx] = np.isfinite(ts) & (np.einsum("ij,ij->i", ns, sub[:, 3:]) > 0)
        return t + done

    def _cast(self, part: _Part, T_cam_part, depth, seg, full: bool = False, win=None, skip: bool = False):
        """Cast ``part`` at ``T_cam_part`` into the pixels that can see it; keep nearer hits
        (``depth``, ``seg``: flat images). A part at the pose of its last complete cast
        (within ``reuse_tol``) reuses that cast. ``win``: its window if already computed.
        ``skip``: leave out the pixels where ``depth`` is already nearer than the part can
        be (occlusion culling); such a cast is not complete, so it is never reused."""
        c = part.cache
        if c is not None and c[3] and c[4] == full and np.max(np.abs(c[0] - T_cam_part)) <= self.reuse_tol:
            pix, h, n = c[1], c[2], 0
        else:
            if win is None:
                win = (self._all_pixels, 0.0) if full else self._window(part, T_cam_part)
            pix, h, n, complete = None, None, 0, True
            if win is not None:
                pix, zmin = win
                if skip:
                    keep = depth[pix] > zmin
                    if not keep.all():
                        pix, complete = pix[keep], False
                d = self.dirs[pix]
                R, t = T_cam_part[:3, :3], T_cam_part[:3, 3]
                rays = np.empty((len(d), 6), dtype=np.float32)
                # rays start on the renderer's near clipping plane (z = clip_near), as OpenGL clips
                rays[:, 3:] = d @ R.astype(np.float32)          # R^T d per row
                rays[:, :3] = -(R.T @ t) + self.clip_near * rays[:, 3:]
                h = self._cast_front(part.scene, rays)
                h += self.clip_near
                n = len(d)
                hitting = np.isfinite(h)                         # keep only the pixels it hits
                pix, h = pix[hitting], h[hitting]
            part.cache = (np.array(T_cam_part, dtype=float), pix, h, complete, full)
        if pix is None or len(pix) == 0:
            return n
        closer = h < depth[pix]
        q = pix[closer]
        depth[q] = h[closer]
        seg[q] = part.class_id
        return n

    def render(self, link_poses: dict, object_poses: dict, rng: np.random.Generator | None = None):
        clean = self.cast(link_poses, object_poses)
        if clean is not None:
            self._composed = (self._last_names,) + finish_clean(*clean, self.camera)
        # (None: nothing moved since the last frame: the same clean image, fresh noise)
        return add_noise(*self._composed[1:], rng, self.camera)

    def cast(self, link_poses: dict, object_poses: dict):
        """The clean flat ``(depth, seg)`` (inf / 0 where nothing is hit; only ``rows`` cast)
        of these poses, or None when nothing moved since the last cast (that result holds)."""
        cam = self.camera
        Tcb = self.T_camera_base
        n_rays = 0
        static_poses = np.array([link_poses[n] for n in self.static_links if n in link_poses])
        static_same = not (self._static is None or self._static_poses is None
                           or static_poses.shape != self._static_poses.shape
                           or np.max(np.abs(static_poses - self._static_poses), initial=0.0) > 1e-7)
        if not static_same:
            depth = np.full(cam.height * cam.width, np.inf, dtype=np.float32)
            seg = np.zeros(cam.height * cam.width, dtype=np.int32)
            for part in self.world_parts:
                n_rays += self._cast(part, Tcb, depth, seg, full=True)
            for n in self.static_links:
                if n in link_poses:
                    n_rays += self._cast(self.link_parts[n], Tcb @ link_poses[n], depth, seg)
            self._static, self._static_poses = (depth, seg), static_poses
        # moving links and objects: those at their last cast's pose first (free), then the
        # others nearest first, each skipping the pixels already nearer than it can be
        todo = [(self.link_parts[n], Tcb @ link_poses[n]) for n in self.moving_links if n in link_poses]
        todo += [(self._object_part(n), Tcb @ np.asarray(T, dtype=float)) for n, T in object_poses.items()]
        # still: at the pose of its last (not full-image) cast; reusable: that cast was complete
        stills = [c is not None and not c[4] and np.max(np.abs(c[0] - T)) <= self.reuse_tol
                  for c, T in ((part.cache, T) for part, T in todo)]
        reusable = [st and part.cache[3] for st, (part, _) in zip(stills, todo)]
        names = [id(part) for part, _ in todo]
        if static_same and all(reusable) and self._last_names is not None and self._last_names == names:
            self.last_rays = 0
            return None
        depth, seg = self._static[0].copy(), self._static[1].copy()
        moved = []
        for k, ((part, T), still, reuse) in enumerate(zip(todo, stills, reusable)):
            if reuse:
                n_rays += self._cast(part, T, depth, seg)
            else:
                win = self._window(part, T)
                if win is None:
                    part.cache = (np.array(T, dtype=float), None, None, True, False)
                else:
                    # a part that stopped is cast completely (once), to be reused from then on
                    moved.append((win[1], k, part, T, win, not still))
        for _, _, part, T, win, skip in sorted(moved, key=lambda m: m[:2]):
            n_rays += self._cast(part, T, depth, seg, win=win, skip=skip)
        self.last_rays = n_rays
        self._last_names = names
        return depth, seg

    def render_world(self, world, noise: bool | None = None):
        """Depth and segmentation of ``world``'s current state (its noise setting and rng by default)."""
        use_noise = world.noise if noise is None else noise
        return self.render(world.link_poses(), world.object_poses(), world.rng if use_noise else None)
