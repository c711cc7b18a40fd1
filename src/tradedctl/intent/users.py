"""Simulated users that reach and grab like people (180 Hz Leap hand frames).

No recordings of real users exist here, so the intent data come from this
model. It is written here (no library simulates Leap reach-to-grasp hands);
the kinematics follow shared/reference/baxter-planning-intent.md section 4.3:

* **A person** (:class:`Person`, drawn per user from a seed) is a set of
  parameters: reach duration, the skew of the speed profile, path curvature,
  the length of the rest/hesitation before moving, a systematic grab-point
  bias and the scatter of the grab point, tremor, how far the palm turns,
  how strongly the hand closes, drop-out rate.
* **An episode**: the start key press, then a *rest* above the sensor
  (0.3 - 2 s, ~20 % of the episode on average, slow postural sway, no
  information about the target), then a reach whose progress follows a
  regularised incomplete beta function — a bell-shaped, skewed speed
  profile with peak speed at ~35-45 % of the movement time and a long slow
  final phase (Jeannerod's low-velocity phase after ~75 %) — toward a
  primary end point that misses by a few mm, corrected during that slow
  phase onto the grab point; the grab point is the object's nominal
  top/right grab point mapped into the Leap frame, plus the person's bias,
  plus per-episode scatter elongated along the reach (0.5-1.2 cm along,
  0.3-0.8 cm across, Leap frame). A lateral/vertical bump (1-4 cm) curves
  the path. The palm turns down (``top``) or sideways, facing the object on
  the left (``right``), starting anywhere in the first 45 % of the reach
  (hand orientation starts with the transport, Desmurget et al. 1996) and
  ending at 55-90 % of it; the hand direction
  swings toward the heading; grab strength rises in the slow final phase.
  The hand holds a short moment, then the end key press.
* **The sensor**: 1 mm position jitter, ~0.6 deg vector jitter, 8-12 Hz
  tremor of 0.4-1.5 mm, and short runs of dropped frames (``is_present``
  false).

Timing (paper-calibrated: the paper's users spend ~4.8 s a demonstration,
Late's time until execution being 14.5 s for three picks): per person a
mean rest of 0.6-1.3 s (per episode x lognormal(0, 0.35), clipped to
0.3-2 s), a reach of 2.6-3.8 s (x lognormal(0, 0.12)), a hold of 0.4-0.9 s
(x lognormal(0, 0.3), 0.2-1.2 s); :func:`tradedctl.intent.dataset.timing`
measures it. Family B (:mod:`tradedctl.intent.users_b`) is a second,
independent generator.

The paper's virtual users on top of a person (:data:`USER_KINDS`):
``normal`` as above; ``noisy`` adds Gaussian noise at every frame (palm
sigma 1 cm, orientation sigma 3 deg); ``biased`` adds one random offset to
the whole trajectory (palm sigma 2 cm per axis, orientation sigma 5 deg),
e.g. the user perceiving the object closer than it is.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import betainc
from scipy.spatial.transform import Rotation

from tradedctl.intent.hand import FRAME_RATE, HandFrame, LeapMapping, rpy_from_vectors
from tradedctl.intent.layout import DIRECTIONS, Layout

USER_KINDS = ("normal", "noisy", "biased")
NOISY_PALM_SIGMA = 0.010
NOISY_ANGLE_SIGMA = np.deg2rad(3.0)
BIASED_PALM_SIGMA = 0.020
BIASED_ANGLE_SIGMA = np.deg2rad(5.0)


@dataclass(frozen=True)
class SensorNoise:
    """The Leap sensor of one family of simulated users: palm and direction jitter
    (m, and on the unit vectors), drop-outs up to ``max_drop`` - 1 frames, pinch
    following grab, and the frames' confidence in ``[confidence_low, 1]``."""
    palm: float
    angle: float
    max_drop: int
    pinch_gain: float
    pinch_sigma: float
    confidence_low: float


SENSOR_A = SensorNoise(palm=0.001, angle=0.01, max_drop=16, pinch_gain=0.7, pinch_sigma=0.03, confidence_low=0.85)


def apply_user_kind(kind: str, palm, d, nrm, rng):
    """The paper's virtual user kinds on a clean hand track: Noisy adds jitter to every
    frame, Biased one offset (palm and rotation) to the whole episode."""
    if kind == "noisy":
        palm = palm + rng.normal(0, NOISY_PALM_SIGMA, palm.shape)
        rv = rng.normal(0, NOISY_ANGLE_SIGMA, (len(palm), 3))
        d, nrm = Rotation.from_rotvec(rv).apply(d), Rotation.from_rotvec(rv).apply(nrm)
    elif kind == "biased":
        palm = palm + rng.normal(0, BIASED_PALM_SIGMA, 3)
        rot = Rotation.from_rotvec(rng.normal(0, BIASED_ANGLE_SIGMA, 3))
        d, nrm = rot.apply(d), rot.apply(nrm)
    return palm, d, nrm


def sensor_frames(t, palm, d, nrm, grab, vel, rng, drop_rate: float, noise: SensorNoise) -> list:
    """HandFrames of a clean track as the sensor gives them: jitter, drop-out runs
    (the first and last frames always present), pinch from grab."""
    n = len(t)
    palm = palm + rng.normal(0, noise.palm, palm.shape)
    d = d + rng.normal(0, noise.angle, d.shape)
    nrm = nrm + rng.normal(0, noise.angle, nrm.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    r, pch, yw = rpy_from_vectors(d, nrm)
    present = np.ones(n, dtype=bool)
    i = 0
    while i < n:
        if rng.random() < drop_rate:
            k = int(rng.integers(1, noise.max_drop))
            present[i:i + k] = False
            i += k
        i += 1
    present[0] = present[-1] = True
    pinch = np.clip(noise.pinch_gain * grab + rng.normal(0, noise.pinch_sigma, n), 0, 1)
    frames = []
    for j in range(n):
        if present[j]:
            frames.append(HandFrame(t=float(t[j]), is_present=True, palm_center=palm[j], direction=d[j],
                                    normal=nrm[j], roll=float(r[j]), pitch=float(pch[j]), yaw=float(yw[j]),
                                    grab_strength=float(np.clip(grab[j], 0, 1)), pinch_strength=float(pinch[j]),
                                    palm_velocity=vel[j], confidence=float(rng.uniform(noise.confidence_low, 1.0))))
        else:
            frames.append(HandFrame(t=float(t[j]), is_present=False, confidence=0.0))
    return frames


@dataclass
class Person:
    """One simulated person: the parameters that stay the same across episodes."""
    reach_duration: float      # s, mean movement time
    rest_mean: float           # s, mean rest/hesitation before moving
    hold: float                # s, mean time between grab and end key press
    beta_a: float              # speed profile shape (peak at (a-1)/(a+b-2))
    beta_b: float
    curvature: float           # m, amplitude of the path bump (Leap)
    curve_angle: float         # rad, bump direction about the reach axis
    bias: np.ndarray           # m, systematic grab point offset (Leap)
    scatter_along: float       # m, per-episode grab point sd along the reach
    scatter_across: float      # m, across the reach
    tremor: float              # m, tremor amplitude
    tremor_hz: float
    drop_rate: float           # per frame probability that a drop-out starts
    top_pitch: float           # rad, final pitch for a top grab
    right_roll: float          # rad, final roll for a right grab
    turn_start: float          # progress at which the palm starts to turn
    turn_end: float
    yaw_follow: float          # fraction of the heading the hand direction follows
    grab_final: float          # grab strength at the grab

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "Person":
        return cls(
            reach_duration=rng.uniform(2.6, 3.8), rest_mean=rng.uniform(0.6, 1.3),
            hold=rng.uniform(0.4, 0.9), beta_a=rng.uniform(2.0, 2.6), beta_b=rng.uniform(3.0, 4.0),
            curvature=rng.uniform(0.01, 0.04), curve_angle=rng.uniform(-0.8, 0.8),
            bias=rng.normal(0.0, 0.008, 3), scatter_along=rng.uniform(0.005, 0.012),
            scatter_across=rng.uniform(0.003, 0.008), tremor=rng.uniform(0.0004, 0.0015),
            tremor_hz=rng.uniform(8.0, 12.0), drop_rate=rng.uniform(0.001, 0.004),
            top_pitch=rng.uniform(-0.8, -0.35), right_roll=rng.uniform(1.1, 1.6),
            turn_start=rng.uniform(0.0, 0.45), turn_end=rng.uniform(0.55, 0.9),
            yaw_follow=rng.uniform(0.3, 0.8), grab_final=rng.uniform(0.75, 1.0))

    @classmethod
    def draw_wide(cls, rng: np.random.Generator) -> "Person":
        """A person of the held-out condition ``d`` (session 10): family A's motion model with
        persons drawn from wider ranges than :meth:`draw`'s (shorter and longer reaches, a speed
        peak from ~30 to ~50 % of the movement time, more path curvature and scatter, a palm turn
        that may start as late as 70 % of the reach, more tremor). It stands for reaches from a
        generator we do not have where family ``c`` (:meth:`tradedctl.intent.users_b.PersonB.
        draw_wide`) no longer can, for a model trained on family c's wide draw; no training,
        model or rule choice sees these persons. The ranges were set before any model was run
        on them (about 1.3-1.5 times :meth:`draw`'s spans, kept physical)."""
        turn_start = rng.uniform(0.0, 0.7)
        return cls(
            reach_duration=rng.uniform(2.2, 4.4), rest_mean=rng.uniform(0.4, 1.6),
            hold=rng.uniform(0.3, 1.1), beta_a=rng.uniform(1.7, 3.0), beta_b=rng.uniform(2.5, 4.6),
            curvature=rng.uniform(0.0, 0.06), curve_angle=rng.uniform(-1.2, 1.2),
            bias=rng.normal(0.0, 0.01, 3), scatter_along=rng.uniform(0.004, 0.016),
            scatter_across=rng.uniform(0.002, 0.01), tremor=rng.uniform(0.0002, 0.002),
            tremor_hz=rng.uniform(6.0, 13.0), drop_rate=rng.uniform(0.001, 0.006),
            top_pitch=rng.uniform(-0.95, -0.25), right_roll=rng.uniform(0.9, 1.8),
            turn_start=turn_start, turn_end=rng.uniform(max(0.5, turn_start + 0.2), 0.97),
            yaw_follow=rng.uniform(0.1, 1.0), grab_final=rng.uniform(0.6, 1.0))


@dataclass
class Episode:
    """One reach-and-grab demonstration: frames from the start to the end key press."""
    frames: list                    # HandFrame, 180 Hz, t from 0
    onset: int                      # index of the first frame of the movement
    target: str
    direction: str
    layout: Layout
    user: str = "normal"
    meta: dict = field(default_factory=dict)

    @property
    def end(self) -> int:
        """Index of the last frame (the end key press)."""
        return len(self.frames) - 1

    @property
    def target_index(self) -> int:
        return self.layout.index(self.target)

    @property
    def direction_index(self) -> int:
        return DIRECTIONS.index(self.direction)

    @property
    def duration(self) -> float:
        return self.frames[-1].t - self.frames[0].t

    @property
    def rest_fraction(self) -> float:
        return self.onset / max(len(self.frames), 1)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _vectors(pitch, yaw, roll):
    """Unit hand direction and palm normal (N, 3) of pitch/yaw/roll angles (N,)."""
    cp = np.cos(pitch)
    d = np.column_stack([np.sin(yaw) * cp, np.sin(pitch), -np.cos(yaw) * cp])
    down = np.array([0.0, -1.0, 0.0])
    n0 = down - (d @ down)[:, None] * d
    n0 /= np.linalg.norm(n0, axis=1, keepdims=True)
    # roll about the direction axis (positive roll turns the palm to face -x, i.e. left)
    n = Rotation.from_rotvec(d * roll[:, None]).apply(n0)
    return d, n


class SimulatedUser:
    """Family A: a seeded simulated user of kind ``normal``, ``noisy`` or ``biased``.

    ``seed`` picks the person (and the stream of episodes);
    ``episode(layout, target, direction)`` returns an :class:`Episode`.
    """
    family = "a"

    def __init__(self, kind: str = "normal", seed: int = 0, mapping: LeapMapping | None = None,
                 person: Person | None = None, rate: float = FRAME_RATE, family: str = "a"):
        if kind not in USER_KINDS:
            raise ValueError(f"unknown user kind {kind!r}; known: {USER_KINDS}")
        self.kind, self.seed, self.rate, self.family = kind, int(seed), float(rate), family
        self.mapping = mapping or LeapMapping()
        self.person = person or Person.draw(np.random.default_rng([self.seed, 1]))
        self._rng = np.random.default_rng([self.seed, 2])

    def episode(self, layout: Layout, target: str, direction: str, seed=None) -> Episode:
        if direction not in DIRECTIONS:
            raise ValueError(f"unknown direction {direction!r}; known: {DIRECTIONS}")
        rng = self._rng if seed is None else np.random.default_rng([self.seed, 3, int(seed)])
        P, dt = self.person, 1.0 / self.rate
        rest = float(np.clip(P.rest_mean * rng.lognormal(0.0, 0.35), 0.3, 2.0))
        T = float(P.reach_duration * rng.lognormal(0.0, 0.12))
        hold = float(np.clip(P.hold * rng.lognormal(0.0, 0.3), 0.2, 1.2))
        n_rest, n_move = int(round(rest * self.rate)), int(round(T * self.rate))
        n = n_rest + n_move + int(round(hold * self.rate))
        t = np.arange(n) * dt
        tau = np.clip((t - n_rest * dt) / T, 0.0, 1.0)

        # -- positions (Leap frame) -------------------------------------------------
        p0 = np.array([rng.normal(0.0, 0.025), rng.uniform(0.17, 0.26), rng.uniform(-0.03, 0.05)])
        goal = self.mapping.to_leap(layout.grab_point(target, direction)) + P.bias
        axis = goal - p0
        u = axis / max(np.linalg.norm(axis), 1e-9)
        a1 = np.cross(u, [0.0, 1.0, 0.0]); a1 /= max(np.linalg.norm(a1), 1e-9)
        a2 = np.cross(a1, u)
        goal = goal + u * rng.normal(0, P.scatter_along) + (a1 * rng.normal(0, P.scatter_across)
                                                           + a2 * rng.normal(0, P.scatter_across))
        primary = goal + rng.normal(0.0, 0.006, 3)            # the fast phase misses a little
        s = betainc(P.beta_a, P.beta_b, tau)
        h = _smoothstep((tau - 0.7) / 0.3)                     # correction in the slow phase
        bump_dir = np.cos(P.curve_angle) * a2 + np.sin(P.curve_angle) * a1
        bump = P.curvature * rng.uniform(0.7, 1.3) * np.sin(np.pi * s)
        sway_f = rng.uniform(0.2, 0.6, 3)
        sway_ph = rng.uniform(0, 2 * np.pi, 3)
        sway = 0.003 * np.sin(2 * np.pi * sway_f[None] * t[:, None] + sway_ph[None])
        palm = (p0 + s[:, None] * (primary - p0) + h[:, None] * (goal - primary)
                + bump[:, None] * bump_dir + sway)
        vel = np.gradient(palm, dt, axis=0)
        trem_ph = rng.uniform(0, 2 * np.pi, 3)
        palm = palm + P.tremor * np.sin(2 * np.pi * P.tremor_hz * t[:, None] + trem_ph[None])

        # -- orientation -------------------------------------------------------------
        rest_pitch, rest_roll, rest_yaw = rng.uniform(-0.1, 0.3), rng.normal(0, 0.15), rng.normal(0, 0.15)
        heading = np.arctan2(axis[0], -axis[2])
        if direction == "top":
            fin_pitch, fin_roll = P.top_pitch + rng.normal(0, 0.1), rng.normal(0, 0.12)
        else:
            fin_pitch, fin_roll = rng.uniform(-0.3, 0.1), P.right_roll + rng.normal(0, 0.12)
        fin_yaw = P.yaw_follow * heading + rng.normal(0, 0.08)
        w = _smoothstep((s - P.turn_start) / max(P.turn_end - P.turn_start, 1e-3))
        wy = _smoothstep(s / 0.5)
        pitch = rest_pitch + w * (fin_pitch - rest_pitch)
        roll = rest_roll + w * (fin_roll - rest_roll)
        yaw = rest_yaw + wy * (fin_yaw - rest_yaw)
        wob = 0.02 * np.sin(2 * np.pi * sway_f[None] * t[:, None] + sway_ph[None] + 1.0)
        d, nrm = _vectors(pitch + wob[:, 0], yaw + wob[:, 1], roll + wob[:, 2])
        grab = rng.uniform(0.0, 0.12) + _smoothstep((tau - 0.72) / 0.25) * (P.grab_final - 0.1)

        palm, d, nrm = apply_user_kind(self.kind, palm, d, nrm, rng)
        frames = sensor_frames(t, palm, d, nrm, grab, vel, rng, P.drop_rate, SENSOR_A)
        # movement onset as in motor-control studies: speed first above 5 % of its peak
        speed = np.gradient(s, dt)   # the reach itself, without sway and tremor
        moving = np.nonzero(speed > 0.05 * speed.max())[0]
        onset = int(moving[0]) if len(moving) else n_rest
        return Episode(frames, onset, target, direction, layout, self.kind,
                       meta={"rest": rest, "reach": T, "hold": hold, "goal_leap": goal, "family": self.family})
