"""The particle tracker's observation model (Wüthrich et al. 2013, as DBOT's
``KinectPixelModel`` + ``OcclusionModel``; reference dbot.md section 2.3).

Per pixel, observed depth ``y`` and rendered depth ``d``, with
``sigma(y) = model_sigma + sigma_factor y^2`` and ``lambda = ln 2 / half_life``:

* visible:  ``tw / max_depth + (1 - tw) N(y; d, sigma)``
* occluded: ``tw / max_depth + (1 - tw) p_exp(y | occluder in [0, d])`` — an
  exponential occluder depth prior truncated to [0, d], convolved with the
  Gaussian (closed form with erf);
* absent (d = inf): the tail plus the untruncated exponential term.

The per-pixel occlusion is Rao-Blackwellised: each hypothesis carries an
occlusion probability ``o`` per pixel, the likelihood is
``p_vis (1 - o) + p_occ o``, scored as a ratio against "object absent" (so
pixels the object does not cover add nothing), and ``o`` is updated in closed
form to its posterior. Between frames ``o`` follows a two-state continuous-time
Markov process whose one-step (1/30 s) transition is ``p_occluded_visible``,
``p_occluded_occluded``; for other time steps the same process is evaluated
at ``dt`` exactly (``o(dt) = pi + (o - pi) c^(dt / step)``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import erf

__all__ = ["KinectPixelModel", "OcclusionProcess"]

_SQRT2 = np.float32(np.sqrt(2.0))
_SQRT2PI = np.float32(np.sqrt(2.0 * np.pi))


@dataclass
class KinectPixelModel:
    tail_weight: float = 0.01
    model_sigma: float = 0.003
    sigma_factor: float = 0.0014247
    half_life_depth: float = 1.0
    max_depth: float = 6.0

    @classmethod
    def from_params(cls, p: dict) -> "KinectPixelModel":
        d = cls()
        return cls(float(p.get("tail_weight", d.tail_weight)), float(p.get("model_sigma", d.model_sigma)),
                   float(p.get("sigma_factor", d.sigma_factor)))

    def log_ratio_and_posterior(self, y: np.ndarray, d: np.ndarray, occ: np.ndarray):
        """Per-pixel ``log[p(y|d, o) / p(y|absent)]`` and the posterior occlusion.

        ``y`` (P,) observed (finite), ``d`` (N, P) rendered (finite), ``occ``
        (N, P) prior occlusion probabilities. float32 throughout."""
        y = y.astype(np.float32, copy=False)[None, :]
        tw = np.float32(self.tail_weight)
        tail = tw / np.float32(self.max_depth)
        lam = np.float32(np.log(2.0) / self.half_life_depth)
        s = np.float32(self.model_sigma) + np.float32(self.sigma_factor) * y * y       # (1, P)
        ls2 = lam * s * s
        r = (d - y) / s
        p_vis = tail + (1 - tw) * np.exp(-0.5 * r * r) / (_SQRT2PI * s)
        # exponential occluder in [0, d]
        num = lam * np.exp(0.5 * lam * (2 * d - 2 * y + ls2)) * (1 + erf((d - y + ls2) / (_SQRT2 * s)))
        p_occ = tail + (1 - tw) * num / (2 * np.expm1(lam * d))
        p_inf = tail + (1 - tw) * lam * np.exp(0.5 * lam * (ls2 - 2 * y))                 # (1, P)
        a = p_vis * (1 - occ)
        b = p_occ * occ
        tot = a + b
        return np.log(tot / p_inf), b / tot


@dataclass
class OcclusionProcess:
    initial_occlusion_prob: float = 0.1
    p_occluded_visible: float = 0.1
    p_occluded_occluded: float = 0.7
    step: float = 1.0 / 30.0

    @classmethod
    def from_params(cls, p: dict) -> "OcclusionProcess":
        d = cls()
        return cls(float(p.get("initial_occlusion_prob", d.initial_occlusion_prob)),
                   float(p.get("p_occluded_visible", d.p_occluded_visible)),
                   float(p.get("p_occluded_occluded", d.p_occluded_occluded)))

    def propagate(self, occ: np.ndarray, dt) -> np.ndarray:
        """Occlusion probabilities after ``dt`` seconds (dt scalar or broadcastable)."""
        a, b = self.p_occluded_visible, self.p_occluded_occluded
        c = b - a
        pi = a / (1.0 - c)
        k = np.power(np.float32(max(c, 1e-9)), np.asarray(dt, dtype=np.float32) / np.float32(self.step))
        return (pi + (occ - pi) * k).astype(np.float32)
