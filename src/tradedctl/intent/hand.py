"""Hand frames in the Leap Motion driver's frame, and the Leap -> workspace mapping.

A :class:`HandFrame` carries the fields of ``tradedctl/Hand`` (the subset of
the ros-drivers ``leap_motion/Hand`` the intent model can use) in the
driver's frame and units: metres, origin at the top centre of the device,
x along its long edge (to the user's right), **y up**, **z toward the user**.
Angles follow the Leap SDK: ``pitch`` = atan2(d_y, -d_z), ``yaw`` =
atan2(d_x, -d_z) of the hand direction d (palm -> fingers) and ``roll`` =
atan2(n_x, -n_y) of the palm normal n; :func:`rpy_from_vectors` is that one
definition.

:class:`LeapMapping` maps Leap points into Baxter's ``base`` frame. The user
looks at the scene from the robot's point of view (the display shows the
head camera), so "forward, away from me" (-z_leap) is the robot's forward
(+x_base), the user's right (+x_leap) is the robot's right (-y_base) and up
is up::

    p_base = base_origin + scale * R_base_leap @ (p_leap - leap_origin)
    R_base_leap = [[0, 0, -1], [-1, 0, 0], [0, 1, 0]]

``leap_origin`` (where a resting hand hovers above the sensor) lands on
``base_origin`` (a point above the table in front of the robot) and a hand
displacement is magnified by ``scale``; all three are parameters
(``config/intent.yaml``: ``mapping/scale``, ``mapping/leap_origin``,
``mapping/base_origin``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Rotation of the Leap frame in the base frame (columns: Leap x, y, z in base).
R_BASE_LEAP = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: Leap Motion frame rate used by the simulated users (the paper's 180 Hz).
FRAME_RATE = 180.0


@dataclass
class HandFrame:
    """One Leap hand frame (driver frame: metres, y up, z toward the user)."""
    t: float
    is_present: bool = True
    palm_center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, -1.0, 0.0]))
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    grab_strength: float = 0.0
    pinch_strength: float = 0.0
    palm_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    confidence: float = 1.0

    def is_valid(self) -> bool:
        """Present and every numeric field finite."""
        if not self.is_present:
            return False
        vals = np.concatenate([np.ravel(self.palm_center), np.ravel(self.direction),
                               np.ravel(self.normal),
                               [self.roll, self.pitch, self.yaw, self.grab_strength, self.t]])
        return bool(np.all(np.isfinite(vals))) and np.ravel(self.palm_center).size == 3 \
            and np.ravel(self.direction).size == 3 and np.ravel(self.normal).size == 3


def rpy_from_vectors(direction, normal):
    """Leap SDK (roll, pitch, yaw) of hand direction(s) and palm normal(s) (..., 3)."""
    d = np.asarray(direction, dtype=float)
    n = np.asarray(normal, dtype=float)
    pitch = np.arctan2(d[..., 1], -d[..., 2])
    yaw = np.arctan2(d[..., 0], -d[..., 2])
    roll = np.arctan2(n[..., 0], -n[..., 1])
    return roll, pitch, yaw


@dataclass
class LeapMapping:
    """Leap frame -> base frame: ``p_base = base_origin + scale R (p_leap - leap_origin)``."""
    scale: float = 1.5
    leap_origin: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.20, 0.0]))
    base_origin: np.ndarray = field(default_factory=lambda: np.array([0.30, -0.35, 0.05]))

    def __post_init__(self):
        self.scale = float(self.scale)
        self.leap_origin = np.asarray(self.leap_origin, dtype=float).reshape(3)
        self.base_origin = np.asarray(self.base_origin, dtype=float).reshape(3)
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"mapping scale must be > 0, got {self.scale}")

    @classmethod
    def from_dict(cls, d: dict | None) -> "LeapMapping":
        d = d or {}
        kw = {k: d[k] for k in ("scale", "leap_origin", "base_origin") if k in d}
        return cls(**kw)

    def to_dict(self) -> dict:
        return {"scale": self.scale, "leap_origin": self.leap_origin.tolist(),
                "base_origin": self.base_origin.tolist()}

    def to_base(self, p_leap) -> np.ndarray:
        """Leap point(s) (..., 3) -> base frame."""
        p = np.asarray(p_leap, dtype=float)
        return self.base_origin + self.scale * (p - self.leap_origin) @ R_BASE_LEAP.T

    def to_leap(self, p_base) -> np.ndarray:
        """Base point(s) (..., 3) -> Leap frame (inverse of :meth:`to_base`)."""
        p = np.asarray(p_base, dtype=float)
        return self.leap_origin + ((p - self.base_origin) / self.scale) @ R_BASE_LEAP

    @staticmethod
    def vector_to_base(v_leap) -> np.ndarray:
        return np.asarray(v_leap, dtype=float) @ R_BASE_LEAP.T

    @staticmethod
    def vector_to_leap(v_base) -> np.ndarray:
        return np.asarray(v_base, dtype=float) @ R_BASE_LEAP


@dataclass
class HandArrays:
    """A sequence of frames as arrays (N, ...) — what the features are computed from."""
    t: np.ndarray
    present: np.ndarray
    palm: np.ndarray
    direction: np.ndarray
    normal: np.ndarray
    yaw: np.ndarray
    grab: np.ndarray

    def __len__(self):
        return len(self.t)


def stack_frames(frames) -> HandArrays:
    """Arrays of a list of :class:`HandFrame` (absent frames keep their values)."""
    frames = list(frames)
    return HandArrays(
        t=np.array([f.t for f in frames], dtype=float),
        present=np.array([f.is_present for f in frames], dtype=bool),
        palm=np.array([np.ravel(f.palm_center)[:3] for f in frames], dtype=float).reshape(-1, 3),
        direction=np.array([np.ravel(f.direction)[:3] for f in frames], dtype=float).reshape(-1, 3),
        normal=np.array([np.ravel(f.normal)[:3] for f in frames], dtype=float).reshape(-1, 3),
        yaw=np.array([f.yaw for f in frames], dtype=float),
        grab=np.array([f.grab_strength for f in frames], dtype=float))
