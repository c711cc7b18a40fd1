"""Time-optimal timing of a joint path with toppra (PyPI ``toppra`` 0.6.10).

Velocity limits are the URDF's (1.5 rad/s shoulder/elbow, 4.0 rad/s wrist),
the acceleration limit is Rethink's MoveIt value of 1.0 rad/s^2 for every
joint (``scene.baxter.ACCELERATION_LIMIT``); both can be scaled down. The
path goes through the waypoints as a cubic spline (toppra's
``SplineInterpolator``) and starts and ends at rest.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tradedctl.scene import baxter


@dataclass
class TimedTrajectory:
    times: np.ndarray          # (M,)
    positions: np.ndarray      # (M, 7)
    velocities: np.ndarray     # (M, 7)
    accelerations: np.ndarray  # (M, 7)
    duration: float

    def sample(self, dq_max: float = 0.01):
        """Positions along the trajectory with joint-space steps <= dq_max (L2)."""
        P = self.positions
        out = [P[0]]
        for a, b in zip(P[:-1], P[1:]):
            k = max(1, int(np.ceil(np.linalg.norm(b - a) / dq_max)))
            s = np.arange(1, k + 1)[:, None] / k
            out.append(a + s * (b - a))
        return np.vstack([out[0][None], *out[1:]])


def time_path(path, arm: str = "right", velocity_scale: float = 1.0, acceleration_scale: float = 1.0,
              dt: float = 0.02) -> TimedTrajectory:
    """toppra timing of waypoints ``path`` (N, 7); ValueError when infeasible."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    path = np.asarray(path, dtype=float)
    # drop repeated waypoints (the spline needs strictly increasing arc length)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-6])
    path = path[keep]
    if len(path) < 2:
        z = np.zeros((1, 7))
        return TimedTrajectory(np.zeros(1), path[:1].copy(), z, z, 0.0)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    s /= s[-1]
    _, _, vmax = baxter.joint_limits(arm)
    vlim = vmax * velocity_scale
    alim = np.full(7, baxter.ACCELERATION_LIMIT * acceleration_scale)
    ta.setup_logging("WARNING")
    geo = ta.SplineInterpolator(s, path)
    pc_vel = constraint.JointVelocityConstraint(np.column_stack([-vlim, vlim]))
    pc_acc = constraint.JointAccelerationConstraint(np.column_stack([-alim, alim]))
    grid = np.linspace(0, 1, max(60, 4 * len(path)))
    inst = algo.TOPPRA([pc_vel, pc_acc], geo, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0, 0)
    if traj is None:
        raise ValueError("toppra found no feasible timing")
    dur = float(traj.duration)
    t = np.linspace(0.0, dur, max(2, int(np.ceil(dur / dt)) + 1))
    return TimedTrajectory(t, traj(t), traj(t, 1), traj(t, 2), dur)
