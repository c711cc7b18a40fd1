"""DBOT's object process model: a damped random walk on the velocity.

Per object the state is a pose (of the centred object frame in the camera
frame) and a 6-D velocity ``v = (linear, angular)`` in the object's own frame,
per filter step. With ``w ~ N(0, I6)`` and ``S = diag(sigma_lin, sigma_ang)``
(per frame, 33 ms)::

    v'    = vf * v + S w
    pose' = pose (+) v'          (delta applied in the object's frame)

which is DBOT's ``A = [[I, vf I], [0, vf I]]``, ``B = [S; S]`` (reference
dbot.md section 2.2). ``(+)`` moves the position by ``R dp`` and rotates by
``R exp(dw)``, as DBOT's ``PoseVector::apply_delta``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["ObjectTransition", "apply_delta", "exp_so3"]


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (N,3,3) of rotation vectors (N,3)."""
    return Rotation.from_rotvec(np.asarray(w, dtype=float).reshape(-1, 3)).as_matrix()


def apply_delta(R, t, delta):
    """Poses (R (N,3,3), t (N,3)) moved by local deltas (N,6): ``t + R dp``, ``R exp(dw)``."""
    delta = np.asarray(delta, dtype=float).reshape(-1, 6)
    t2 = t + np.einsum("nij,nj->ni", R, delta[:, :3])
    R2 = R @ exp_so3(delta[:, 3:])
    return R2, t2


@dataclass
class ObjectTransition:
    """DBOT's ``object_transition/*`` parameters (per frame)."""
    linear_sigma: tuple = (0.0025, 0.0025, 0.0025)
    angular_sigma: tuple = (0.02, 0.02, 0.02)
    velocity_factor: float = 0.8

    @property
    def sigma(self) -> np.ndarray:
        return np.concatenate([np.asarray(self.linear_sigma, float), np.asarray(self.angular_sigma, float)])

    @classmethod
    def from_params(cls, p: dict, defaults: "ObjectTransition | None" = None) -> "ObjectTransition":
        d = defaults or cls()
        g = lambda k, i, dv: float(p.get(f"{k}_{'xyz'[i]}", dv[i]))
        return cls(tuple(g("linear_sigma", i, d.linear_sigma) for i in range(3)),
                   tuple(g("angular_sigma", i, d.angular_sigma) for i in range(3)),
                   float(p.get("velocity_factor", d.velocity_factor)))

    def sample(self, R, t, v, rng: np.random.Generator):
        """Propagate N hypotheses one step with fresh noise: (R', t', v')."""
        v2 = self.velocity_factor * v + rng.standard_normal(v.shape) * self.sigma
        R2, t2 = apply_delta(R, t, v2)
        return R2, t2, v2

    def matrices(self):
        """(A, Q) of the 12-D linear model [delta(6), v(6)] for the Gaussian filter."""
        vf = self.velocity_factor
        A = np.eye(12)
        A[:6, 6:] = vf * np.eye(6)
        A[6:, 6:] = vf * np.eye(6)
        B = np.vstack([np.diag(self.sigma), np.diag(self.sigma)])
        return A, B @ B.T
