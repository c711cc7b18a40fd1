"""The Gaussian tracker's pixel model (Issac et al. 2016, as DBOT's
``DepthPixelModel`` inside fl's body-tail robust sensor; reference dbot.md
section 2.4).

Body: ``N(y; rendered depth, fg_noise_std)`` where the object renders, the
background (DBOT: mean at infinity, ``bg_noise_std``) elsewhere. Tail: a
uniform on ``[uniform_tail_min, uniform_tail_max]`` with weight
``tail_weight``. The robust pseudo-measurement of Wüthrich et al. (ACC 2016)
replaces each pixel by features weighted with the posterior probability that
it came from the body; here that weight,

    b(y) = (1-w) N(y; y_hat, S) / ((1-w) N(y; y_hat, S) + w U(y)),

with ``(y_hat, S)`` the sigma-point moments of the predicted pixel, scales the
pixel's information in the (factorised) update — a pixel the tail explains
(an occluder, a spurious return) is ignored, one the body explains counts
fully. This is our first-order reading of the pseudo-measurement's moments,
written for speed (one closed-form weight per pixel), not fl's exact feature.

The background at infinity of DBOT is made finite for sigma-point moments:
a pixel where a hypothesis does not render takes ``bg_depth`` = the object's
far side plus ``bg_offset``, and observed depths beyond it are clipped to it,
so "the object is not here" predicts "something behind it". A return more
than ``occlusion_margin`` in front of every hypothesis is left to the tail
(an unknown occluder), so that the finite background does not pull the
object toward the occluder's edge.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BodyTailPixelModel"]


@dataclass
class BodyTailPixelModel:
    fg_noise_std: float = 0.001
    tail_weight: float = 0.1
    uniform_tail_min: float = -5000.0
    uniform_tail_max: float = 5000.0
    bg_offset: float = 0.1
    occlusion_margin: float = 0.03
    #: extension: the body's std is at least this x the depth noise the tracker measures on the
    #: frames (startup.relative_noise; needs filter_base.support_noise_factor > 0; 0: fg_noise_std only)
    measured_noise_factor: float = 0.0

    @classmethod
    def from_params(cls, p: dict) -> "BodyTailPixelModel":
        d = cls()
        return cls(float(p.get("fg_noise_std", d.fg_noise_std)), float(p.get("tail_weight", d.tail_weight)),
                   float(p.get("uniform_tail_min", d.uniform_tail_min)),
                   float(p.get("uniform_tail_max", d.uniform_tail_max)),
                   float(p.get("bg_offset", d.bg_offset)), float(p.get("occlusion_margin", d.occlusion_margin)),
                   float(p.get("measured_noise_factor", d.measured_noise_factor)))

    def body_weight(self, y, y_hat, S):
        """Posterior body probability of observed ``y`` given predicted mean and variance."""
        w = self.tail_weight
        tail = w / (self.uniform_tail_max - self.uniform_tail_min)
        r2 = (y - y_hat) ** 2 / S
        body = (1 - w) * np.exp(-0.5 * r2) / np.sqrt(2 * np.pi * S)
        return body / (body + tail)
