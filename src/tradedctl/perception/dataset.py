"""Rendered detection data sets: random scenes from the head camera.

Each sample is one :meth:`World.render` of a random scene: a random subset
(1..7) of the catalogue objects placed by ``World.set_scene`` with a
per-sample seed, and in a share of the samples Baxter's arms at random joint
positions (within limits, biased toward the table) so the detector learns
to ignore them. Instance masks, labels and boxes come from the sim's
segmentation (class id per pixel; every object appears at most once).
Scenes are only settled for 0.02 s of sim time (the placements already
stand upright on the table; a full settle costs more than the render).

Storage (never committed; default ``datasets/<name>/``): shards
``shard_00000.npz`` with ``rgb`` (K, h, w, 3) uint8 and ``seg`` (K, h, w)
uint8, rendered by the head camera at 1/``--scale`` resolution (2: 320x240,
the detector's working resolution, which also halves the render cost), plus
``meta.json``. Generation is resumable: existing complete shards are kept.

Domain randomisation (``--appearance`` / ``--camera``; the detector must know
the objects by their shape, not their paint, issue 17). Per render and seeded:

* ``train`` appearance: every object painted a random colour (HSV: any hue
  except the held-out band :data:`HELDOUT_HUE`, saturation from grey to
  full, value 0.2-1; 15 % keep the catalogue colour), random table, leg and
  floor colours, random light direction; noise textures are added at
  training time (``perception.augment``), where the instance masks are known.
* ``heldout``: objects painted only in hues of :data:`HELDOUT_HUE` (never
  rendered in training), table / floor / light as the catalogue scene;
  ``swap``: each object painted another object's catalogue colour;
  ``catalogue``: the catalogue's colours (the sim's default look).
* ``random`` camera: pitch 10-60 deg, distance 0.55-1.5 m (clamped so the eye
  stays in front of Baxter's torso), a look-at point anywhere in the
  placement region, azimuth +-35 deg about the head camera's; ``head``: the
  head camera; ``pitch30`` / ``pitch60`` (test conditions,
  :data:`CAMERA_CONDITIONS`): the head camera's look-at point from 0.85 m at
  30 deg (azimuth 117 deg) / from 1.0 m at 60 deg. ``tilted`` (session 7, the training sets
  nearer the test conditions): as ``random``, with the pitch 20-60 deg, 60 % of it drawn in
  25-40 deg (:data:`TILTED_PITCH`), where the pitch-30 condition misses most.
* occlusion: random arm poses in ``--p-arms`` of the samples, and object gaps
  of 0.5-4 cm so that neighbours hide each other (with ``train`` appearance).
  ``--occlude`` (the partial-occlusion test set, issue 17): the scene is built
  so that objects hide each other on purpose (:func:`occluding_placement`):
  every object after the first is put between the camera and an object
  already placed, shifted sideways, so that it hides a part of it; in
  ``--p-arms`` of the renders the arms take the one of 6 random poses that
  leaves the most objects 50-90 % visible. ``--cheap`` (session 5, the rendered
  occlusion *training* sets): the arm poses are screened by casting rays
  (:func:`rays_arm_pose`, 24 candidates, no render each) and only the best two
  are rendered, the last of them being the sample; the placement searches in
  1 cm steps with 40 tries. About 1 s a render at load 8, against 6-17 s.
  The placement's search skips footprints whose bounding circles are apart and
  stops a ray that has left the region: exact, so the test sets are unchanged.

Shards also hold ``depth`` (K, h, w) uint16 millimetres (0 = no return),
``T_base_camera`` (K, 4, 4) and ``poses`` (K, 7, 4, 4) ``T_base_obj`` per
class (NaN when absent), so that benchmarks can measure each object's
visible share and the detector can be given depth.

CLI::

    python -m tradedctl.perception.dataset --out datasets/train --n 3000 --seed 1
    python -m tradedctl.perception.dataset --out datasets/det_dr --n 2400 --seed 21 \
        --appearance train --camera random
    python -m tradedctl.perception.dataset --out datasets/s5/train_occ_rand --n 300 --seed 5101 \
        --appearance train --camera random --region table --occlude --cheap --p-arms 0.6
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from tradedctl.scene.catalogue import CATALOGUE, OBJECT_NAMES

SHARD = 100
#: Random arm poses tried per render of the occlusion set (``--occlude``).
OCCLUDE_ARM_TRIES = 6
#: Hue band (HSV hue in [0, 1)) never painted on an object in training: yellow-green/chartreuse,
#: which no catalogue colour is near. The ``heldout`` test colours are drawn from its inner part
#: (:data:`HELDOUT_TEST_HUE`) so that training-time colour jitter cannot reach them either.
HELDOUT_HUE = (0.21, 0.33)
HELDOUT_TEST_HUE = (0.235, 0.305)
APPEARANCES = ("catalogue", "train", "heldout", "swap")
#: Test camera conditions: name -> (pitch deg, distance m, azimuth deg or None = the head camera's),
#: looking at the head camera's look-at point (pitch30 from the robot's left front, where a camera
#: that low and far can stand clear of Baxter's torso).
CAMERA_CONDITIONS = {"pitch30": (30.0, 0.85, 117.0), "pitch60": (60.0, 1.0, None)}
#: ``tilted`` random camera: (pitch range, focus range, share of draws in the focus range), deg.
TILTED_PITCH = ((20.0, 60.0), (25.0, 40.0), 0.6)
#: Camera modes drawn per render (a random pose looking at a point of the region).
RANDOM_CAMERAS = ("random", "tilted")
#: Where a render's objects stand (``--region``), base-frame x and y ranges of the object centres:
#: ``placement`` is the scenes' region (``workspace.PLACEMENT_X/Y``); ``table`` is the whole table
#: front the arms reach (from the table's near edge, x 0.40, out to 0.85 m, and 10-15 cm beyond the
#: placement region on either side), so that a detector trained on it has seen objects nearer the
#: robot than the scenes put them (issue 17: the first RGB-D weights found 45 % there).
REGIONS = {"placement": None, "table": ((0.45, 0.85), (-0.80, 0.10))}


def region_ranges(region: str):
    """(x_range, y_range) of a ``REGIONS`` name."""
    from tradedctl.scene import workspace
    if region not in REGIONS:
        raise ValueError(f"unknown region {region!r}; known: {', '.join(REGIONS)}")
    return REGIONS[region] or (workspace.PLACEMENT_X, workspace.PLACEMENT_Y)


def random_arm_pose(rng: np.random.Generator) -> dict:
    """Random joint positions for both arms (uniform within joint limits)."""
    from tradedctl.scene import baxter
    q = {}
    for arm in ("left", "right"):
        names = baxter.arm_joint_names(arm)
        lo, hi, _ = baxter.joint_limits(arm)
        vals = rng.uniform(lo, hi)
        q.update(dict(zip(names, vals.tolist())))
    return q


def random_objects(rng: np.random.Generator, min_n: int = 1, max_n: int = 7) -> list:
    n = int(rng.integers(min_n, max_n + 1))
    return [OBJECT_NAMES[i] for i in sorted(rng.choice(len(OBJECT_NAMES), n, replace=False))]


def downscale(rgb: np.ndarray, seg: np.ndarray, scale: int):
    if scale == 1:
        return rgb, seg
    h, w = seg.shape
    h2, w2 = h // scale, w // scale
    r = rgb[:h2 * scale, :w2 * scale].reshape(h2, scale, w2, scale, 3).astype(np.float32)
    r = (r.mean(axis=(1, 3)) + 0.5).astype(np.uint8)
    s = seg[scale // 2::scale, scale // 2::scale][:h2, :w2]
    return r, s


def _hsv_rgba(h, s, v):
    import colorsys
    return (*colorsys.hsv_to_rgb(float(h) % 1.0, float(s), float(v)), 1.0)


def _train_hue(rng) -> float:
    """A hue outside :data:`HELDOUT_HUE`, uniform over the rest of the circle."""
    lo, hi = HELDOUT_HUE
    h = rng.uniform(0.0, 1.0 - (hi - lo))
    return h if h < lo else h + (hi - lo)


def _leaving(c, ray, x_rng, y_rng) -> bool:
    """True when the centre ``c`` is outside the ranges and moving along ``ray`` takes it further out
    (then no later point of the ray is inside)."""
    return bool((c[0] < x_rng[0] and ray[0] <= 0) or (c[0] > x_rng[1] and ray[0] >= 0)
                or (c[1] < y_rng[0] and ray[1] <= 0) or (c[1] > y_rng[1] and ray[1] >= 0))


def occluding_placement(names, rng: np.random.Generator, eye, gap: float = 0.005,
                        tries: int = 200, region: str = "placement", first=None, step: float = 0.005) -> dict:
    """``{name: T_base_obj}`` upright on the table, built so that objects hide each other: the
    first object anywhere in the placement region; each next one in front of a random object
    already placed, on the table ray toward the camera ``eye`` (base frame), at a distance that
    keeps the footprints ``gap`` apart (plus 0-3 cm) and shifted sideways by up to 0.6 of the
    two objects' radii (uniform; an object is put in front of one not taller than itself where
    there is one), so that it hides anything from nothing to most of the one behind.
    Objects that find no such place are left out (at least one stays). Footprints as
    ``scene.scenes.place``; the ``region`` (:data:`REGIONS`; the first object's centre) is widened
    10 cm toward the camera and 5 cm to either side (``table``: footprints on the table). ``first``:
    (x, y) about which the first object is put (within 5 cm; e.g. where a random camera looks);
    ``step``: of the search along the ray (the ``--cheap`` training renders: 1 cm, with 40 tries)."""
    from tradedctl.geometry import make_pose, rot_z
    from tradedctl.scene import workspace
    from tradedctl.scene.scenes import footprint, polygon_distance

    def spec_height(m):
        return float(CATALOGUE[m].extents[2])
    rx, ry = region_ranges(region)
    # the table's near edge: only the other regions are held on it (the occlusion test set of the
    # scenes' region, seed 9006, was drawn without this test and stays reproducible)
    edge = workspace.TABLE_CENTER[0] - workspace.TABLE_SIZE[0] / 2 if region != "placement" else -np.inf
    x_rng = (max(rx[0] - 0.10, edge + 0.02), rx[1])
    y_rng = (ry[0] - 0.05, ry[1] + 0.05)
    eye_xy = np.asarray(eye, float)[:2]
    placed, polys = {}, []
    for k, n in enumerate(names):
        fp = footprint(n)
        r_n = float(np.linalg.norm(fp, axis=1).max())
        for _ in range(tries):
            yaw = rng.uniform(-np.pi, np.pi)
            if not placed:
                if first is None:
                    c = np.array([rng.uniform(*rx), rng.uniform(*ry)])
                else:
                    c = np.clip(np.asarray(first, float)[:2] + rng.uniform(-0.05, 0.05, 2),
                                [rx[0], ry[0]], [rx[1], ry[1]])
            else:
                # hide one that is not taller (a low object in front hides little at a steep camera)
                hs = [spec_height(m) for m in placed]
                low = [i for i, h in enumerate(hs) if h <= spec_height(n) + 0.01] or list(range(len(polys)))
                j = int(low[int(rng.integers(len(low)))])
                cj, rj, _ = polys[j]
                ray = eye_xy - cj
                ray /= max(np.linalg.norm(ray), 1e-9)
                side = np.array([-ray[1], ray[0]])
                lat = rng.uniform(-0.6, 0.6) * (r_n + rj)
                # the nearest distance along the ray that keeps the footprints apart (session 5:
                # the footprints' bounding circles skip the exact test where they are apart, and a
                # centre that has left the region and moves on away from it ends the search; both
                # exact, so every placement, the test sets' included, is the one drawn before)
                for along in np.arange(0.0, r_n + rj + 0.1, step):
                    c = cj + along * ray + lat * side
                    if _leaving(c, ray, x_rng, y_rng):
                        break
                    poly = fp @ rot_z(yaw)[:2, :2].T + c
                    if all(np.linalg.norm(c - cq) - r_n - rq >= gap or polygon_distance(poly, q) >= gap
                           for cq, rq, q in polys):
                        break
                c = c + rng.uniform(0.0, 0.03) * ray
            poly = fp @ rot_z(yaw)[:2, :2].T + c
            if not (x_rng[0] <= c[0] <= x_rng[1] and y_rng[0] <= c[1] <= y_rng[1]) \
                    or poly[:, 0].min() < edge:   # on the table
                continue
            if all(np.linalg.norm(c - cq) - r_n - rq >= gap or polygon_distance(poly, q) >= gap
                   for cq, rq, q in polys):
                polys.append((c, r_n, poly))
                placed[n] = make_pose(rot_z(yaw), (c[0], c[1], workspace.TABLE_TOP_Z))
                break
    return placed


def rays_arm_pose(world, names, rng: np.random.Generator, tries: int = 24, n_rays: int = 64,
                  band=(0.5, 0.9), keep: int = 2):
    """Occluding arm poses of a ``--cheap`` occlusion render, screened geometrically (session 5,
    issue 17): ``tries`` random arm poses are scored by casting rays (pybullet ``rayTestBatch``)
    from the camera to up to ``n_rays`` points of each object's visible surface (its pixels in a
    render with the arms home, back-projected); an object's share of rays that hit the robot is
    the share the arm hides. Returns (the ``keep`` best poses, best first, by the number of
    objects left ``band`` visible, then the fewest hidden more; the home render's segmentation).
    The rays meet Baxter's collision shapes (cylinders of 6 cm radius), slimmer than its visual
    meshes, so they under-estimate what the arm hides: the caller renders the kept few and keeps
    the best by the render. A candidate costs a joint reset and one ray batch (about 10 ms),
    against a render each (0.1-1 s on the shared CPU) in the test sets' search. Written here: it
    needs the sim's bodies, its camera and its segmentation together."""
    import pybullet as p
    home = world.joint_positions()
    f = world.render()
    seg, depth = np.asarray(f.seg), np.asarray(f.depth, float)
    cam = world.camera
    T_wc = world.T_world_camera()
    origin = T_wc[:3, 3]
    pts, owner = [], []
    for k, m in enumerate(names):
        v, u = np.nonzero((seg == CATALOGUE[m].class_id) & np.isfinite(depth))
        if len(v) < 20:
            continue
        pick = rng.choice(len(v), min(n_rays, len(v)), replace=False)
        v, u = v[pick], u[pick]
        z = depth[v, u]
        pc = np.column_stack([(u - cam.cx) * z / cam.fx, (v - cam.cy) * z / cam.fy, z])
        pw = pc @ T_wc[:3, :3].T + T_wc[:3, 3]
        d = pw - origin   # stop 1 cm short of the surface: the object itself is never the hit
        pts.append(pw - 0.01 * d / np.linalg.norm(d, axis=1, keepdims=True))
        owner += [k] * len(pw)
    if not pts:
        return [home], seg
    pts, owner = np.concatenate(pts), np.asarray(owner)
    frm = np.repeat(origin[None], len(pts), axis=0).tolist()
    counts = np.bincount(owner, minlength=len(names)).astype(float)
    ok = counts > 0
    scored = []
    for t in range(int(tries)):
        q = random_arm_pose(rng)
        world.set_joint_positions(q)
        p.performCollisionDetection(**world._p)
        hits = p.rayTestBatch(frm, pts.tolist(), **world._p)
        hidden = np.array([h[0] == world.robot for h in hits], float)
        vis = 1.0 - np.bincount(owner, weights=hidden, minlength=len(names)) / np.maximum(counts, 1)
        scored.append((int(np.sum(ok & (vis >= band[0]) & (vis < band[1]))),
                       -int(np.sum(ok & (vis < band[0]))), -t, q))
    world.set_joint_positions(home)
    scored.sort(key=lambda r: r[:3], reverse=True)
    return [r[3] for r in scored[:max(1, int(keep))]], seg


def random_appearance(rng: np.random.Generator, mode: str, names=OBJECT_NAMES) -> dict:
    """Keyword arguments of ``World.set_appearance`` for one render (see module doc)."""
    if mode == "catalogue":
        return {}
    if mode == "swap":
        perm = list(OBJECT_NAMES)
        while any(a == b for a, b in zip(perm, OBJECT_NAMES)):
            perm = list(rng.permutation(OBJECT_NAMES))
        return {"object_rgba": {n: CATALOGUE[m].rgba for n, m in zip(OBJECT_NAMES, perm)}}
    if mode == "heldout":
        return {"object_rgba": {n: _hsv_rgba(rng.uniform(*HELDOUT_TEST_HUE), rng.uniform(0.4, 1.0),
                                             rng.uniform(0.35, 1.0)) for n in names}}
    if mode != "train":
        raise ValueError(f"unknown appearance {mode!r}; known: {APPEARANCES}")
    cols = {}
    for n in names:
        r = rng.random()
        if r < 0.15:
            cols[n] = CATALOGUE[n].rgba
        elif r < 0.3:   # greys, white, black
            cols[n] = _hsv_rgba(0.0, rng.uniform(0.0, 0.12), rng.uniform(0.1, 1.0))
        else:
            cols[n] = _hsv_rgba(_train_hue(rng), rng.uniform(0.25, 1.0), rng.uniform(0.2, 1.0))
    az, el = rng.uniform(-np.pi, np.pi), np.radians(rng.uniform(20.0, 90.0))
    return {"object_rgba": cols,
            "table_rgba": _hsv_rgba(rng.random(), rng.uniform(0.0, 0.7), rng.uniform(0.25, 0.95)),
            "leg_rgba": _hsv_rgba(rng.random(), rng.uniform(0.0, 0.7), rng.uniform(0.15, 0.8)),
            "floor_rgba": _hsv_rgba(rng.random(), rng.uniform(0.0, 0.5), rng.uniform(0.15, 0.95)),
            "light_direction": [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]}


def random_camera_pose(rng: np.random.Generator, mode: str, region: str = "placement"):
    """``T_base_camera`` for one render (``head``: None = the camera model's own pose; ``random``:
    looking at a point of ``region``)."""
    from tradedctl.scene import workspace
    from tradedctl.scene.camera import HEAD_CAMERA_TARGET, camera_pose
    if mode == "head":
        return None
    if mode in CAMERA_CONDITIONS:
        pitch, dist, az = CAMERA_CONDITIONS[mode]
        return camera_pose(pitch, dist, azimuth_deg=az)
    if mode not in RANDOM_CAMERAS:
        raise ValueError(f"unknown camera {mode!r}; known: head, {', '.join(RANDOM_CAMERAS)}, "
                         f"{', '.join(CAMERA_CONDITIONS)}")
    d0 = np.asarray(HEAD_CAMERA_TARGET) - np.asarray((0.1884, 0.0, 0.7497))
    az0 = np.degrees(np.arctan2(-d0[1], -d0[0]))
    rx, ry = region_ranges(region)
    tgt = np.array([rng.uniform(*rx), rng.uniform(*ry), workspace.TABLE_TOP_Z])
    if mode == "random":
        pitch = rng.uniform(10.0, 60.0)
    else:
        (lo, hi), focus, p_focus = TILTED_PITCH
        pitch = rng.uniform(*focus) if rng.random() < p_focus else rng.uniform(lo, hi)
    az = az0 + rng.uniform(-35.0, 35.0)
    dist = rng.uniform(0.55, 1.5)
    horiz = np.cos(np.radians(pitch)) * abs(np.cos(np.radians(az)))
    dist = float(np.clip(min(dist, (tgt[0] - 0.12) / max(horiz, 1e-3)), 0.55, 1.5))
    return camera_pose(pitch, dist, target=tgt, azimuth_deg=az)


def render_sample(world, rng: np.random.Generator, p_arms: float, seed: int, home: dict | None,
                  appearance: str = "catalogue", camera: str = "head", base_camera=None,
                  occlude: bool = False, region: str = "placement", cheap: bool = False,
                  arm_tries: int = OCCLUDE_ARM_TRIES):
    """One random scene -> (rgb, seg, names, depth, T_base_camera, poses) at the world camera's
    resolution (``base_camera``: the camera model whose pose ``camera`` changes; ``occlude``:
    objects placed to hide each other, :func:`occluding_placement`; ``region``: where the
    objects stand, :data:`REGIONS`; ``cheap``, with ``occlude``: the occluding arm pose of
    ``arm_tries`` candidates is chosen by casting rays, :func:`rays_arm_pose`, not by rendering
    each (the test sets), and the placement searches in 1 cm steps with 40 tries)."""
    names = random_objects(rng, min_n=2 if occlude else 1)
    app_rng = np.random.default_rng([seed, 17])   # appearance/camera: own stream, same scenes
    if home is not None:
        world.set_joint_positions(home)
    def set_camera():
        if base_camera is not None:
            T = random_camera_pose(app_rng, camera, region)
            world.camera = base_camera if T is None else base_camera.with_pose(T)

    if occlude:
        set_camera()    # first: the placement needs the eye
        order = list(rng.permutation(names))
        T_cam = world.camera.T_base_camera
        first = None
        if camera in RANDOM_CAMERAS:   # the scene where the camera looks (its axis on the table)
            from tradedctl.scene import workspace
            o, z = T_cam[:3, 3], T_cam[:3, 2]
            if z[2] < -1e-3:
                first = o + (workspace.TABLE_TOP_Z - o[2]) / z[2] * z
        placement = occluding_placement(order, rng, T_cam[:3, 3], region=region, first=first,
                                        **({"tries": 40, "step": 0.01} if cheap else {}))
        world.set_object_poses(placement, settle=0.02)
        names = list(placement)
    else:
        gap = {} if appearance != "train" else {"gap": float(app_rng.uniform(0.005, 0.04))}
        if REGIONS[region] is not None:
            gap["x_range"], gap["y_range"] = REGIONS[region]
        for _ in range(5):
            try:
                world.set_scene(names, seed=seed, settle=0.02, **gap)
                break
            except ValueError:
                names = names[:-1] or [names[0]]
                seed += 7919
    arms = rng.random() < p_arms
    f = None
    if arms and occlude and home is not None and cheap:
        # the appearance first (it changes no segmentation), so that the render that judges the
        # best screened arm pose is the sample itself
        world.set_appearance(**random_appearance(app_rng, appearance, names))
        cands, full = rays_arm_pose(world, names, rng, arm_tries)
        n_full = {m: np.count_nonzero(full == CATALOGUE[m].class_id) for m in names}
        best_key = None
        for q in cands:
            world.set_joint_positions(q)
            fq = world.render()
            sh = [np.count_nonzero(fq.seg == CATALOGUE[m].class_id) / n_full[m] for m in names if n_full[m] >= 20]
            key = (sum(0.5 <= x < 0.9 for x in sh), -sum(x < 0.5 for x in sh))
            if best_key is None or key > best_key:
                best_key, best_q, f = key, q, fq
        world.set_joint_positions(best_q)
    elif arms and occlude and home is not None:
        # the arm as an occluder: of a few random arm poses, the one that hides 10-50 % of the
        # most objects (pixel counts against the render with the arms home)
        full = world.render().seg
        n_full = {m: np.count_nonzero(full == CATALOGUE[m].class_id) for m in names}
        best, best_k = None, -1
        for _ in range(OCCLUDE_ARM_TRIES):
            q = random_arm_pose(rng)
            world.set_joint_positions(q)
            sg = world.render().seg
            k = sum(1 for m in names if n_full[m] >= 20 and
                    0.5 <= np.count_nonzero(sg == CATALOGUE[m].class_id) / n_full[m] < 0.9)
            if k > best_k:
                best, best_k = q, k
        world.set_joint_positions(best)
    elif arms:
        world.set_joint_positions(random_arm_pose(rng))
    if f is None:
        world.set_appearance(**random_appearance(app_rng, appearance, names))
        if not occlude:
            set_camera()    # after the appearance, as the training sets were drawn
        f = world.render()
    if arms and camera in RANDOM_CAMERAS and home is not None:
        # an arm right in front of a randomly placed camera hides the whole scene: render
        # again with the arms home when fewer than half of the objects are seen
        seen = sum(np.count_nonzero(f.seg == CATALOGUE[n].class_id) >= 20 for n in names)
        if 2 * seen < len(names):
            world.set_joint_positions(home)
            f = world.render()
    return f.rgb, np.asarray(f.seg), names, f.depth, world.camera.T_base_camera, world.object_poses()


def generate(out, n: int, seed: int, p_arms: float = 0.5, scale: int = 2, noise: bool = False,
             progress: bool = True, appearance: str = "catalogue", camera: str = "head",
             occlude: bool = False, region: str = "placement", cheap: bool = False,
             arm_tries: int = OCCLUDE_ARM_TRIES):
    """Render ``n`` samples into shards under ``out`` (resumable)."""
    from tradedctl.scene.camera import CameraModel
    from tradedctl.sim.world import World
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # render straight at the working resolution (the same camera, 1/scale)
    base_camera = CameraModel().scaled(scale)
    world = World(seed=seed, noise=noise, gui=False, camera=base_camera)
    home = world.joint_positions()
    n_shards = (n + SHARD - 1) // SHARD
    bar = tqdm(total=n, desc=f"render {out.name}", disable=not progress)
    for s in range(n_shards):
        path = out / f"shard_{s:05d}.npz"
        k = min(SHARD, n - s * SHARD)
        if path.is_file():
            bar.update(k)
            continue
        rgbs, segs, depths, cams, poses = [], [], [], [], []
        for j in range(k):
            i = s * SHARD + j
            rng = np.random.default_rng([seed, i])
            rgb, seg, _, depth, T_cam, obj = render_sample(world, rng, p_arms, seed * 1_000_003 + i, home,
                                                            appearance, camera, base_camera, occlude,
                                                            region, cheap, arm_tries)
            rgbs.append(rgb)
            segs.append(seg.astype(np.uint8))
            depths.append(np.where(np.isfinite(depth), np.round(depth * 1000.0), 0).astype(np.uint16))
            cams.append(np.asarray(T_cam, np.float32))
            P = np.full((len(OBJECT_NAMES), 4, 4), np.nan, np.float32)
            for name, T in obj.items():
                P[OBJECT_NAMES.index(name)] = T
            poses.append(P)
            bar.update(1)
        tmp = out / f"shard_{s:05d}.tmp.npz"
        np.savez_compressed(tmp, rgb=np.stack(rgbs), seg=np.stack(segs), depth=np.stack(depths),
                            T_base_camera=np.stack(cams), poses=np.stack(poses))
        tmp.replace(path)
    bar.close()
    (out / "meta.json").write_text(json.dumps(
        {"n": n, "seed": seed, "p_arms": p_arms, "scale": scale, "noise": noise,
         "appearance": appearance, "camera": camera, "occlude": occlude, "region": region,
         **({"cheap": cheap, "arm_tries": arm_tries} if occlude else {}), "heldout_hue": list(HELDOUT_HUE),
         "classes": list(OBJECT_NAMES)}, indent=2) + "\n")
    return out


def load_shards(root, keys=("rgb", "seg")):
    """All samples of a data set: by default (rgb (N,h,w,3) uint8, seg (N,h,w) uint8); with
    ``keys`` the arrays of those keys (``depth`` comes back as float32 metres, NaN = no return).
    KeyError when a shard lacks a key (older data sets have no depth)."""
    files = sorted(Path(root).glob("shard_[0-9]*.npz"))
    files = [f for f in files if ".tmp" not in f.name]
    if not files:
        raise FileNotFoundError(f"no shards in {root}")
    out = {k: [] for k in keys}
    for f in files:
        with np.load(f) as z:
            for k in keys:
                out[k].append(z[k])
    res = []
    for k in keys:
        a = np.concatenate(out[k])
        if k == "depth":
            a = depth_from_mm(a)
        res.append(a)
    return tuple(res)


def depth_from_mm(d) -> np.ndarray:
    d = np.asarray(d)
    return np.where(d > 0, d.astype(np.float32) / 1000.0, np.nan).astype(np.float32)


def paste_occluder(rgb, seg, depth, src_rgb, src_seg, src_depth, rng: np.random.Generator,
                   hide=(0.1, 0.5)):
    """Copy-paste occlusion (training-time augmentation, issue 17): one object of another render
    (``src_*``), of a class the image lacks, pasted in front of one of the image's objects so that
    it hides a ``hide`` share of it (drawn; the offset that comes nearest of 12 tries). The pasted
    pixels keep their colours and their depth relief, moved ``3-15 cm`` nearer the camera than the
    hidden object, so that the depth channels see a nearer object with its own shape; the
    segmentation takes the pasted class there. Returns new (rgb, seg, depth), or the inputs
    unchanged when no object or no pasteable one is found. Written here (not a library) because
    it must keep the render's one-instance-per-class segmentation and its depth consistent."""
    h, w = seg.shape
    have = [int(c) for c in np.unique(seg) if 0 < c < 8 and np.count_nonzero(seg == c) >= 100]
    cand = [int(c) for c in np.unique(src_seg) if 0 < c < 8 and c not in np.unique(seg)
            and np.count_nonzero(src_seg == c) >= 60]
    if not have or not cand:
        return rgb, seg, depth
    t, c = int(rng.choice(have)), int(rng.choice(cand))
    sm = src_seg == c
    sv, su = np.nonzero(sm)
    tm = seg == t
    tv, tu = np.nonzero(tm)
    r_t, r_p = np.sqrt(tm.sum() / np.pi), np.sqrt(sm.sum() / np.pi)
    goal = rng.uniform(*hide)
    best = None
    for _ in range(12):
        ang = rng.uniform(0, 2 * np.pi)
        dist = rng.uniform(0.2, 1.1) * (r_t + r_p)
        dv = int(round(tv.mean() + dist * np.sin(ang) - sv.mean()))
        du = int(round(tu.mean() + dist * np.cos(ang) - su.mean()))
        v2, u2 = sv + dv, su + du
        ok = (v2 >= 0) & (v2 < h) & (u2 >= 0) & (u2 < w)
        if ok.sum() < 40:
            continue
        share = np.count_nonzero(tm[v2[ok], u2[ok]]) / tm.sum()
        if best is None or abs(share - goal) < abs(best[0] - goal):
            best = (share, v2[ok], u2[ok], sv[ok], su[ok])
    if best is None or best[0] < 0.03 or best[0] > 0.9:
        return rgb, seg, depth
    _, v2, u2, v1, u1 = best
    rgb, seg = rgb.copy(), seg.copy()
    rgb[v2, u2] = src_rgb[v1, u1]
    seg[v2, u2] = c
    if depth is not None and src_depth is not None:
        depth = depth.copy()
        zt = np.nanmedian(depth[tm]) if np.isfinite(depth[tm]).any() else np.nan
        zs = src_depth[v1, u1]
        if np.isfinite(zt) and np.isfinite(zs).any():
            depth[v2, u2] = zs - np.nanmedian(zs) + max(zt - rng.uniform(0.03, 0.15), 0.3)
    return rgb, seg, depth


class DetectionDataset(torch.utils.data.Dataset):
    """Torch data set over arrays (rgb, seg[, depth metres]); augmented when ``augment``
    (``aug_params``: overrides of ``augment.DEFAULT``). With ``depth`` the images get the
    detector's three depth-feature channels; when augmenting, Kinect noise is added to the
    depth first in ``p_depth_noise`` of the samples, and in ``p_paste`` of them an object of
    another sample is pasted in front of one of the image's objects first (:func:`paste_occluder`)."""

    def __init__(self, rgb, seg, augment: bool = False, seed: int = 0, min_pixels: int = 6, depth=None,
                 aug_params: dict | None = None, p_depth_noise: float = 0.5, p_paste: float = 0.0):
        self.rgb, self.seg, self.depth = rgb, seg, depth
        self.augment = augment
        self.seed = seed
        self.min_pixels = min_pixels
        self.aug_params = dict(aug_params or {})
        self.p_depth_noise = p_depth_noise
        self.p_paste = p_paste
        self.epoch = 0

    def __len__(self):
        return len(self.rgb)

    def __getitem__(self, i):
        from tradedctl.perception.augment import augment as aug, masks_to_target
        from tradedctl.perception.detector import depth_features, targets_from_seg
        rng = np.random.default_rng([self.seed, self.epoch, i])
        rgb, seg = self.rgb[i], self.seg[i]
        d = self.depth[i] if self.depth is not None else None
        if self.augment and self.p_paste > 0 and rng.random() < self.p_paste:
            j = int(rng.integers(len(self.rgb)))
            rgb, seg, d = paste_occluder(rgb, seg, d, self.rgb[j], self.seg[j],
                                         self.depth[j] if self.depth is not None else None, rng)
        img = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float() / 255.0
        t = targets_from_seg(seg, min_pixels=1)
        if self.depth is not None:
            if self.augment and rng.random() < self.p_depth_noise:
                from tradedctl.scene.camera import CameraModel
                d = CameraModel.add_noise(CameraModel(), d, rng)
            img = torch.cat([img, torch.from_numpy(depth_features(d))])
        if self.augment:
            img, t = aug(img, t["masks"], t["labels"], rng, dict(self.aug_params, min_pixels=self.min_pixels))
        else:
            t = masks_to_target(t["masks"], t["labels"], self.min_pixels)
        return img, t


def collate(batch):
    return tuple(zip(*batch))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="datasets/train")
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--p-arms", type=float, default=0.5)
    ap.add_argument("--scale", type=int, default=2)
    ap.add_argument("--noise", action="store_true")
    ap.add_argument("--appearance", default="catalogue", choices=APPEARANCES)
    ap.add_argument("--camera", default="head", help="head, random, tilted, pitch30, pitch60 (see module doc)")
    ap.add_argument("--occlude", action="store_true", help="objects placed to hide each other")
    ap.add_argument("--region", default="placement", choices=list(REGIONS),
                    help="where the objects stand: the scenes' region or the whole reachable table front")
    ap.add_argument("--cheap", action="store_true",
                    help="with --occlude: the occluding arm pose chosen by casting rays (rays_arm_pose), "
                         "one render, and a coarser placement search (training sets; the test sets "
                         "render every arm candidate)")
    ap.add_argument("--arm-tries", type=int, default=None,
                    help=f"arm poses tried (default {OCCLUDE_ARM_TRIES} rendered, 24 with --cheap)")
    a = ap.parse_args(argv)
    tries = a.arm_tries or (24 if a.cheap else OCCLUDE_ARM_TRIES)
    generate(a.out, a.n, a.seed, a.p_arms, a.scale, a.noise, appearance=a.appearance, camera=a.camera,
             occlude=a.occlude, region=a.region, cheap=a.cheap, arm_tries=tries)


if __name__ == "__main__":
    main()
