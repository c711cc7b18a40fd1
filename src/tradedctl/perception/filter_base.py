"""What the two multi-object trackers share: objects, their mutual occlusion,
and the estimate they report.

Both filters treat each object as one block of the state (DBOT's coordinate
sampling, one block per object part) and update the blocks in turn within a
frame. While block k is updated, the other objects are represented by the
depth of their current mean pose (blocks updated earlier in the frame already
at their new estimate), so each object's predicted depth at a pixel is
``min(own render, others' depth)``: an object in front of another takes the
pixels it covers away from it. Pixels seen by the other objects contribute
the same to every hypothesis of block k, so they are left out of its
likelihood (they cannot change its weights).

**A frame is all or nothing.** ``update`` first *proposes* every block's new
state from the frame (no block is written; the blocks updated earlier in the
frame are represented by their proposed mean), checks that everything came
out finite, and only then commits all blocks at once. Any numerical failure
(a ``LinAlgError``, a NaN weight) raises :class:`FilterError` with the filter
exactly as it was, random generator included.

**No information, no motion.** A block whose expected footprint (the pixels
its mean pose renders in front of the other objects) has less than
``min_observed_share`` finite depth, or whose seen footprint is more than
``max_occluded_share`` hidden by something well in front of it (an
occluder), is not updated at all that frame (it holds its pose; noise alone
never moves it, nor does an occluder's surface pull it off). Nor is a block
whose last :meth:`support` (the tracker scores every frame) was below
``min_support_to_move``: a pose the depth does not support is held where
it is (and flagged lost by the tracker), not carried off by the filter onto
some other surface; the start-up search, a re-lock or a replacement
restarts it. A block can also be *held* by
the tracker (:meth:`hold`): frozen at a given pose until :meth:`release`.

**Support.** :meth:`support` scores each object's mean pose against the
frame: the share of its expected footprint where the observed depth lies
within ``tol(z)`` of the rendered one and stands out of the surface around
the object (the rest is
seen behind it, in front of it, on the table, or not at all). Footprint
pixels where the model's own render lies on that surface (a bowl's inside
bottom seen from above) cannot tell the object from the table and are left
out of the share. ``tol(z) = support_tolerance + support_sigma_factor z^2``
(a floor, fitted to the Kinect's noise), raised to ``support_noise_factor``
x the depth noise measured on the frames (:func:`startup.relative_noise`,
relative to the depth, smoothed over the frames) where that is larger: a
noisier sensor than the floor was fitted to is measured, not assumed. The
start-up search and the re-lock use the same rule.

**Re-lock** (``startup.relock_every`` > 0): every that many frames
(staggered over the objects) a tracked, supported object's proposed mean
is refined by a few ICP steps on its standing points
(:func:`startup.relock`) and the block is shifted there
(:meth:`_shift_block`, the spread kept) when that beats it by the fine
score; part of the frame's proposal, so a failed frame changes nothing.

**The surface is the alternative.** DBOT's pixel model scores a
hypothesis by ``log p(y | object at depth d) / p(y | nothing there)``
summed over the pixels it covers. Near an object's base, the table lies
within a sigma of the object's lowest parts, so a hypothesis that spreads
its silhouette onto the table (tilted, slid) gains every such pixel: on
the static tuning scenes both filters sat 5-8 deg tilted on the 2x4 lego
brick with good confidence, a pose that scored 14 log-units *above* the
truth (the same on noise-free depth; session 6). With the surface around
the object (the plane :meth:`support` fits) as the alternative,
``log p(y | d) / p(y | surface)``, and the object counted only where it is
in front of that surface, the same pose scores 11 below the truth, and 209
below at twice the resolution. The Gaussian filter renders the surface
where a sigma point misses the object (instead of a constant depth behind
it). Without a fitted surface (too few pixels around the object) the old
alternative holds.

**Start-up (and re-lock) search** (``startup.enabled``; :mod:`startup`).
On the first frame after an object is (re)started (``track``, ``add``, a
release after being held), its pose is searched around the given one by a
local multi-hypothesis registration (a translation grid x yaw candidates,
each refined by point-to-plane ICP, scored by the rendered depth with the
other objects' footprints masked); the filter then (re)starts from the
winner, which is never worse by that score than the given pose. With
several objects starting together, ``startup.passes`` passes run over all
of them, so that each later pass masks the others at their searched poses.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import distance_transform_edt

from tradedctl.perception.render import DepthRenderer, MeshModel, PixelGrid
from tradedctl.perception.startup import (StartupParams, plane_depth, plane_fit, relative_noise, relock,
                                          startup_search, tolerance)

__all__ = ["ObjectEstimate", "MultiObjectFilter", "FilterError"]


class FilterError(RuntimeError):
    """A frame the filter could not digest; the filter is unchanged."""


@dataclass
class ObjectEstimate:
    """One object's estimate: ``T_cam_obj`` (mesh frame in the camera frame)
    and its velocity in the camera frame, per filter step (``linear`` m,
    ``angular`` rad); the tracker facade turns it into per second."""
    name: str
    T_cam_obj: np.ndarray
    linear: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular: np.ndarray = field(default_factory=lambda: np.zeros(3))


def surface_move(T_ref, R, t, radius: float):
    """How far any point of a model of ``radius`` (m) can move between the pose
    ``T_ref`` (4x4) and ``(R (..., 3, 3), t (..., 3))``: a bound, its centre's shift
    plus radius x the turn angle; shape ``R.shape[:-2]``."""
    c = (np.einsum("...ij,ij->...", R, T_ref[:3, :3]) - 1.0) * 0.5
    return np.linalg.norm(t - T_ref[:3, 3], axis=-1) + radius * np.arccos(np.clip(c, -1.0, 1.0))


class MultiObjectFilter:
    """Base of the particle and Gaussian filters (one block per object)."""

    #: a block is updated only when this share of its expected footprint has depth
    min_observed_share = 0.2
    #: ... and at most this share of the seen ones is well in front of the render (occluded)
    max_occluded_share = 0.5
    occluded_margin = 0.03
    #: a block whose last support (:meth:`support`) was below this is not moved
    min_support_to_move = 0.1
    #: support's denominator: the footprint pixels whose render stands out of the surface, at least this share
    min_informative_share = 0.25
    #: (downsampled pixels): _reach's allowance for the silhouette sampled at pixel centres
    reach_margin_px = 1.5
    #: (downsampled pixels): a mean pose that moves no surface point of the model more than this
    #: from the last rendered one reuses its image (_render_mean)
    render_reuse_px = 0.5
    #: the surface plane under an object (support) is refitted after this many frames, or when
    #: the object moved more than ``plane_reuse_move`` m since the last fit
    plane_reuse_frames = 5
    plane_reuse_move = 0.005
    support_tolerance = 0.003
    support_sigma_factor = 0.003
    #: tol(z) is at least this x the depth noise measured on the frames (startup.relative_noise; 0: the floor only)
    support_noise_factor = 0.0
    #: weight of a new frame's noise measure in the smoothed one (per frame)
    noise_smoothing = 0.3
    #: the noise is measured on every this many frames (the sensor's noise changes slowly; the
    #: measure cost ~2.6 ms of a 30 ms particle frame with 7 objects); the smoothing weight of a
    #: measure is raised so that the smoothing keeps its time constant in frames
    noise_every = 5
    #: the likelihood's alternative to "the object is at this pixel" is the surface around it
    #: (the plane :meth:`support` fits), not "nothing" (see the module docstring)
    surface_alternative = True

    def __init__(self, grid: PixelGrid, nthreads: int = 1, seed: int = 0):
        self.grid = grid
        self.held: list[bool] = []
        self.searching: list[bool] = []
        self.renderer = DepthRenderer(grid, nthreads)
        self.rng = np.random.default_rng(seed)
        #: the start-up search's parameters (``initial_search/*``; off unless enabled)
        self.startup = StartupParams()
        self.names: list[str] = []
        self.models: list[MeshModel] = []
        self._mean_depth: list[np.ndarray] = []      # per object (H*W,) depth at its mean
        #: frames the filter has taken; re-locks applied (startup.relock)
        self.frame_count = 0
        self.relocks = 0

    # -- objects -------------------------------------------------------------
    def _index(self, name: str) -> int | None:
        return self.names.index(name) if name in self.names else None

    def set_objects(self, names, models, T_cam_objs):
        """Replace every tracked object."""
        if not (len(names) == len(models) == len(T_cam_objs)):
            raise ValueError("names, models and poses differ in length")
        self.names, self.models, self._mean_depth, self.held, self.searching = [], [], [], [], []
        self._support = []
        self._render_cache, self._plane_cache = {}, {}
        self._reset()
        for n, m, T in zip(names, models, T_cam_objs):
            self.add_object(n, m, T)

    def add_object(self, name, model: MeshModel, T_cam_obj):
        """Add one object, or replace the one of that name."""
        T_cam_center = np.asarray(T_cam_obj, dtype=float) @ model.T_obj_center()
        i = self._index(name)
        if i is None:
            self.names.append(name)
            self.models.append(model)
            self._mean_depth.append(np.full(self.grid.size, np.inf, dtype=np.float32))
            self.held.append(False)
            self.searching.append(True)
            self._support.append(None)
            i = len(self.names) - 1
            self._init_block(i, T_cam_center, new=True)
        else:
            self.models[i] = model
            self.held[i] = False
            self.searching[i] = True
            self._support[i] = None
            self._init_block(i, T_cam_center, new=False)
        self._mean_depth[i] = self._render_mean(i, self.mean_center_pose(i))

    def hold(self, i, T_cam_obj):
        """Freeze object i at ``T_cam_obj`` (mesh frame): no update until :meth:`release`."""
        T_cam_center = np.asarray(T_cam_obj, dtype=float) @ self.models[i].T_obj_center()
        self._init_block(i, T_cam_center, new=False, restart=False)
        self.held[i] = True
        self._mean_depth[i] = self._render_mean(i, self.mean_center_pose(i))

    def release(self, i):
        """Resume updating object i from its held pose (restarted as a new object)."""
        self._init_block(i, self.mean_center_pose(i), new=False)
        self.held[i] = False
        self.searching[i] = True
        self._support[i] = None

    def remove_all(self):
        self.set_objects([], [], [])

    # -- occlusion between objects ------------------------------------------
    def _render_mean(self, i, T) -> np.ndarray:
        """Object i's depth (H*W,) at pose T. A pose that moves no point of
        the model by more than ``render_reuse_px`` downsampled pixels at its
        depth (bound: the centre's shift + radius x the turn) from the last
        one rendered for that model reuses its image (read-only): a static
        object's particle mean jitters by ~1.3 mm and ~1.4 deg from frame to
        frame (7 objects, head camera), below a downsampled pixel (7.6 mm at
        1 m), and re-rendering it every frame cost ~3 ms of a particle frame."""
        m = self.models[i]
        cache = self.__dict__.setdefault("_render_cache", {})
        key = (self.names[i], id(m))
        hit = cache.get(key)
        if hit is not None:
            T1, d1 = hit
            move = float(surface_move(T1, T[:3, :3], T[:3, 3], m.radius))
            z = max(float(min(T1[2, 3], T[2, 3])), 0.05)
            if move <= self.render_reuse_px * z / self.grid.f_ds:
                return d1
        d = np.full(self.grid.size, np.inf, dtype=np.float32)
        pix = self.grid.roi(T[:3, 3], m.radius)
        if len(pix):
            d[pix] = self.renderer.render(m, T[None, :3, :3], T[None, :3, 3], pix)[0]
        d.setflags(write=False)
        cache[key] = (np.array(T, dtype=float), d)
        return d

    def _reach(self, i, pixels, R, t, depth_i):
        """Bool (N, P): which of the ``pixels`` each hypothesis ``(R (N,3,3),
        t (N,3))`` of object i (centred frame) can cover, or None (any may):
        those within D_n pixels of its mean render ``depth_i``'s silhouette,
        D_n bounding how far any model point of hypothesis n lies from where
        it is in that render (its centre's shift + radius x its turn, at the
        nearest depth, plus ``reach_margin_px`` for the sampling at pixel
        centres). The other rays cannot hit and are not cast: a particle
        cloud a few mm and degrees wide covers far fewer pixels than the
        bounding sphere that the renderer's own cull keeps."""
        hit = self.__dict__.get("_render_cache", {}).get((self.names[i], id(self.models[i])))
        if hit is None or hit[1] is not depth_i or len(pixels) == 0:
            return None
        T1 = hit[0]
        r = self.models[i].radius
        move = surface_move(T1, R, t, r)
        z = min(float(T1[2, 3]), float(np.min(t[:, 2]))) - r
        if not np.all(np.isfinite(move)) or z < 0.1:
            return None
        D = move * (self.grid.f_ds / z) + self.reach_margin_px
        Dmax = float(D.max())
        if Dmax > 10.0:
            return None
        sil = np.flatnonzero(np.isfinite(depth_i))
        if len(sil) == 0:
            return None
        g = self.grid
        e = int(np.ceil(Dmax)) + 1
        sr, sc = sil // g.width, sil % g.width
        r0, c0 = max(int(sr.min()) - e, 0), max(int(sc.min()) - e, 0)
        r1, c1 = min(int(sr.max()) + e + 1, g.height), min(int(sc.max()) + e + 1, g.width)
        box = np.ones((r1 - r0, c1 - c0), dtype=bool)
        box[sr - r0, sc - c0] = False
        dist = distance_transform_edt(box)
        pr, pc = pixels // g.width - r0, pixels % g.width - c0
        inside = (pr >= 0) & (pr < r1 - r0) & (pc >= 0) & (pc < c1 - c0)
        dp = np.full(len(pixels), np.inf)
        dp[inside] = dist[pr[inside], pc[inside]]
        return dp[None, :] <= D[:, None]

    def _others_depth(self, i, pixels, mean_depth=None) -> np.ndarray:
        out = np.full(len(pixels), np.inf, dtype=np.float32)
        for j, d in enumerate(self._mean_depth if mean_depth is None else mean_depth):
            if j != i:
                np.minimum(out, d[pixels], out=out)
        return out

    def _informed(self, i, depth_flat, mean_depth) -> bool:
        """Whether this frame tells block i anything: at least
        ``min_observed_share`` of its expected footprint (at its mean, in
        front of the other objects) has depth, and at most
        ``max_occluded_share`` of those pixels see something well in front of
        the render (``occluded_margin``: a hand, an occluder held in front).
        A hidden object is not moved: otherwise the filter climbs onto the
        occluder (a flat surface that stands out of the table looks like
        support) instead of being flagged lost where it was."""
        d = mean_depth[i]
        pix = np.flatnonzero(np.isfinite(d))
        if len(pix) == 0:
            return False
        pix = pix[d[pix] < self._others_depth(i, pix, mean_depth)]
        if len(pix) == 0:
            return False
        y = depth_flat[pix]
        seen = np.isfinite(y)
        n_seen = int(np.count_nonzero(seen))
        if n_seen < self.min_observed_share * len(pix):
            return False
        front = np.count_nonzero(y[seen] < d[pix][seen] - self.occluded_margin)
        return front <= self.max_occluded_share * n_seen

    def support(self, depth_flat) -> list[tuple[float, int]]:
        """Per object (confidence 0..1, expected footprint pixels) of the mean
        poses against this frame (see the module docstring). An object with no
        expected footprint (out of view, hidden behind the others) has 0."""
        depth_flat = np.asarray(depth_flat, dtype=np.float32).reshape(-1)
        out = []
        for i in range(len(self.names)):
            d = self._mean_depth[i]
            pix = np.flatnonzero(np.isfinite(d))
            if len(pix):
                pix = pix[d[pix] < self._others_depth(i, pix)]
            if len(pix) == 0:
                out.append((0.0, 0))
                continue
            r = d[pix]
            y = depth_flat[pix]
            bg = self._background(i, pix, depth_flat)
            tol = tolerance(r, self.support_tolerance, self.support_sigma_factor, self._rel_noise(),
                            self.support_noise_factor).astype(np.float32)
            ok = np.isfinite(y) & (np.abs(y - r) <= tol)
            n = len(pix)
            if bg is not None:
                # the object must stand out of the surface around it: a pose sunk
                # into the table (or slid along it) matches the table's depth too.
                # Only where the model itself stands out of that surface can the
                # depth tell the object from the table: the pixels whose render
                # lies on the surface (the inside bottom of a bowl or cup seen from
                # above, the lowest millimetres of every object) are left out of
                # the share (but at least min_informative_share of the footprint
                # is its denominator, so that a pose that renders almost nothing
                # standing is not supported by a few pixels).
                informative = r < bg - tol
                ok &= informative & (y < bg - tol)
                n = max(int(np.count_nonzero(informative)), int(np.ceil(self.min_informative_share * len(pix))))
            out.append((float(np.count_nonzero(ok)) / max(n, 1), int(len(pix))))
        self._support = [c for c, _ in out]
        return out

    def _startup(self, depth_flat, mean_depth) -> dict:
        """{i: T_cam_center} of the start-up search of the blocks being (re)started."""
        idx = [i for i in range(len(self.names)) if self.searching[i] and not self.held[i]]
        if not idx or not self.startup.enabled:
            return {}
        start = {i: self.mean_center_pose(i) for i in idx}
        found = {}
        for _ in range(max(1, int(self.startup.passes))):
            for i in idx:
                others = np.full(self.grid.size, np.inf, dtype=np.float32)
                for j, d in enumerate(mean_depth):
                    if j != i:
                        np.minimum(others, d, out=others)
                T, score, s0, located = startup_search(self.grid, self.renderer, self.models[i], start[i], depth_flat,
                                              others, self.startup, self.support_tolerance,
                                              self.support_sigma_factor, extra=[found[i][0]] if i in found else (),
                                              noise_factor=self.support_noise_factor, rel_noise=self._rel_noise())
                if not np.all(np.isfinite(T)):
                    raise FilterError(f"{self.names[i]}: the start-up search gave a non-finite pose")
                # located: the pose (the winner, or the start kept) is well supported
                # by the depth (startup._located)
                found[i] = (T, located)
                mean_depth[i] = self._render_mean(i, T)
        return found

    def _plane(self, ring, depth_flat, pix, iters: int = 3, outlier: float = 2.0):
        """Depth at ``pix`` of a robust plane fitted to the observed ``ring``
        pixels (:func:`startup.plane_fit`); None when too few."""
        coef = plane_fit(self.grid, ring, depth_flat, iters, outlier)
        return None if coef is None else plane_depth(self.grid, coef, pix)

    def _background(self, i, pix, depth_flat, margin: int = 3):
        """The depth (at ``pix``) of the surface around object i's footprint:
        a plane fitted (in inverse depth, affine in the image for a plane) to
        the observed pixels of the footprint's box grown by ``margin`` that the
        object does not cover; None when too few are seen. The fit is reused
        for ``plane_reuse_frames`` frames while the object moves less than
        ``plane_reuse_move`` (the table does not move between frames; a moved
        camera moves every object's mean, which refits it)."""
        cache = self.__dict__.setdefault("_plane_cache", {})
        T = self.mean_center_pose(i)
        key = (self.names[i], id(self.models[i]))
        hit = self._plane_hit(i, T, self.plane_reuse_frames - 1)
        if hit is not None:
            coef, T1, age = hit
            cache[key] = (coef, T1, age + 1)
            return None if coef is None else plane_depth(self.grid, coef, pix)
        coef = self._background_fit(i, pix, depth_flat, margin)
        cache[key] = (coef, np.array(T, dtype=float), 1)
        return None if coef is None else plane_depth(self.grid, coef, pix)

    def _plane_hit(self, i, T, max_age: int):
        """Object i's cached surface plane ``(coef, pose fitted at, age)`` while it still
        holds for the mean pose ``T``: fitted at most ``max_age`` frames ago, the object
        moved at most ``plane_reuse_move`` since; else None."""
        hit = self.__dict__.get("_plane_cache", {}).get((self.names[i], id(self.models[i])))
        if hit is not None and hit[2] <= max_age and \
                np.linalg.norm(hit[1][:3, 3] - T[:3, 3]) <= self.plane_reuse_move:
            return hit
        return None

    def _surface_at(self, i, depth_flat, pixels):
        """The depth (float32) at ``pixels`` of the
        surface around object i (:meth:`_background`'s plane; ``inf`` where it
        lies behind the camera), or None when none is fitted. The plane cache
        is read, never written (a proposal changes nothing)."""
        if not self.surface_alternative:
            return None
        frame = self.__dict__.setdefault("_surface_frame", {})     # this frame's planes, per object
        if i in frame:
            coef = frame[i]
        else:
            hit = self._plane_hit(i, self.mean_center_pose(i), self.plane_reuse_frames)
            if hit is not None:
                coef = hit[0]
            else:
                foot = np.flatnonzero(np.isfinite(self._mean_depth[i]))
                coef = self._background_fit(i, foot, depth_flat, 3) if len(foot) else None
            frame[i] = coef
        if coef is None:
            return None
        return plane_depth(self.grid, coef, pixels).astype(np.float32)

    def _noise_of(self, i):
        """The depth noise (m) at object i's depth: the frames' smoothed
        relative noise (:func:`startup.relative_noise`) x its depth. None
        before any measure, or with ``support_noise_factor`` 0."""
        rel = self._rel_noise()
        return None if rel is None else rel * float(self.mean_center_pose(i)[2, 3])

    def _rel_noise(self):
        if self.support_noise_factor <= 0:
            return None
        return self.__dict__.get("_rel", None)

    def _measure_noise(self, depth_flat):
        """The smoothed relative noise after this frame (not stored: update commits it)."""
        if self.support_noise_factor <= 0:
            return None
        old = self.__dict__.get("_rel", None)
        every = max(1, int(self.noise_every))
        if old is not None and self.frame_count % every:
            return old
        s = relative_noise(depth_flat.reshape(self.grid.height, self.grid.width))
        if s is None:
            return old
        a = 1.0 - (1.0 - float(self.noise_smoothing)) ** (every if old is not None else 1)
        return s if old is None else (1.0 - a) * old + a * s

    def _background_fit(self, i, pix, depth_flat, margin):
        g = self.grid
        rows, cols = pix // g.width, pix % g.width
        r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, g.height)
        c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, g.width)
        rr, cc = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
        box = (rr * g.width + cc).reshape(-1)
        ring = box[~np.isfinite(self._mean_depth[i][box]) & np.isfinite(depth_flat[box])]
        # least squares, then once more without the outliers (neighbours)
        return plane_fit(self.grid, ring, depth_flat, iters=2, outlier=3.0)

    # -- the frame -----------------------------------------------------------
    def update(self, depth_flat: np.ndarray, time: float):
        """One filter step on a downsampled depth image (H*W,), NaN = no return."""
        depth_flat = np.asarray(depth_flat, dtype=np.float32).reshape(-1)
        if depth_flat.size != self.grid.size:
            raise ValueError(f"depth has {depth_flat.size} pixels, the filter's grid {self.grid.size}")
        if not np.all(np.isnan(depth_flat) | np.isfinite(depth_flat)):
            raise FilterError("depth has infinite values")
        rng_state = self.rng.bit_generator.state
        rel_before = self.__dict__.get("_rel", None)
        self._surface_frame = {}
        # the frame's noise measure is used by this frame's tests (restored if the frame fails)
        self._rel = self._measure_noise(depth_flat)
        mean_depth = list(self._mean_depth)
        pending = []
        try:
            with np.errstate(all="ignore"):
                found = self._startup(depth_flat, mean_depth)
                for i in range(len(self.names)):
                    new = None
                    if i in found:
                        pending.append(("search", found[i]))
                        continue
                    sup = self._support[i] if i < len(self._support) else None
                    if (not self.held[i] and (sup is None or sup >= self.min_support_to_move)
                            and self._informed(i, depth_flat, mean_depth)):
                        new = self._propose_block(i, depth_flat, float(time), mean_depth)
                    shift = None
                    if new is not None:
                        T = self._proposed_mean(new)
                        if not np.all(np.isfinite(T)):
                            raise FilterError(f"{self.names[i]}: the update gave a non-finite pose")
                        if self._relock_due(i, sup):
                            others = np.full(self.grid.size, np.inf, dtype=np.float32)
                            for j, d in enumerate(mean_depth):
                                if j != i:
                                    np.minimum(others, d, out=others)
                            pc = self.__dict__.get("_plane_cache", {}).get((self.names[i], id(self.models[i])))
                            T2, s2, s1 = relock(self.grid, self.renderer, self.models[i], T, depth_flat, others,
                                                self.startup, self.support_tolerance, self.support_sigma_factor,
                                                coef=None if pc is None else pc[0],
                                                noise_factor=self.support_noise_factor, rel_noise=self._rel_noise())
                            if s2 > s1 and np.all(np.isfinite(T2)):
                                shift, T = T2, T2
                        mean_depth[i] = self._render_mean(i, T)
                    pending.append(new if shift is None else ("shift", new, shift))
        except FilterError:
            self.rng.bit_generator.state = rng_state
            self._rel = rel_before
            raise
        except (np.linalg.LinAlgError, FloatingPointError, ValueError, ZeroDivisionError) as e:
            self.rng.bit_generator.state = rng_state
            self._rel = rel_before
            raise FilterError(f"{type(e).__name__}: {e}") from None
        for i, new in enumerate(pending):
            if isinstance(new, tuple) and new[0] == "search":
                T, located = new[1]
                if located:
                    self._init_located(i, T)
                else:
                    self._init_block(i, T, new=False)
                self.searching[i] = False
            elif new is not None:
                if isinstance(new, tuple):
                    self._commit_block(i, new[1])
                    self._shift_block(i, new[2])
                    self.relocks += 1
                else:
                    self._commit_block(i, new)
                self.searching[i] = False
        self._mean_depth = mean_depth
        self.frame_count += 1

    def _relock_due(self, i, sup) -> bool:
        """Whether block i is re-locked this frame (``initial_search/relock_every``,
        staggered over the objects; only a supported, tracked object)."""
        k = int(self.startup.relock_every)
        if not self.startup.enabled or k <= 0 or sup is None or sup < self.startup.relock_min_support:
            return False
        return (self.frame_count + 7 * i) % k == 0

    def estimates(self) -> list[ObjectEstimate]:
        out = []
        for i, n in enumerate(self.names):
            T = self.mean_center_pose(i) @ self.models[i].T_center_obj()
            lin, ang = self.mean_velocity(i)
            Rc = self.mean_center_pose(i)[:3, :3]
            w = Rc @ ang
            # velocity of the mesh origin, not of the centred frame
            v = Rc @ lin + np.cross(w, Rc @ (-self.models[i].offset))
            out.append(ObjectEstimate(n, T, v, w))
        return out

    # -- for subclasses ------------------------------------------------------
    def _reset(self):
        raise NotImplementedError

    def _init_block(self, i, T_cam_center, new: bool, restart: bool = True):
        """(Re)start block i at T_cam_center; ``restart=False``: a concentrated
        block at that pose (a held object), no initial spread."""
        raise NotImplementedError

    def _init_located(self, i, T_cam_center):
        """(Re)start block i at a pose the start-up search located (supported
        by the depth); by default as any restart."""
        self._init_block(i, T_cam_center, new=False)

    def _propose_block(self, i, depth_flat, time, mean_depth):
        """Block i's new state from this frame, without writing it (None: no change)."""
        raise NotImplementedError

    def _proposed_mean(self, new) -> np.ndarray:
        raise NotImplementedError

    def _shift_block(self, i, T_cam_center):
        """Move block i's mean to ``T_cam_center``, keeping its spread (a re-lock)."""
        raise NotImplementedError

    def _commit_block(self, i, new):
        raise NotImplementedError

    def mean_center_pose(self, i) -> np.ndarray:
        raise NotImplementedError

    def mean_velocity(self, i):
        """(linear (3,), angular (3,)) in the object's frame, per step."""
        raise NotImplementedError
