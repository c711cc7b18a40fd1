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
``min_observed_share`` finite depth is not updated at all that frame (it
holds its pose; noise alone never moves it). A block can also be *held* by
the tracker (:meth:`hold`): frozen at a given pose until :meth:`release`.

**Support.** :meth:`support` scores each object's mean pose against the
frame: the share of its expected footprint where the observed depth lies
within ``tol(z) = support_tolerance + support_sigma_factor z^2`` of the
rendered one (the rest is seen behind it, in front of it, or not at all).

**Initial search** (``search_rounds`` > 0; a registration step before the
filter). On the first frame after an object is (re)started, its pose is
searched around the given one by a cross-entropy search over 6-D deltas
(``search_samples`` hypotheses a round, the elite's mean and spread seed
the next round), all rendered in one call per round. The score is robust
and discriminative: +1 per footprint pixel whose depth matches the render
*and* stands out of the surface around the object (a robust plane fitted to
the region, as in :meth:`support`), -2 per pixel seen behind the render
(free space the hypothesis would fill). Pixels the other objects cover are
left out. The filter then starts from the best hypothesis (never worse
than the given pose, which is one of the candidates). Why: from 4-6 cm and
20-30 deg off, a small object (a 4 cm cube) does not overlap its own image
at all, so neither filter's local update (particles diffusing 2.5 mm a
frame; a linearisation around the mean) can find it; a short global search
over the whole start-error region can, in ~10 ms per object, once.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.perception.render import DepthRenderer, MeshModel, PixelGrid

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


class MultiObjectFilter:
    """Base of the particle and Gaussian filters (one block per object)."""

    #: a block is updated only when this share of its expected footprint has depth
    min_observed_share = 0.2
    support_tolerance = 0.003
    support_sigma_factor = 0.003
    search_rounds = 0
    search_samples = 150
    search_linear = 0.03
    search_angular = 0.25
    search_pixels = 400

    def __init__(self, grid: PixelGrid, nthreads: int = 1, seed: int = 0):
        self.grid = grid
        self.held: list[bool] = []
        self.searching: list[bool] = []
        self.renderer = DepthRenderer(grid, nthreads)
        self.rng = np.random.default_rng(seed)
        self.names: list[str] = []
        self.models: list[MeshModel] = []
        self._mean_depth: list[np.ndarray] = []      # per object (H*W,) depth at its mean

    # -- objects -------------------------------------------------------------
    def _index(self, name: str) -> int | None:
        return self.names.index(name) if name in self.names else None

    def set_objects(self, names, models, T_cam_objs):
        """Replace every tracked object."""
        if not (len(names) == len(models) == len(T_cam_objs)):
            raise ValueError("names, models and poses differ in length")
        self.names, self.models, self._mean_depth, self.held, self.searching = [], [], [], [], []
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
            i = len(self.names) - 1
            self._init_block(i, T_cam_center, new=True)
        else:
            self.models[i] = model
            self.held[i] = False
            self.searching[i] = True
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

    def remove_all(self):
        self.set_objects([], [], [])

    # -- occlusion between objects ------------------------------------------
    def _render_mean(self, i, T) -> np.ndarray:
        m = self.models[i]
        d = np.full(self.grid.size, np.inf, dtype=np.float32)
        pix = self.grid.roi(T[:3, 3], m.radius)
        if len(pix):
            d[pix] = self.renderer.render(m, T[None, :3, :3], T[None, :3, 3], pix)[0]
        return d

    def _others_depth(self, i, pixels, mean_depth=None) -> np.ndarray:
        out = np.full(len(pixels), np.inf, dtype=np.float32)
        for j, d in enumerate(self._mean_depth if mean_depth is None else mean_depth):
            if j != i:
                np.minimum(out, d[pixels], out=out)
        return out

    def _observed_share(self, i, depth_flat, mean_depth) -> float:
        """Share of object i's expected footprint (at its mean) with finite depth."""
        d = mean_depth[i]
        pix = np.flatnonzero(np.isfinite(d))
        if len(pix) == 0:
            return 0.0
        vis = d[pix] < self._others_depth(i, pix, mean_depth)
        pix = pix[vis]
        if len(pix) == 0:
            return 0.0
        return float(np.count_nonzero(np.isfinite(depth_flat[pix]))) / len(pix)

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
            tol = self.support_tolerance + self.support_sigma_factor * r * r
            ok = np.isfinite(y) & (np.abs(y - r) <= tol)
            bg = self._background(i, pix, depth_flat)
            if bg is not None:
                # the object must stand out of the surface around it: a pose sunk
                # into the table (or slid along it) matches the table's depth too
                ok &= y < bg - tol
            out.append((float(np.count_nonzero(ok)) / len(pix), int(len(pix))))
        return out

    def _search(self, i, depth_flat, mean_depth) -> np.ndarray:
        """The best T_cam_center of a cross-entropy search around block i's mean."""
        from tradedctl.perception.object_transition import apply_delta
        m = self.models[i]
        T0 = self.mean_center_pose(i)
        reach = m.radius + np.sqrt(3) * 2 * self.search_linear + 0.01
        pix = self.grid.roi(T0[:3, 3], reach, self.search_pixels, reach)
        pix = pix[np.isfinite(depth_flat[pix])]
        if len(pix) < 10:
            return T0
        y = depth_flat[pix]
        bg = self._plane(pix, depth_flat, pix)
        others = self._others_depth(i, pix, mean_depth)
        tol = self.support_tolerance + self.support_sigma_factor * y * y
        stand = (y < bg - tol) if bg is not None else np.ones(len(pix), bool)
        mu = np.zeros(6)
        sd = np.array([self.search_linear] * 3 + [self.search_angular] * 3)
        best_s, best_T = -np.inf, T0
        n = int(self.search_samples)
        for r in range(int(self.search_rounds)):
            D = mu + self.rng.standard_normal((n, 6)) * sd
            D[0] = mu if r else 0.0
            R, t = apply_delta(np.repeat(T0[None, :3, :3], n, 0), np.repeat(T0[None, :3, 3], n, 0), D)
            d = self.renderer.render(m, R, t, pix)
            front = np.isfinite(d) & (d < others[None, :])
            match = front & (np.abs(y[None] - d) <= tol[None]) & stand[None]
            behind = front & (y[None] > d + tol[None])
            score = match.sum(axis=1) - 2.0 * behind.sum(axis=1)
            k = int(np.argmax(score))
            if score[k] > best_s:
                best_s = float(score[k])
                best_T = np.eye(4)
                best_T[:3, :3], best_T[:3, 3] = R[k], t[k]
            elite = np.argsort(-score)[:max(5, n // 10)]
            mu = D[elite].mean(axis=0)
            sd = np.maximum(D[elite].std(axis=0), [0.002] * 3 + [0.02] * 3)
        return best_T

    def _plane(self, ring, depth_flat, pix, iters: int = 3, outlier: float = 2.0):
        """Depth at ``pix`` of a robust plane fitted (inverse depth, affine in
        the image) to the observed ``ring`` pixels: ``iters`` least-squares fits,
        each dropping residuals over ``outlier`` x their median; None when too few."""
        g = self.grid
        if len(ring) < 12:
            return None
        A = np.column_stack([g.dirs[ring, 0], g.dirs[ring, 1], np.ones(len(ring))]).astype(np.float64)
        w = 1.0 / depth_flat[ring].astype(np.float64)
        keep = np.ones(len(ring), bool)
        for _ in range(iters):
            coef = np.linalg.lstsq(A[keep], w[keep], rcond=None)[0]
            res = np.abs(A @ coef - w)
            keep = res <= max(outlier * np.median(res[keep]), 1e-4)
            if keep.sum() < 8:
                return None
        wb = np.column_stack([g.dirs[pix, 0], g.dirs[pix, 1], np.ones(len(pix))]) @ coef
        return np.where(wb > 1e-3, 1.0 / np.maximum(wb, 1e-3), np.inf)

    def _background(self, i, pix, depth_flat, margin: int = 3):
        """The depth (at ``pix``) of the surface around object i's footprint:
        a plane fitted (in inverse depth, affine in the image for a plane) to
        the observed pixels of the footprint's box grown by ``margin`` that the
        object does not cover; None when too few are seen."""
        g = self.grid
        rows, cols = pix // g.width, pix % g.width
        r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, g.height)
        c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, g.width)
        rr, cc = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
        box = (rr * g.width + cc).reshape(-1)
        ring = box[~np.isfinite(self._mean_depth[i][box]) & np.isfinite(depth_flat[box])]
        # least squares, then once more without the outliers (neighbours)
        return self._plane(ring, depth_flat, pix, iters=2, outlier=3.0)

    # -- the frame -----------------------------------------------------------
    def update(self, depth_flat: np.ndarray, time: float):
        """One filter step on a downsampled depth image (H*W,), NaN = no return."""
        depth_flat = np.asarray(depth_flat, dtype=np.float32).reshape(-1)
        if depth_flat.size != self.grid.size:
            raise ValueError(f"depth has {depth_flat.size} pixels, the filter's grid {self.grid.size}")
        if not np.all(np.isnan(depth_flat) | np.isfinite(depth_flat)):
            raise FilterError("depth has infinite values")
        rng_state = self.rng.bit_generator.state
        mean_depth = list(self._mean_depth)
        pending = []
        try:
            with np.errstate(all="ignore"):
                for i in range(len(self.names)):
                    new = None
                    if self.searching[i] and not self.held[i] and self.search_rounds > 0:
                        T = self._search(i, depth_flat, mean_depth)
                        pending.append(("search", T))
                        mean_depth[i] = self._render_mean(i, T)
                        continue
                    if not self.held[i] and self._observed_share(i, depth_flat, mean_depth) >= self.min_observed_share:
                        new = self._propose_block(i, depth_flat, float(time), mean_depth)
                    if new is not None:
                        T = self._proposed_mean(new)
                        if not np.all(np.isfinite(T)):
                            raise FilterError(f"{self.names[i]}: the update gave a non-finite pose")
                        mean_depth[i] = self._render_mean(i, T)
                    pending.append(new)
        except FilterError:
            self.rng.bit_generator.state = rng_state
            raise
        except (np.linalg.LinAlgError, FloatingPointError, ValueError, ZeroDivisionError) as e:
            self.rng.bit_generator.state = rng_state
            raise FilterError(f"{type(e).__name__}: {e}") from None
        for i, new in enumerate(pending):
            if isinstance(new, tuple):
                self._init_block(i, new[1], new=False)
                self.searching[i] = False
            elif new is not None:
                self._commit_block(i, new)
                self.searching[i] = False
        self._mean_depth = mean_depth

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

    def _propose_block(self, i, depth_flat, time, mean_depth):
        """Block i's new state from this frame, without writing it (None: no change)."""
        raise NotImplementedError

    def _proposed_mean(self, new) -> np.ndarray:
        raise NotImplementedError

    def _commit_block(self, i, new):
        raise NotImplementedError

    def mean_center_pose(self, i) -> np.ndarray:
        raise NotImplementedError

    def mean_velocity(self, i):
        """(linear (3,), angular (3,)) in the object's frame, per step."""
        raise NotImplementedError
