"""The Gaussian tracker (Issac et al. 2016, as DBOT's robust multi-sensor
Gaussian filter; reference dbot.md sections 2.1, 2.2, 2.4).

Per object, a Gaussian over the 12-D state ``x = [delta pose (6), velocity (6)]``
around a nominal pose (the previous mean), as DBOT: each frame

1. predict with DBOT's linear damped-velocity model ``x' = A x``,
   ``P' = A P A^T + B B^T`` (:class:`ObjectTransition`);
2. put unscented sigma points (``unscented_transform/alpha``, beta = 2,
   kappa = 0) on the pose part — velocity does not change the render, so the
   2*6+1 pose points carry all the information (the sigma points of a 12-D
   transform whose pose part equals the mean render the same image);
3. render them over the object's region of interest (:mod:`render`), other
   objects in front where nearer, and take each pixel's predicted mean,
   variance and cross-covariance with the pose;
4. update with the pixels factorised (independent given the state, so the
   cost is linear in the pixel count): each pixel is statistically linearised
   ``y_i ~ y_hat_i + H_i (delta - delta_hat)`` with residual variance
   ``S_i - H_i C_i + fg_noise_std^2``, weighted by its body probability
   (:mod:`body_tail_model`); the sum of the pixels' information ``J`` and
   score ``g`` gives the posterior in closed form,
   ``x+ = x' + P'_{:,p} (J M + I)^-1 g``,
   ``P+ = P' - P'_{:,p} (J M + I)^-1 J P'_{p,:}`` (M the pose block of P');
5. re-centre: nominal pose (+)= posterior delta; the delta's covariance is kept.

DBOT's initial covariance is zero; ``initial_sigma`` (linear m, angular rad),
an extension, lets the first frames move further when the initial pose is
several cm off. ``iterations`` > 1 repeats steps 2-4 on the same frame
(iterated filter), also an extension (DBOT: 1).

Annealing (an extension, off by DBOT's defaults), for initial poses 2-6 cm /
10-30 deg off: during the first ``anneal_frames`` frames of a (re)started
object the pixel noise is inflated by ``anneal_noise`` (falling linearly to
1) and each frame runs ``anneal_iterations`` measurement updates. A wide
pixel noise flattens the linearised likelihood, so that the first, coarse
steps follow the whole silhouette instead of the nearest edge; as it
shrinks the steps become precise (a coarse-to-fine Gauss-Newton). Chosen
over a separate registration step because the filter's statistical
linearisation already is one (an iterated, sigma-point Gauss-Newton on the
rendered depth) and needs no segmentation of the object's points.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.perception.body_tail_model import BodyTailPixelModel
from tradedctl.perception.filter_base import FilterError, MultiObjectFilter
from tradedctl.perception.object_transition import ObjectTransition, apply_delta
from tradedctl.perception.render import PixelGrid

__all__ = ["GaussianFilterParams", "GaussianFilter"]


@dataclass
class GaussianFilterParams:
    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0
    transition: ObjectTransition = field(default_factory=lambda: ObjectTransition(
        (0.002, 0.002, 0.002), (0.01, 0.01, 0.01), 0.8))
    pixel_model: BodyTailPixelModel = field(default_factory=BodyTailPixelModel)
    initial_sigma: tuple = (0.0, 0.0)
    iterations: int = 1
    max_pixels: int = 0                      # per-object pixel budget (0: all); DBOT: all
    anneal_frames: int = 0                   # 0: no annealing (DBOT)
    anneal_noise: float = 1.0                # pixel-noise multiplier at the first frame
    anneal_iterations: int = 1               # measurement updates per frame while annealing

    @classmethod
    def from_params(cls, p: dict) -> "GaussianFilterParams":
        """From the ``gaussian_filter`` yaml namespace (DBOT's names)."""
        d = cls()
        ut = p.get("unscented_transform", {}) or {}
        return cls(float(ut.get("alpha", d.alpha)), float(ut.get("beta", d.beta)), float(ut.get("kappa", d.kappa)),
                   ObjectTransition.from_params(p.get("object_transition", {}) or {}, d.transition),
                   BodyTailPixelModel.from_params(p.get("observation", {}) or {}),
                   tuple(float(x) for x in p.get("initial_sigma", d.initial_sigma)),
                   int(p.get("iterations", d.iterations)), int(p.get("max_pixels", d.max_pixels)),
                   int(p.get("anneal_frames", d.anneal_frames)), float(p.get("anneal_noise", d.anneal_noise)),
                   int(p.get("anneal_iterations", d.anneal_iterations)))

    def weights(self, n=6):
        lam = self.alpha ** 2 * (n + self.kappa) - n
        wm = np.full(2 * n + 1, 1.0 / (2 * (n + lam)))
        wc = wm.copy()
        wm[0] = lam / (n + lam)
        wc[0] = wm[0] + (1 - self.alpha ** 2 + self.beta)
        return wm, wc, np.sqrt(n + lam)


class _Belief:
    def __init__(self, T, params: GaussianFilterParams, restart: bool = True):
        self.R = np.array(T[:3, :3], dtype=float)
        self.t = np.array(T[:3, 3], dtype=float)
        self.x = np.zeros(12)
        self.age = 0 if restart else max(params.anneal_frames, 0)
        sl, sa = params.initial_sigma if restart else (0.0, 0.0)
        self.P = np.diag([sl ** 2] * 3 + [sa ** 2] * 3 + [0.0] * 6)

    @property
    def T(self):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.t
        return T


class GaussianFilter(MultiObjectFilter):
    def __init__(self, grid: PixelGrid, params: GaussianFilterParams | None = None,
                 nthreads: int = 1, seed: int = 0):
        super().__init__(grid, nthreads, seed)
        self.params = params or GaussianFilterParams()
        self.beliefs: list[_Belief] = []
        self.A, self.Q = self.params.transition.matrices()

    def _reset(self):
        self.beliefs = []

    def _init_block(self, i, T_cam_center, new, restart=True):
        b = _Belief(T_cam_center, self.params, restart)
        if new:
            self.beliefs.append(b)
        else:
            self.beliefs[i] = b

    def mean_center_pose(self, i):
        return self.beliefs[i].T

    def mean_velocity(self, i):
        v = self.beliefs[i].x[6:]
        return v[:3], v[3:]

    def _propose_block(self, i, depth, time, mean_depth):
        b, m, prm = self.beliefs[i], self.models[i], self.params
        # 1. predict (the delta's mean is zero after the last re-centring)
        x = self.A @ b.x
        P = self.A @ b.P @ self.A.T + self.Q
        iters, noise = max(1, prm.iterations), 1.0
        if b.age < prm.anneal_frames:
            iters = max(iters, prm.anneal_iterations)
            noise = prm.anneal_noise + (1.0 - prm.anneal_noise) * b.age / prm.anneal_frames
        for _ in range(iters):
            x, P = self._measure(i, b, m, x, P, depth, mean_depth, noise)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise FilterError(f"{self.names[i]}: non-finite Gaussian update")
        # 5. re-centre
        R2, t2 = apply_delta(b.R[None], b.t[None], x[None, :6])
        return {"R": R2[0], "t": t2[0], "x": np.concatenate([np.zeros(6), x[6:]]), "P": 0.5 * (P + P.T),
                "age": b.age + 1}

    def _proposed_mean(self, new):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = new["R"], new["t"]
        return T

    def _shift_block(self, i, T_cam_center):
        """The nominal pose moved to ``T_cam_center`` (the delta's covariance kept)."""
        b = self.beliefs[i]
        b.R = np.array(T_cam_center[:3, :3], dtype=float)
        b.t = np.array(T_cam_center[:3, 3], dtype=float)

    def _commit_block(self, i, new):
        b = self.beliefs[i]
        b.R, b.t, b.x, b.P, b.age = new["R"], new["t"], new["x"], new["P"], new["age"]

    def _measure(self, i, b, m, x, P, depth, mean_depth=None, noise=1.0):
        prm, pm = self.params, self.params.pixel_model
        M = P[:6, :6] + 1e-12 * np.eye(6)
        wm, wc, scale = prm.weights(6)
        L = np.linalg.cholesky(M)
        d0 = x[:6]
        deltas = np.vstack([d0, d0 + scale * L.T, d0 - scale * L.T])        # (13, 6)
        R, t = apply_delta(np.repeat(b.R[None], 13, 0), np.repeat(b.t[None], 13, 0), deltas)
        spread = 3.0 * float(np.sqrt(max(np.trace(M[:3, :3]), 0.0))) + float(np.linalg.norm(d0[:3]))
        pix = self.grid.roi(t[0], m.radius + spread + 0.01, prm.max_pixels, m.radius)
        y = depth[pix]
        ok = np.isfinite(y)
        pix, y = pix[ok], y[ok]
        if len(pix) == 0:
            return x, P
        h = self.renderer.render(m, R, t, pix).astype(np.float64)        # (13, P)
        others = self._others_depth(i, pix, mean_depth).astype(np.float64)
        h = np.minimum(h, others[None, :])
        bg = float(t[0][2]) + m.radius + pm.bg_offset
        surf = self._surface_at(i, depth, pix)
        if surf is not None:
            # a sigma point that misses the object sees the surface around it (and the
            # surface hides what is behind it): filter_base's docstring
            bg = np.where(np.isfinite(surf) & (surf > 0), np.minimum(surf.astype(np.float64), bg), bg)
            h = np.minimum(h, bg[None, :])
        h[~np.isfinite(h)] = np.broadcast_to(bg, h.shape)[~np.isfinite(h)]
        ye = np.minimum(y.astype(np.float64), bg)
        yh = wm @ h                                                      # (P,)
        dh = h - yh
        S = wc @ (dh * dh)
        # a return well in front of every hypothesis is an unknown occluder (the
        # arm, a hand): the body cannot explain it and the finite background must
        # not pull the object toward it; the tail takes it (the pixel is dropped)
        occluded = ye < h.min(axis=0) - pm.occlusion_margin
        keep = ((S > 1e-12) | (h[0] < bg - 1e-9)) & ~occluded
        if not np.any(keep):
            return x, P
        dh, S, yh, ye = dh[:, keep], S[keep], yh[keep], ye[keep]
        dd = deltas - d0
        C = (dd * wc[:, None]).T @ dh                                    # (6, P)
        H = np.linalg.solve(M, C)                                        # (6, P)
        r = pm.fg_noise_std
        sig = self._noise_of(i) if pm.measured_noise_factor > 0 else None
        if sig is not None:
            # a noisier sensor than fg_noise_std was chosen for: each pixel tells less
            r = max(r, pm.measured_noise_factor * sig)
        r2 = (r * noise) ** 2
        omega = np.maximum(S - np.sum(H * C, axis=0), 0.0) + r2
        bw = pm.body_weight(ye, yh, S + r2)
        wi = bw / omega
        J = (H * wi) @ H.T
        g = H @ (wi * (ye - yh))
        Pc = P[:, :6]
        G = np.linalg.solve(J @ M + np.eye(6), np.column_stack([g, J]))
        x = x + Pc @ G[:, 0]
        P = P - Pc @ G[:, 1:] @ Pc.T
        return x, P
