"""The particle tracker (Wüthrich et al. 2013, as DBOT's Rao-Blackwellised
coordinate particle filter; reference dbot.md sections 2.1-2.3).

State per object: pose of the centred object frame in the camera frame and a
6-D velocity in the object frame (per step). Each frame, each object is one
*coordinate block*, visited in turn (DBOT samples one block per object part):

1. sample the block's process noise and propagate its particles
   (:class:`ObjectTransition`, damped velocity);
2. render the particles' depth over the object's region of interest
   (:mod:`render`, one ray-casting call for all particles), with the other
   objects' current estimates in front where they are nearer; only the rays
   a particle can hit are cast (``reach_cull``: within its pose change of the
   mean render's silhouette, :meth:`MultiObjectFilter._reach`; 30 % of the
   (particle, pixel) pairs of a 7-object frame, no hit lost over 60 checked
   frames);
3. score each particle with the Kinect pixel model and its per-particle,
   per-pixel Rao-Blackwellised occlusion probabilities
   (:mod:`kinect_model`), update those in closed form;
4. multiply the weights by the likelihood and resample (systematic) when
   ``KL(weights || uniform) > max_kl_divergence``.

The estimate is the weighted mean (position; rotation by the weighted
quaternion mean). Each pixel's log-likelihood is taken against the surface
around the object explaining it, not against "nothing there"
(:mod:`filter_base`, "The surface is the alternative").

**Adaptive count** (``settled_count`` > 0, an extension; DBOT keeps a fixed
count): an object whose support stayed at least ``settle_support`` and whose
mean moved less than ``settle_move`` a frame for ``settle_frames`` frames in
a row is resampled down to ``settled_count`` particles; the first frame
either test fails it is resampled back up to ``sample_count`` (duplicates
that the next frame's process noise spreads). A still, well-seen object's
posterior is narrow and needs few particles; one that moves, or whose
support drops, gets them all back before the next frame's search. Unlike DBOT, the particles keep absolute poses instead of
deltas around a nominal pose (the same distribution, a different bookkeeping).

Extensions, off by DBOT's defaults, for initial poses 2-6 cm / 10-30 deg
off (a hand-placed marker, a detector, a re-detection after a grasp):

* ``initial_spread`` (linear m, angular rad) scatters the initial particles
  around the initial pose instead of starting them all on it;
* ``initial_sample_count`` particles (more than ``sample_count``) during the
  first ``anneal_frames`` frames of a (re)started object, resampled down to
  ``sample_count`` after them;
* an *annealed* likelihood over those frames: the log-likelihood is scaled
  by ``beta`` rising linearly from ``anneal_start`` to 1 (a tempered
  posterior, as in annealed particle filtering, Deutscher et al. 2000), so
  that the first frames keep many coarse hypotheses alive instead of
  collapsing on the best of a sparse set, and the search narrows as beta
  grows.

Why this rather than a registration step: the particle filter already
scores whole hypotheses against the depth with occlusion; widening and
tempering its search costs a few slower frames at the start and needs no
segmentation of the object's points (which a registration step from 6 cm
off would need, with neighbours touching it).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.perception.filter_base import FilterError, MultiObjectFilter, surface_move
from tradedctl.perception.kinect_model import KinectPixelModel, OcclusionProcess
from tradedctl.perception.object_transition import ObjectTransition, exp_so3
from tradedctl.perception.render import PixelGrid

__all__ = ["ParticleFilterParams", "ParticleFilter"]


@dataclass
class ParticleFilterParams:
    sample_count: int = 100                  # per object
    max_kl_divergence: float = 2.0
    transition: ObjectTransition = field(default_factory=ObjectTransition)
    pixel_model: KinectPixelModel = field(default_factory=KinectPixelModel)
    occlusion: OcclusionProcess = field(default_factory=OcclusionProcess)
    initial_spread: tuple = (0.0, 0.0)       # (linear m, angular rad); DBOT: 0
    max_pixels: int = 0                      # per-object pixel budget (0: all); DBOT: all
    initial_sample_count: int = 0            # particles in the first anneal_frames (0: sample_count)
    anneal_frames: int = 0                   # 0: no annealing (DBOT)
    anneal_start: float = 1.0                # likelihood exponent at the first frame
    #: a start the start-up search located: this spread (linear m, angular rad), no
    #: annealing, sample_count particles (None: as any restart)
    located_spread: tuple | None = None
    #: a settled object (its last support at least settle_support and its mean moving less than
    #: settle_move m (centre shift + radius x turn) a frame, for settle_frames frames in a row)
    #: keeps settled_count particles; back to sample_count at once when either fails (0: off)
    settled_count: int = 0
    settle_support: float = 0.7
    settle_frames: int = 10
    settle_move: float = 0.003

    @classmethod
    def from_params(cls, p: dict) -> "ParticleFilterParams":
        """From the ``particle_filter`` yaml namespace (DBOT's names)."""
        obs = p.get("observation", {}) or {}
        cpu = p.get("cpu", {}) or {}
        d = cls()
        return cls(int(cpu.get("sample_count", p.get("sample_count", d.sample_count))),
                   float(p.get("max_kl_divergence", d.max_kl_divergence)),
                   ObjectTransition.from_params(p.get("object_transition", {}) or {}),
                   KinectPixelModel.from_params(obs.get("kinect", {}) or {}),
                   OcclusionProcess.from_params(obs.get("occlusion", {}) or {}),
                   tuple(float(x) for x in p.get("initial_spread", d.initial_spread)),
                   int(p.get("max_pixels", d.max_pixels)),
                   int(p.get("initial_sample_count", d.initial_sample_count)),
                   int(p.get("anneal_frames", d.anneal_frames)),
                   float(p.get("anneal_start", d.anneal_start)),
                   None if p.get("located_spread") is None else tuple(float(x) for x in p["located_spread"]),
                   int(p.get("settled_count", d.settled_count)), float(p.get("settle_support", d.settle_support)),
                   int(p.get("settle_frames", d.settle_frames)), float(p.get("settle_move", d.settle_move)))


def kl_from_uniform(w: np.ndarray) -> float:
    """KL(w || uniform) of normalised weights."""
    n = len(w)
    nz = w > 0
    return float(np.sum(w[nz] * np.log(n * w[nz])))


def chordal_mean(R: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted chordal L2 mean of rotations (N,3,3): the rotation nearest to
    sum(w R) (SVD projection); the same as the quaternion mean for a
    concentrated set, and a single 3x3 SVD."""
    M = (w @ R.reshape(len(R), 9)).reshape(3, 3)
    U, _, Vt = np.linalg.svd(M)
    Q = U @ Vt
    if np.linalg.det(Q) < 0:
        U[:, 2] = -U[:, 2]
        Q = U @ Vt
    return Q


def systematic_resample(w: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    n = len(w) if n is None else int(n)
    c = np.cumsum(w)
    c[-1] = 1.0
    return np.searchsorted(c, (rng.random() + np.arange(n)) / n)


class _Block:
    """The particles of one object."""

    def __init__(self, T, params: ParticleFilterParams, size, rng, restart: bool = True, spread=None):
        anneal = restart and params.anneal_frames > 0 and spread is None
        n = max(params.sample_count, params.initial_sample_count) if anneal else params.sample_count
        self.R = np.repeat(T[None, :3, :3], n, axis=0)
        self.t = np.repeat(T[None, :3, 3], n, axis=0)
        sl, sa = (params.initial_spread if spread is None else spread) if restart else (0.0, 0.0)
        #: frames since (re)start; annealing runs while age < anneal_frames
        self.age = 0 if anneal else max(params.anneal_frames, 0)
        if sl > 0 or sa > 0:
            self.t = self.t + rng.standard_normal((n, 3)) * sl
            self.R = self.R @ exp_so3(rng.standard_normal((n, 3)) * sa)
            self.t[0], self.R[0] = T[:3, 3], T[:3, :3]
        self.v = np.zeros((n, 6))
        self.logw = np.zeros(n)
        # (pixels, particles): a pixel's occlusion of every particle is one contiguous row; only
        # the rows of pixels already scored (occ_time finite) are ever read (the others are
        # initial_occlusion_prob), so the array is not filled (7.7 MB a block at 100 particles)
        self.occ = np.empty((size, n), dtype=np.float32)
        self.occ_time = np.full(size, np.nan)       # when each pixel's occlusion was last updated
        self.mean = np.array(T, dtype=float)
        self.resampled = 0
        #: frames in a row the block has been settled (ParticleFilterParams.settled_count)
        self.calm = 0


class ParticleFilter(MultiObjectFilter):
    #: cast only the rays the particle cloud can hit (MultiObjectFilter._reach); False: every ray in the ROI
    reach_cull = True

    def __init__(self, grid: PixelGrid, params: ParticleFilterParams | None = None,
                 nthreads: int = 1, seed: int = 0):
        super().__init__(grid, nthreads, seed)
        self.params = params or ParticleFilterParams()
        self.blocks: list[_Block] = []

    def _reset(self):
        self.blocks = []

    def _init_block(self, i, T_cam_center, new, restart=True):
        b = _Block(T_cam_center, self.params, self.grid.size, self.rng, restart)
        if new:
            self.blocks.append(b)
        else:
            self.blocks[i] = b

    def _init_located(self, i, T_cam_center):
        """A located start (the start-up search's supported winner) needs no
        wide search: ``located_spread``, no annealing, ``sample_count``
        particles. (The wide spread and the annealed frames re-scatter a
        good start by several degrees and cost 2-3x a normal frame.)"""
        if self.params.located_spread is None:
            return super()._init_located(i, T_cam_center)
        self.blocks[i] = _Block(T_cam_center, self.params, self.grid.size, self.rng, True,
                                spread=self.params.located_spread)

    def _shift_block(self, i, T_cam_center):
        """All particles moved rigidly with the mean onto ``T_cam_center``."""
        b = self.blocks[i]
        T = np.asarray(T_cam_center, dtype=float)
        dR = T[:3, :3] @ b.mean[:3, :3].T
        b.R = np.einsum("ij,njk->nik", dR, b.R)
        b.t = (b.t - b.mean[:3, 3]) @ dR.T + T[:3, 3]
        b.mean = T.copy()

    def mean_center_pose(self, i):
        return self.blocks[i].mean

    def mean_velocity(self, i):
        b = self.blocks[i]
        w = np.exp(b.logw - b.logw.max())
        w /= w.sum()
        v = w @ b.v
        return v[:3], v[3:]

    def _propose_block(self, i, depth, time, mean_depth):
        b, m, P = self.blocks[i], self.models[i], self.params
        new = {"occ_rows": None, "idx": None}
        # 1. propagate
        R, t, v = P.transition.sample(b.R, b.t, b.v, self.rng)
        logw = b.logw.copy()
        # region of interest: the particles' spread around the mean
        spread = float(np.max(np.linalg.norm(t - b.mean[:3, 3], axis=1)))
        pix = self.grid.roi(b.mean[:3, 3], m.radius + spread + 0.01, P.max_pixels, m.radius)
        y = depth[pix]
        ok = np.isfinite(y)
        pix, y = pix[ok], y[ok]
        beta = 1.0
        if b.age < P.anneal_frames:
            beta = P.anneal_start + (1.0 - P.anneal_start) * b.age / P.anneal_frames
        if len(pix):
            # 2. render (only the pixels the cloud can cover: _reach), others in front
            reach = self._reach(i, pix, R, t, mean_depth[i]) if self.reach_cull else None
            d = self.renderer.render(m, R, t, pix, mask=reach)
            surf = self._surface_at(i, depth, pix)
            front = np.isfinite(d) & (d < self._others_depth(i, pix, mean_depth)[None, :])
            if surf is not None:
                # the object counts where it is in front of the surface around it
                front &= d < surf[None, :]
            cols = np.flatnonzero(front.any(axis=0))
            if len(cols):
                pc = pix[cols]
                # occlusion process from each pixel's last update to now (a pixel never
                # scored has the initial probability)
                p0 = np.float32(P.occlusion.initial_occlusion_prob)
                last = b.occ_time[pc]
                prior = np.where(np.isfinite(last)[None, :], b.occ[pc].T, p0)
                dt = np.where(np.isfinite(last), time - last, 0.0)
                occ = P.occlusion.propagate(prior, np.maximum(dt, 0.0)[None, :])
                dd = np.where(front[:, cols], d[:, cols], np.float32(1.0))
                lr, post = P.pixel_model.log_ratio_and_posterior(y[cols], dd, occ)
                if surf is not None:
                    # against the surface explaining the pixel (filter_base's docstring), not nothing
                    sc = surf[cols]
                    has = np.isfinite(sc)
                    if np.any(has):
                        lb, _ = P.pixel_model.log_ratio_and_posterior(
                            y[cols], np.where(has, sc, np.float32(1.0))[None, :],
                            np.full((1, len(cols)), P.occlusion.initial_occlusion_prob, dtype=np.float32))
                        lr = lr - np.where(has, lb[0], np.float32(0.0))[None, :]
                fr = front[:, cols]
                ll = np.where(fr, lr, 0.0).sum(axis=1)
                if not np.all(np.isfinite(ll)):
                    raise FilterError(f"{self.names[i]}: non-finite likelihood")
                new["occ_rows"] = (pc, np.where(fr, post, occ).T)
                # 3. weights
                logw = logw + beta * ll
        logw -= logw.max()
        w = np.exp(logw)
        w /= w.sum()
        age = b.age + 1
        # 4. resample when the weights are far from uniform, and down to
        # sample_count when the annealing ends
        n_out = len(w)
        if b.age < P.anneal_frames and age >= P.anneal_frames:
            n_out = P.sample_count
        elif b.age >= P.anneal_frames and P.settled_count > 0:
            # adaptive count: settled_count particles while settled, sample_count otherwise
            n_out = P.settled_count if b.calm >= P.settle_frames else P.sample_count
        if kl_from_uniform(w) > P.max_kl_divergence or n_out != len(w):
            idx = systematic_resample(w, self.rng, n_out)
            R, t, v = R[idx], t[idx], v[idx]
            new["idx"] = idx
            logw = np.zeros(len(idx))
            w = np.full(len(idx), 1.0 / len(idx))
        mean = np.eye(4)
        mean[:3, 3] = w @ t
        mean[:3, :3] = chordal_mean(R, w)
        calm = 0
        if P.settled_count > 0:
            sup = self._support[i] if i < len(self._support) else None
            move = float(surface_move(b.mean, mean[:3, :3], mean[:3, 3], m.radius))
            if sup is not None and sup >= P.settle_support and move < P.settle_move:
                calm = b.calm + 1
        new.update(R=R, t=t, v=v, logw=logw, mean=mean, age=age, time=time, calm=calm)
        return new

    def _proposed_mean(self, new):
        return new["mean"]

    def _commit_block(self, i, new):
        b = self.blocks[i]
        if new["occ_rows"] is not None:
            pc, rows = new["occ_rows"]
            b.occ[pc] = rows
            b.occ_time[pc] = new["time"]
        idx = new["idx"]
        if idx is not None:
            # only pixels that were ever scored carry particle-specific occlusion
            touched = np.flatnonzero(np.isfinite(b.occ_time))
            if len(idx) == b.occ.shape[1]:
                b.occ[touched] = b.occ[touched][:, idx]
            else:
                occ = np.empty((b.occ.shape[0], len(idx)), dtype=np.float32)
                occ[touched] = b.occ[touched][:, idx]
                b.occ = occ
            b.resampled += 1
        b.R, b.t, b.v, b.logw, b.mean, b.age = new["R"], new["t"], new["v"], new["logw"], new["mean"], new["age"]
        b.calm = new.get("calm", 0)
