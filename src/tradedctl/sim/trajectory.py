"""Joint trajectories in the sim: validation and following, pure numpy (no
pybullet), so both are tested on their own (``test/test_sim_trajectory.py``).

* :func:`check_trajectory`: a trajectory's names, times and positions against
  the robot's joints, limits and velocity limits, and the current position;
  returns it ready to follow (a point at t = 0 at the current position
  prepended when the first point comes later). ValueError says what is wrong.
* :class:`TrajectoryFollower`: the set point (position, velocity) at a time
  since the start: linear interpolation between points, the last point held
  once the end is reached.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Sequence

import numpy as np


@dataclass(frozen=True)
class JointLimits:
    """Per joint: position limits (rad or m) and velocity limit (per s)."""
    lower: Dict[str, float]
    upper: Dict[str, float]
    velocity: Dict[str, float]


def check_joint_values(names: Sequence[str], limits: JointLimits, values=None, tol: float = 1e-6):
    """ValueError for unknown or repeated joints, NaN / inf, or positions (one row
    or a (N, J) array) beyond the limits."""
    unknown = [n for n in names if n not in limits.lower]
    if unknown:
        raise ValueError(f"unknown joints {unknown}")
    if len(set(names)) != len(names):
        raise ValueError(f"repeated joint names in {list(names)}")
    if values is None:
        return
    v = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(v)):
        raise ValueError("joint positions contain NaN or inf")
    lo = np.array([limits.lower[n] for n in names]) - tol
    hi = np.array([limits.upper[n] for n in names]) + tol
    bad = np.nonzero(np.any((v < lo) | (v > hi), axis=0) if v.ndim == 2 else ((v < lo) | (v > hi)))[0]
    if len(bad):
        raise ValueError("joint limits exceeded: " + ", ".join(
            f"{names[i]} in [{lo[i] + tol:.4f}, {hi[i] - tol:.4f}]" for i in bad))


def check_trajectory(joint_names, times, positions, q_now: Dict[str, float], limits: JointLimits,
                     speed_tolerance: float = 1.1, start_tolerance: float = 0.05):
    """(names, times (N,), positions (N, J)) ready to follow; ValueError says why not.

    The first point at t = 0 must be within ``start_tolerance`` rad of the
    current position; a first point later than 0 gets the current position
    prepended at t = 0. Every segment's speed must be within the velocity
    limits times ``speed_tolerance``."""
    names = list(joint_names)
    if not names:
        raise ValueError("trajectory has no joint names")
    t = np.asarray(times, dtype=float).reshape(-1)
    Q = np.asarray(positions, dtype=float)
    if len(t) == 0:
        raise ValueError("trajectory has no points")
    if Q.ndim != 2 or Q.shape != (len(t), len(names)):
        raise ValueError(f"positions have shape {Q.shape}, expected ({len(t)}, {len(names)})")
    if not np.all(np.isfinite(t)):
        raise ValueError("time_from_start contains NaN or inf")
    if t[0] < 0 or np.any(np.diff(t) <= 0):
        raise ValueError("time_from_start must be non-negative and strictly increasing")
    check_joint_values(names, limits, Q)
    q0 = np.array([q_now[n] for n in names])
    if t[0] == 0 and np.max(np.abs(Q[0] - q0)) > start_tolerance:
        j = int(np.argmax(np.abs(Q[0] - q0)))
        raise ValueError(f"first point at t=0 is {abs(Q[0, j] - q0[j]):.3f} rad away from the current "
                         f"{names[j]}; start at the current position or give it time")
    tt = np.r_[0.0, t] if t[0] > 0 else t
    QQ = np.vstack([q0, Q]) if t[0] > 0 else Q
    if len(tt) > 1:
        v = np.abs(np.diff(QQ, axis=0)) / np.diff(tt)[:, None]
        vmax = np.array([limits.velocity[n] for n in names]) * speed_tolerance
        bad = np.nonzero(np.any(v > vmax, axis=0))[0]
        if len(bad):
            raise ValueError("velocity limits exceeded: " + ", ".join(
                f"{names[i]} {v[:, i].max():.2f} > {vmax[i] / speed_tolerance:.2f} rad/s" for i in bad))
    return names, tt, QQ


class TrajectoryFollower:
    """A checked trajectory started at sim time ``t0``."""

    def __init__(self, names, times, positions, t0: float):
        self.names, self.t, self.Q, self.t0 = list(names), np.asarray(times, float), np.asarray(positions, float), t0

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def setpoint(self, now: float):
        """(positions (J,), velocities (J,), finished) at sim time ``now``."""
        t, T, Q = now - self.t0, self.t, self.Q
        if t >= T[-1]:
            return Q[-1], np.zeros(len(self.names)), True
        k = int(np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(T) - 2))
        a = (t - T[k]) / (T[k + 1] - T[k])
        return Q[k] + a * (Q[k + 1] - Q[k]), (Q[k + 1] - Q[k]) / (T[k + 1] - T[k]), False
