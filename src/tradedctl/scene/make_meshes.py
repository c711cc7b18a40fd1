"""Generate the seven object meshes: ``python -m tradedctl.scene.make_meshes``.

Writes ``meshes/<name>.obj`` (visual + geometry used by perception and
planning) and, for the concave objects, ``meshes/<name>_vhacd.obj`` (a
convex decomposition by pybullet's built-in V-HACD, used by the sim as the
dynamic collision shape). Units are metres; the object frame is the centre
of the bottom face with z up, so an object resting on the table has its
frame on the table top.

Every mesh is procedural (trimesh builders), sized like the real objects:
a 4 cm toy block and a 4 cm ball (Baxter's electric gripper with the
extended narrow fingers opens to a 4.6 cm gap between the finger tips), a Duplo-sized
2x4 brick, a 8 cm x 10 cm mug, a 15 cm x 6 cm bowl, a jug with a handle and
a teapot with body, lid knob, spout and handle. The one small helper here,
``_tube`` (a circle swept along a polyline), exists because trimesh's
``sweep_polygon`` needs shapely, which this environment does not ship.
Parts are concatenated (not boolean-unioned, manifold3d is not available);
a handle's ends are sunk into the wall so that no part pokes into a cavity.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import trimesh

from tradedctl.scene.catalogue import CATALOGUE, OBJECT_NAMES, mesh_dir


def _revolve(profile, sections=64):
    """Solid of revolution about z of a closed (r, z) profile that starts and ends on the axis."""
    return trimesh.creation.revolve(np.asarray(profile, dtype=float), sections=sections)


def _tube(path, radius, sides=16):
    """A closed tube of circular section swept along a 3D polyline (capped ends)."""
    P = np.asarray(path, dtype=float)
    n = len(P)
    T = np.gradient(P, axis=0)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    ref = np.array([0.0, 1.0, 0.0]) if abs(T[0, 1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    verts = []
    N = np.cross(T[0], ref)
    N /= np.linalg.norm(N)
    ang = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    for i in range(n):
        # parallel transport of the normal keeps the tube from twisting
        N = N - T[i] * np.dot(N, T[i])
        N /= np.linalg.norm(N)
        B = np.cross(T[i], N)
        ring = P[i] + radius * (np.outer(np.cos(ang), N) + np.outer(np.sin(ang), B))
        verts.append(ring)
    V = np.vstack(verts + [P[:1], P[-1:]])
    F = []
    for i in range(n - 1):
        for k in range(sides):
            a, b = i * sides + k, i * sides + (k + 1) % sides
            c, d = a + sides, b + sides
            F += [[a, b, d], [a, d, c]]
    s0, s1 = n * sides, n * sides + 1
    for k in range(sides):
        F.append([s0, (k + 1) % sides, k])
        F.append([s1, (n - 1) * sides + k, (n - 1) * sides + (k + 1) % sides])
    m = trimesh.Trimesh(V, np.array(F), process=True)
    m.fix_normals()
    return m


def _handle(x0, z_low, z_high, reach, radius):
    """A C-shaped handle in the xz-plane from (x0, z_high) out to x0 + reach and back to (x0, z_low)."""
    zc, rz = 0.5 * (z_low + z_high), 0.5 * (z_high - z_low)
    t = np.linspace(np.pi / 2, -np.pi / 2, 24)
    path = np.column_stack([x0 + reach * np.cos(t), np.zeros_like(t), zc + rz * np.sin(t)])
    # sink both ends 6 mm into the wall
    path = np.vstack([path[0] - [0.006, 0, 0], path, path[-1] - [0.006, 0, 0]])
    return _tube(path, radius)


def cube():
    return trimesh.creation.box((0.04, 0.04, 0.04)).apply_translation((0, 0, 0.02))


def sphere():
    r = 0.02
    return trimesh.creation.icosphere(subdivisions=3, radius=r).apply_translation((0, 0, r))


def lego_toy():
    """A Duplo-sized 2x4 brick: 64 x 32 x 24 mm body with eight studs."""
    body = trimesh.creation.box((0.0638, 0.0318, 0.0240)).apply_translation((0, 0, 0.012))
    parts = [body]
    for i in range(4):
        for j in range(2):
            s = trimesh.creation.cylinder(radius=0.0047, height=0.0045, sections=24)
            s.apply_translation(((i - 1.5) * 0.016, (j - 0.5) * 0.016, 0.0240 + 0.00225 - 0.0002))
            parts.append(s)
    return trimesh.util.concatenate(parts)


def cup():
    """A mug: 8 cm wide, 10 cm tall, 4 mm wall, 6 mm base, handle on +x."""
    R, H, w, b = 0.04, 0.10, 0.004, 0.006
    body = _revolve([(0, 0), (R, 0), (R, H), (R - w, H), (R - w, b), (0, b)])
    handle = _handle(R - 0.001, 0.022, 0.082, 0.028, 0.0055)
    return trimesh.util.concatenate([body, handle])


def bowl():
    """A bowl: 15 cm wide, 6 cm tall, elliptical wall 5 mm, 5 cm foot."""
    R, H, w = 0.075, 0.06, 0.005
    t = np.linspace(0, np.pi / 2, 16)
    outer = [(0.025 + (R - 0.025) * np.sin(a), H * (1 - np.cos(a))) for a in t]
    inner = [(0.025 + (R - w - 0.025) * np.sin(a), w + (H - w) * (1 - np.cos(a))) for a in t][::-1]
    prof = [(0, 0)] + outer + inner + [(0, w)]
    return _revolve(prof)


def jug():
    """A jug: 11 cm bulged body, 18 cm tall, neck 8 cm, handle on -x."""
    z = np.linspace(0, 0.18, 19)
    r_out = 0.045 + 0.012 * np.sin(np.pi * np.clip(z / 0.13, 0, 1)) - 0.006 * np.clip((z - 0.13) / 0.05, 0, 1)
    w, b = 0.004, 0.008
    outer = list(zip(r_out, z))
    inner = [(r - w, zz) for r, zz in zip(r_out, z) if zz >= b][::-1]
    body = _revolve([(0, 0)] + outer + inner + [(0, b)])
    handle = _handle(0.045, 0.04, 0.16, 0.035, 0.007)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi, (0, 0, 1)))
    # a pouring lip on +x
    lip = trimesh.creation.box((0.02, 0.03, 0.006)).apply_translation((0.044, 0, 0.177))
    return trimesh.util.concatenate([body, handle, lip])


def teapot():
    """A teapot: squat body 14 cm wide / 11 cm tall with lid knob, spout on +x, handle on -x."""
    t = np.linspace(-np.pi / 2, np.pi / 2, 24)
    zc, rz, rr = 0.055, 0.055, 0.07
    prof = [(0.0, 0.0)] + [(max(rr * np.cos(a), 0.0), zc + rz * np.sin(a)) for a in t[1:-1]] + [(0.0, 0.11)]
    prof[1] = (0.045, 0.0)  # flat foot
    body = _revolve(prof)
    lid = _revolve([(0, 0.105), (0.03, 0.105), (0.028, 0.112), (0.008, 0.116), (0.008, 0.122),
                    (0.012, 0.126), (0, 0.13)], sections=32)
    s = np.linspace(0, 1, 12)
    spout_path = np.column_stack([0.055 + 0.06 * s, np.zeros_like(s), 0.035 + 0.055 * s ** 1.3])
    spout = _tube(spout_path, 0.009)
    handle = _handle(0.06, 0.03, 0.095, 0.035, 0.006)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi, (0, 0, 1)))
    return trimesh.util.concatenate([body, lid, spout, handle])


BUILDERS = {"cube": cube, "sphere": sphere, "lego_toy": lego_toy, "teapot": teapot,
            "cup": cup, "jug": jug, "bowl": bowl}


def vhacd(obj_in: Path, obj_out: Path, resolution: int = 200000) -> None:
    """Convex decomposition with pybullet's built-in V-HACD (written as a multi-object OBJ)."""
    import tempfile
    import pybullet as p
    cid = p.connect(p.DIRECT)
    try:
        with tempfile.NamedTemporaryFile(suffix=".log") as log:
            p.vhacd(str(obj_in), str(obj_out), log.name, resolution=resolution, concavity=0.0015,
                    maxNumVerticesPerCH=48, minVolumePerCH=1e-6, physicsClientId=cid)
    finally:
        p.disconnect(cid)


def build(names=OBJECT_NAMES, out_dir: Path | None = None, decompose: bool = True) -> dict:
    """Write the meshes; returns {name: extents}."""
    out_dir = Path(out_dir or mesh_dir())
    out_dir.mkdir(parents=True, exist_ok=True)
    ext = {}
    for name in names:
        m = BUILDERS[name]()
        lo = m.bounds[0]
        assert abs(lo[2]) < 1e-6, f"{name}: bottom not at z=0"
        path = out_dir / f"{name}.obj"
        m.export(str(path), include_normals=False, include_texture=False)
        ext[name] = tuple(np.round(m.extents, 4))
        if decompose and CATALOGUE[name].concave:
            vhacd(path, out_dir / f"{name}_vhacd.obj")
    return ext


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: meshes/ of the package)")
    ap.add_argument("--no-vhacd", action="store_true", help="skip the convex decompositions")
    ap.add_argument("names", nargs="*", default=list(OBJECT_NAMES))
    a = ap.parse_args(argv)
    for n, e in build(a.names, a.out, not a.no_vhacd).items():
        print(f"{n:10s} extents {e[0]:.3f} x {e[1]:.3f} x {e[2]:.3f} m")


if __name__ == "__main__":
    main()
