"""The particle tracker (Wüthrich et al. 2013, as DBOT's Rao-Blackwellised
coordinate particle filter; reference dbot.md sections 2.1-2.3).

State per object: pose of the centred object frame in the camera frame and a
6-D velocity in the object frame (per step). Each frame, each object is one
*coordinate block*, visited in turn (DBOT samples one block per object part):

1. sample the block's process noise and propagate its particles
   (:class:`ObjectTransition`, damped velocity);
2. render the particles' depth over the object's region of interest
   (:mod:`render`, one ray-casting call for all particles), with the other
   objects' current estimates in front where they are nearer;
3. score each particle with the Kinect pixel model and its per-particle,
   per-pixel Rao-Blackwellised occlusion probabilities
   (:mod:`kinect_model`), update those in closed form;
4. multiply the weights by the likelihood and resample (systematic) when
   ``KL(weights || uniform) > max_kl_divergence``.

The estimate is the weighted mean (position; rotation by the weighted
quaternion mean). Unlike DBOT, the particles keep absolute poses instead of
deltas around a nominal pose (the same distribution, a different bookkeeping).

An extension, off by DBOT's defaults: ``initial_spread`` (linear m, angular
rad) scatters the initial particles around the initial pose instead of
starting them all on it, which helps when the initial pose is several cm off.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.perception.filter_base import MultiObjectFilter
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
                   int(p.get("max_pixels", d.max_pixels)))


def kl_from_uniform(w: np.ndarray) -> float:
    """KL(w || uniform) of normalised weights."""
    n = len(w)
    nz = w > 0
    return float(np.sum(w[nz] * np.log(n * w[nz])))


def chordal_mean(R: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted chordal L2 mean of rotations (N,3,3): the rotation nearest to
    sum(w R) (SVD projection); the same as the quaternion mean for a
    concentrated set, and a single 3x3 SVD."""
    M = np.tensordot(w, R, axes=1)
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def systematic_resample(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    n = len(w)
    c = np.cumsum(w)
    c[-1] = 1.0
    return np.searchsorted(c, (rng.random() + np.arange(n)) / n)


class _Block:
    """The particles of one object."""

    def __init__(self, n, T, params: ParticleFilterParams, size, rng):
        self.R = np.repeat(T[None, :3, :3], n, axis=0)
        self.t = np.repeat(T[None, :3, 3], n, axis=0)
        sl, sa = params.initial_spread
        if sl > 0 or sa > 0:
            self.t = self.t + rng.standard_normal((n, 3)) * sl
            self.R = self.R @ exp_so3(rng.standard_normal((n, 3)) * sa)
            self.t[0], self.R[0] = T[:3, 3], T[:3, :3]
        self.v = np.zeros((n, 6))
        self.logw = np.zeros(n)
        # (pixels, particles): a pixel's occlusion of every particle is one contiguous row
        self.occ = np.full((size, n), params.occlusion.initial_occlusion_prob, dtype=np.float32)
        self.occ_time = np.full(size, np.nan)       # when each pixel's occlusion was last updated
        self.mean = np.array(T, dtype=float)
        self.resampled = 0


class ParticleFilter(MultiObjectFilter):
    def __init__(self, grid: PixelGrid, params: ParticleFilterParams | None = None,
                 nthreads: int = 1, seed: int = 0):
        super().__init__(grid, nthreads, seed)
        self.params = params or ParticleFilterParams()
        self.blocks: list[_Block] = []

    def _reset(self):
        self.blocks = []

    def _init_block(self, i, T_cam_center, new):
        b = _Block(self.params.sample_count, T_cam_center, self.params, self.grid.size, self.rng)
        if new:
            self.blocks.append(b)
        else:
            self.blocks[i] = b

    def mean_center_pose(self, i):
        return self.blocks[i].mean

    def mean_velocity(self, i):
        b = self.blocks[i]
        w = np.exp(b.logw - b.logw.max())
        w /= w.sum()
        v = w @ b.v
        return v[:3], v[3:]

    def _update_block(self, i, depth, time):
        b, m, P = self.blocks[i], self.models[i], self.params
        # 1. propagate
        b.R, b.t, b.v = P.transition.sample(b.R, b.t, b.v, self.rng)
        # region of interest: the particles' spread around the mean
        spread = float(np.max(np.linalg.norm(b.t - b.mean[:3, 3], axis=1)))
        pix = self.grid.roi(b.mean[:3, 3], m.radius + spread + 0.01, P.max_pixels, m.radius)
        y = depth[pix]
        ok = np.isfinite(y)
        pix, y = pix[ok], y[ok]
        if len(pix):
            # 2. render, others in front
            d = self.renderer.render(m, b.R, b.t, pix)
            front = np.isfinite(d) & (d < self._others_depth(i, pix)[None, :])
            cols = np.flatnonzero(front.any(axis=0))
            if len(cols):
                pc = pix[cols]
                # occlusion process from each pixel's last update to now
                last = b.occ_time[pc]
                dt = np.where(np.isfinite(last), time - last, 0.0)
                occ = P.occlusion.propagate(b.occ[pc].T, np.maximum(dt, 0.0)[None, :])
                dd = np.where(front[:, cols], d[:, cols], np.float32(1.0))
                lr, post = P.pixel_model.log_ratio_and_posterior(y[cols], dd, occ)
                fr = front[:, cols]
                ll = np.where(fr, lr, 0.0).sum(axis=1)
                b.occ[pc] = np.where(fr, post, occ).T
                b.occ_time[pc] = time
                # 3. weights
                b.logw = b.logw + ll
        b.logw -= b.logw.max()
        w = np.exp(b.logw)
        w /= w.sum()
        # 4. resample when the weights are far from uniform
        if kl_from_uniform(w) > P.max_kl_divergence:
            idx = systematic_resample(w, self.rng)
            b.R, b.t, b.v = b.R[idx], b.t[idx], b.v[idx]
            # only pixels that were ever scored carry particle-specific occlusion
            touched = np.flatnonzero(np.isfinite(b.occ_time))
            b.occ[touched] = b.occ[touched][:, idx]
            b.logw = np.zeros(len(idx))
            w = np.full(len(idx), 1.0 / len(idx))
            b.resampled += 1
        mean = np.eye(4)
        mean[:3, 3] = w @ b.t
        mean[:3, :3] = chordal_mean(b.R, w)
        b.mean = mean
