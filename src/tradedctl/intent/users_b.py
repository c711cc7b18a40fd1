"""Family B of simulated users: a second, independent reach-to-grasp generator.

Family A (:mod:`tradedctl.intent.users`) moves the palm along ONE skewed
bell-shaped profile (an incomplete beta function) with a smooth correction
at its end, turns the palm from early in the reach and closes the hand in the
last quarter. Family B is built from a different published motion model, so
that a model trained on one family can be tested on the other:

* **Overlapping sub-movements** (Flash & Hogan 1985 minimum-jerk strokes,
  superposed as in Milner 1992 and Meyer et al. 1988's optimised-submovement
  model): the palm velocity is the sum of 3-4 minimum-jerk velocity kernels
  ``v_i(t) = D_i * 30 s^2 (1 - s)^2 / T_i``, ``s = (t - t_i) / T_i``:

  1. a primary *transport* that undershoots (Elliott et al. 2001: primary
     submovements land short, 82-95 % of the way) a **pre-grasp point**;
  2. a second transport onto the pre-grasp point, overlapping the first (it
     starts at 55-90 % of the first's duration) or, with probability 0.4,
     after a **pause** of 0.1-0.4 s;
  3. a slow **homing** phase from the pre-grasp point onto the grab point
     (Jeannerod 1984's low-velocity phase, here its own stroke);
  4. with probability 0.7 a small **late correction** (3-8 mm).

  The pre-grasp point lies 3-6 cm above the grab point for a ``top`` grab
  and 3-6 cm to the user's right of it (and 1-3 cm above) for a ``right``
  grab, so the approach itself carries the direction only late.
* **A start hesitation** of 0.3-1.5 s (per-person range) with postural sway,
  and with probability 0.3 a small false start (a 1-2 cm stroke and back).
* **A late palm turn** (Paulignan et al. 1991; Desmurget & Prablanc 1997:
  hand orientation can be adjusted late, after the transport): the palm
  stays roughly down (the rest posture) during the transport and turns to its
  final orientation from a per-person onset at 45-85 % of the reach, over
  0.3-0.8 s; a per-person share (0-20 %) of the turn happens with the
  transport. Wrist roll and pitch carry Ornstein-Uhlenbeck noise (sd 3-8 deg,
  0.3 s time constant).
* **Grasp aperture** (Jeannerod 1984): the hand opens during the transport
  (grab strength falls from its rest value to ~0) and closes during the
  deceleration of the homing stroke.
* **Drift and tremor**: a slow drift of the hand/sensor (0-3 mm/s, random
  direction), amplitude-modulated 6-11 Hz tremor of 0.3-1.2 mm.
* **Sensor**: 1.5 mm jitter, ~0.8 deg vector jitter, bursts of dropped frames.

Timing (paper-calibrated, see below): rest 0.4-1.5 s, reach (all strokes)
2.6-4.0 s, hold 0.5-1.0 s: about 4.8 s a demonstration, as the paper's users
(Late's time until execution 14.5 s for three picks, Table III).
:func:`tradedctl.intent.dataset.timing` measures both families.

The paper's user kinds (``normal`` / ``noisy`` / ``biased``) are applied on
top with the same constants as family A (:mod:`tradedctl.intent.users`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tradedctl.intent.hand import FRAME_RATE, LeapMapping
from tradedctl.intent.layout import DIRECTIONS, Layout
from tradedctl.intent.users import USER_KINDS, Episode, SensorNoise, _vectors, apply_user_kind, sensor_frames

#: Family B's sensor: a little more jitter, longer drop-outs, a looser pinch, lower confidence.
SENSOR_B = SensorNoise(palm=0.0015, angle=0.014, max_drop=25, pinch_gain=0.6, pinch_sigma=0.04, confidence_low=0.8)


def _mj_pos(t, t0, T):
    """Minimum-jerk position profile (0 -> 1) of a stroke starting at t0 lasting T."""
    s = np.clip((t - t0) / T, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s * s)


def _ou(rng, n, dt, sd, tau):
    """An Ornstein-Uhlenbeck series (n,), stationary sd ``sd``, time constant ``tau``."""
    a = np.exp(-dt / tau)
    e = rng.normal(0.0, sd * np.sqrt(1 - a * a), n)
    x = np.empty(n)
    x[0] = rng.normal(0.0, sd)
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x


@dataclass
class PersonB:
    """One family-B person: the parameters that stay the same across episodes."""
    speed: float             # duration factor of all strokes (1 = nominal)
    rest_range: tuple        # s, per-episode hesitation drawn in this range
    hold: float              # s, mean time between grab and end key press
    undershoot: float        # fraction of the way the primary transport covers
    pause_p: float           # probability of a pause between the two transports
    pre_offset: float        # m, pre-grasp point distance from the grab point
    curvature: float         # m, path bump amplitude of the primary transport
    turn_onset: float        # fraction of the reach at which the palm turn starts
    turn_duration: float     # s
    pre_turn: float          # share of the turn done with the transport
    roll_noise: float        # rad, OU sd of wrist roll / pitch
    top_pitch: float
    right_roll: float
    yaw_follow: float
    grab_final: float
    bias: np.ndarray         # m, systematic grab point offset (Leap)
    drift: float             # m/s
    tremor: float            # m
    tremor_hz: float
    drop_rate: float

    @classmethod
    def _draw(cls, rng: np.random.Generator, r: dict) -> "PersonB":
        """A person from the uniform ranges ``r`` (field -> (low, high); ``rest``: the
        start of the rest range, ``rest_span`` its length, ``rest_max`` its end at most,
        ``roll_noise_deg``, ``bias_sd``), drawn in one fixed order so that a seed
        always gives the same person."""
        u = lambda k: rng.uniform(*r[k])
        lo = u("rest")
        return cls(
            speed=u("speed"), rest_range=(lo, min(lo + u("rest_span"), r["rest_max"])),
            hold=u("hold"), undershoot=u("undershoot"), pause_p=u("pause_p"),
            pre_offset=u("pre_offset"), curvature=u("curvature"),
            turn_onset=u("turn_onset"), turn_duration=u("turn_duration"),
            pre_turn=u("pre_turn"), roll_noise=np.deg2rad(u("roll_noise_deg")),
            top_pitch=u("top_pitch"), right_roll=u("right_roll"),
            yaw_follow=u("yaw_follow"), grab_final=u("grab_final"),
            bias=rng.normal(0.0, r["bias_sd"], 3), drift=u("drift"), tremor=u("tremor"),
            tremor_hz=u("tremor_hz"), drop_rate=u("drop_rate"))

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "PersonB":
        return cls._draw(rng, dict(
            rest=(0.4, 0.9), rest_span=(0.4, 0.8), rest_max=1.5, speed=(0.95, 1.3),
            hold=(0.5, 1.0), undershoot=(0.82, 0.95), pause_p=(0.2, 0.6),
            pre_offset=(0.03, 0.06), curvature=(0.005, 0.03),
            turn_onset=(0.45, 0.85), turn_duration=(0.3, 0.8),
            pre_turn=(0.0, 0.2), roll_noise_deg=(3.0, 8.0),
            top_pitch=(-0.9, -0.3), right_roll=(1.0, 1.7),
            yaw_follow=(0.2, 0.9), grab_final=(0.7, 1.0),
            bias_sd=0.008, drift=(0.0, 0.003), tremor=(0.0003, 0.0012),
            tremor_hz=(6.0, 11.0), drop_rate=(0.001, 0.005)))

    @classmethod
    def draw_wide(cls, rng: np.random.Generator) -> "PersonB":
        """A person of the held-out condition ``c``: family B's motion model with its
        timing and approach parameters drawn from wider ranges than :meth:`draw`'s
        (faster and slower strokes, a pre-grasp point from 0 (a direct approach) to
        9 cm, a palm turn from 20 % to 95 % of the reach, up to 40 % of it with the
        transport, more wrist noise, more curvature). No training, model or rule
        choice sees these persons: they stand for reaches from a generator we do
        not have."""
        return cls._draw(rng, dict(
            rest=(0.3, 1.0), rest_span=(0.2, 1.0), rest_max=1.8, speed=(0.8, 1.5),
            hold=(0.3, 1.2), undershoot=(0.75, 0.98), pause_p=(0.0, 0.8),
            pre_offset=(0.0, 0.09), curvature=(0.0, 0.05),
            turn_onset=(0.2, 0.95), turn_duration=(0.2, 1.0),
            pre_turn=(0.0, 0.4), roll_noise_deg=(3.0, 12.0),
            top_pitch=(-1.0, -0.25), right_roll=(0.9, 1.8),
            yaw_follow=(0.0, 1.0), grab_final=(0.6, 1.0),
            bias_sd=0.01, drift=(0.0, 0.004), tremor=(0.0002, 0.0015),
            tremor_hz=(5.0, 12.0), drop_rate=(0.001, 0.006)))


class SimulatedUserB:
    """A seeded family-B user of kind ``normal``, ``noisy`` or ``biased`` (same
    interface as :class:`tradedctl.intent.users.SimulatedUser`)."""
    family = "b"

    def __init__(self, kind: str = "normal", seed: int = 0, mapping: LeapMapping | None = None,
                 person: PersonB | None = None, rate: float = FRAME_RATE, family: str = "b"):
        if kind not in USER_KINDS:
            raise ValueError(f"unknown user kind {kind!r}; known: {USER_KINDS}")
        self.kind, self.seed, self.rate, self.family = kind, int(seed), float(rate), family
        self.mapping = mapping or LeapMapping()
        self.person = person or PersonB.draw(np.random.default_rng([self.seed, 11]))
        self._rng = np.random.default_rng([self.seed, 12])

    def episode(self, layout: Layout, target: str, direction: str, seed=None) -> Episode:
        if direction not in DIRECTIONS:
            raise ValueError(f"unknown direction {direction!r}; known: {DIRECTIONS}")
        rng = self._rng if seed is None else np.random.default_rng([self.seed, 13, int(seed)])
        P, dt = self.person, 1.0 / self.rate
        rest = float(rng.uniform(*P.rest_range))
        # -- the strokes (times relative to the movement onset) ---------------------
        T1 = P.speed * rng.uniform(1.0, 1.5)
        pause = rng.uniform(0.1, 0.4) if rng.random() < P.pause_p else None
        t2 = T1 + pause if pause is not None else rng.uniform(0.55, 0.9) * T1
        T2 = P.speed * rng.uniform(0.45, 0.8)
        t3 = t2 + rng.uniform(0.7, 1.0) * T2
        T3 = P.speed * rng.uniform(0.7, 1.1)
        corr = rng.random() < 0.7
        t4 = t3 + rng.uniform(0.6, 0.9) * T3
        T4 = rng.uniform(0.25, 0.4)
        reach = max(t3 + T3, t4 + T4 if corr else 0.0)
        hold = float(np.clip(P.hold * rng.lognormal(0.0, 0.25), 0.25, 1.2))
        n_rest, n_move = int(round(rest * self.rate)), int(round(reach * self.rate))
        n = n_rest + n_move + int(round(hold * self.rate))
        t = np.arange(n) * dt
        tm = t - n_rest * dt                                      # time since the movement onset

        # -- points (Leap frame) -------------------------------------------------------
        p0 = np.array([rng.normal(0.01, 0.03), rng.uniform(0.16, 0.27), rng.uniform(-0.04, 0.05)])
        grab_pt = self.mapping.to_leap(layout.grab_point(target, direction)) + P.bias
        axis = grab_pt - p0
        u = axis / max(np.linalg.norm(axis), 1e-9)
        a1 = np.cross(u, [0.0, 1.0, 0.0]); a1 /= max(np.linalg.norm(a1), 1e-9)
        a2 = np.cross(a1, u)
        grab_pt = grab_pt + rng.normal(0, 0.008) * u + rng.normal(0, 0.005) * a1 + rng.normal(0, 0.005) * a2
        off = P.pre_offset * rng.uniform(0.8, 1.2)
        if direction == "top":
            pre = grab_pt + np.array([rng.normal(0, 0.008), off, rng.uniform(0.0, 0.02)])
        else:
            pre = grab_pt + np.array([off, rng.uniform(0.01, 0.03), rng.normal(0, 0.008)])
        via1 = p0 + P.undershoot * (pre - p0) + rng.normal(0, 0.006, 3)
        fix = rng.normal(0, 0.004, 3)
        s1, s2, s3 = _mj_pos(tm, 0.0, T1), _mj_pos(tm, t2, T2), _mj_pos(tm, t3, T3)
        s4 = _mj_pos(tm, t4, T4) if corr else np.zeros(n)
        corr_vec = rng.normal(0, 0.004, 3) if corr else np.zeros(3)
        bump = P.curvature * rng.uniform(0.6, 1.4) * np.sin(np.pi * s1)
        ang = rng.uniform(-1.0, 1.0)
        bump_dir = np.cos(ang) * a2 + np.sin(ang) * a1
        palm = (p0 + s1[:, None] * (via1 - p0) + s2[:, None] * (pre + fix - via1)
                + s3[:, None] * (grab_pt - pre - fix) + s4[:, None] * corr_vec + bump[:, None] * bump_dir)
        # false start during the hesitation
        if rng.random() < 0.3 and rest > 0.5:
            ts, Ts = rng.uniform(0.1, rest - 0.4), rng.uniform(0.15, 0.3)
            fs = rng.normal(0, 0.012, 3)
            palm = palm + (_mj_pos(t, ts, Ts) - _mj_pos(t, ts + Ts, Ts))[:, None] * fs
        sway = 0.003 * np.sin(2 * np.pi * rng.uniform(0.15, 0.5, 3)[None] * t[:, None] + rng.uniform(0, 6.3, 3))
        drift = P.drift * t[:, None] * rng.normal(0, 1, 3) / np.sqrt(3)
        palm = palm + sway + drift
        vel = np.gradient(palm, dt, axis=0)
        am = 1.0 + 0.5 * np.sin(2 * np.pi * rng.uniform(0.3, 1.0) * t + rng.uniform(0, 6.3))
        palm = palm + (P.tremor * am)[:, None] * np.sin(2 * np.pi * P.tremor_hz * t[:, None] + rng.uniform(0, 6.3, 3))

        # -- orientation ---------------------------------------------------------------
        rest_pitch, rest_roll, rest_yaw = rng.uniform(-0.15, 0.25), rng.normal(0, 0.2), rng.normal(0, 0.15)
        heading = np.arctan2(axis[0], -axis[2])
        if direction == "top":
            fin_pitch, fin_roll = P.top_pitch + rng.normal(0, 0.12), rng.normal(0, 0.15)
        else:
            fin_pitch, fin_roll = rng.uniform(-0.35, 0.1), P.right_roll + rng.normal(0, 0.15)
        onset = P.turn_onset * reach + rng.normal(0, 0.1 * reach)
        w_main = _mj_pos(tm, onset, P.turn_duration * rng.uniform(0.8, 1.25))
        w = P.pre_turn * s1 + (1 - P.pre_turn) * w_main
        wy = _mj_pos(tm, 0.0, T1)
        pitch = rest_pitch + w * (fin_pitch - rest_pitch) + _ou(rng, n, dt, P.roll_noise, 0.3)
        roll = rest_roll + w * (fin_roll - rest_roll) + _ou(rng, n, dt, P.roll_noise, 0.3)
        yaw = rest_yaw + wy * (P.yaw_follow * heading + rng.normal(0, 0.1) - rest_yaw) + _ou(rng, n, dt, 0.03, 0.5)
        d, nrm = _vectors(pitch, yaw, roll)
        g_rest = rng.uniform(0.05, 0.3)
        opening = _mj_pos(tm, 0.1 * T1, 0.6 * T1)
        closing = _mj_pos(tm, t3 + 0.35 * T3, 0.65 * T3 + 0.2)
        grab = g_rest * (1 - opening) + closing * P.grab_final + rng.normal(0, 0.02, n)

        palm, d, nrm = apply_user_kind(self.kind, palm, d, nrm, rng)
        frames = sensor_frames(t, palm, d, nrm, grab, vel, rng, P.drop_rate, SENSOR_B)
        # movement onset: speed of the strokes first above 5 % of its peak
        ideal = np.gradient(p0 + s1[:, None] * (via1 - p0) + s2[:, None] * (pre + fix - via1)
                            + s3[:, None] * (grab_pt - pre - fix), dt, axis=0)
        speed = np.linalg.norm(ideal, axis=1)
        moving = np.nonzero(speed > 0.05 * speed.max())[0]
        onset_i = int(moving[0]) if len(moving) else n_rest
        return Episode(frames, onset_i, target, direction, layout, self.kind,
                       meta={"rest": rest, "reach": reach, "hold": hold, "goal_leap": grab_pt, "family": self.family,
                             "pause": pause, "turn_onset_s": onset, "pre_grasp_leap": pre})
