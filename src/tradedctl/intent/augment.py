"""Training-time augmentation of hand trajectories: what neither user family defines.

The ``set`` model learnt each family's own approach geometry and timing (a
B-trained model expects B's pre-grasp points; an A-trained one A's early palm
turn). A third generator (or a person) will do neither. So each training
episode is also seen with perturbations that keep what makes the goal the
goal (the hand still ends at the object's grab point with the final palm
posture and grab) and change what is only one generator's habit:

* **time warp and speed profile**: the rest, reach and hold are resampled
  with a random, smooth, piecewise speed profile (speed 0.6-1.6 x, four knots
  over the reach), so the bell-shaped single stroke of family A and the
  sub-movements of family B are not the only profiles;
* **tempo** (session 8, off by default; ``train_set --augment-tempo``): the whole reach
  also played a per-copy factor faster or slower (log-uniform in ``tempo``, e.g. 0.5-2 x).
  Why: how fast a person reaches is a habit, not where they reach to (reach durations of one
  distance vary about twofold between people; the two families' mid-reach speeds differ by
  that much: ~0.25 m/s for family A, ~0.45 m/s for family B at a third of the way). A model
  trained on one family read a slower hand as one about to stop at a nearer object. Tried in
  session 8 and not taken: 0.5-2 x (families A and B) and 0.7-1.4 x (B) each lowered the
  per-frame object accuracy on the training family's own validation persons by 0.1-2 points
  (and Biased reaches decided 94-96 % for B), although B-trained models gained 0.5-0.8 on
  family A's;
* **hesitation**: with probability ``p_hesitate`` the hand stops (speed ~3 %)
  for 0.1-0.5 s somewhere in the first 70 % of the reach;
* **palm-turn and grab timing**: the palm orientation (normal, direction)
  and the grab strength are re-timed independently of the position within the
  reach, ``u -> u ** gamma`` with log-normal gamma (0.4-2.5): the palm turns
  early or late, the hand closes early or late; the grab's amplitude is also
  scaled (0.3-1.1, probability 0.5), so that a grab that never closes much is
  seen;
* **path curvature / via-point**: a smooth bump perpendicular to the
  rest -> end line, peaking at a random 25-80 % of the way, up to 20 % of the
  reach's length (lateral or vertical), and a small end offset (1 cm sd)
  blended in along the way: approaches from the side, from above, curved;
* **sensor noise**: palm 0-2 mm, palm normal / direction 0-0.03, grab 0-0.03
  (sd per frame, base frame).

All perturbations act on the base-frame arrays of the episode's present
frames (:func:`tradedctl.intent.setmodel._base_arrays`) and are seeded by the
caller's ``numpy.random.Generator``. Written here: the perturbations are
specific to reach-to-grasp trajectories (no library has them).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tradedctl.intent.hand import FRAME_RATE


@dataclass
class AugmentConfig:
    speed_sd: float = 0.25             # log-speed sd of the reach's knots
    speed_range: tuple = (0.6, 1.6)
    phase_speed: tuple = (0.7, 1.4)    # rest / hold speed factors
    p_hesitate: float = 0.35
    hesitate_s: tuple = (0.1, 0.5)
    gamma_sd: float = 0.45             # log sd of the orientation / grab re-timing exponent
    gamma_range: tuple = (0.4, 2.5)
    p_grab_scale: float = 0.5
    grab_scale: tuple = (0.3, 1.1)
    bump: float = 0.2                  # max bump, share of the reach's length
    bump_peak: tuple = (0.25, 0.8)
    end_sd: float = 0.01               # m
    noise_palm: float = 0.002          # m, max sd
    noise_vec: float = 0.03
    noise_grab: float = 0.03
    tempo: tuple = (1.0, 1.0)          # the reach's global speed factor, log-uniform (1, 1: off)


def _clip_lognormal(rng, sd, lo, hi):
    return float(np.clip(np.exp(rng.normal(0.0, sd)), lo, hi))


def source_times(n, onset, end, rng, cfg: AugmentConfig):
    """Source frame positions (float, increasing) of the warped output frames:
    rest / reach / hold resampled at random speeds, an optional hesitation."""
    v_rest = rng.uniform(*cfg.phase_speed)
    v_hold = rng.uniform(*cfg.phase_speed)
    knots = np.clip(np.exp(rng.normal(0.0, cfg.speed_sd, 5)), *cfg.speed_range)
    if tuple(cfg.tempo) != (1.0, 1.0):          # drawn only when on: the default's stream is unchanged
        knots = knots * float(np.exp(rng.uniform(np.log(cfg.tempo[0]), np.log(cfg.tempo[1]))))
    hes_at = hes_n = None
    if rng.random() < cfg.p_hesitate and end > onset + 10:
        hes_at = onset + rng.uniform(0.0, 0.7) * (end - onset)
        hes_n = int(rng.uniform(*cfg.hesitate_s) * FRAME_RATE)
    out, s = [], 0.0
    reach = max(end - onset, 1)
    while s <= n - 1:
        out.append(s)
        if s < onset:
            v = v_rest
        elif s < end:
            v = float(np.interp((s - onset) / reach, np.linspace(0, 1, len(knots)), knots))
            if hes_at is not None and s >= hes_at:
                out.extend([s] * hes_n)          # the hand stops (noise below keeps it alive)
                hes_at = None
        else:
            v = v_hold
        s += v
    return np.asarray(out)


def _interp_rows(x, s):
    """Linear interpolation of rows x (n, k) at float positions s."""
    i = np.clip(np.floor(s).astype(int), 0, len(x) - 1)
    j = np.minimum(i + 1, len(x) - 1)
    w = (s - i)[:, None]
    return (1 - w) * x[i] + w * x[j]


def _retime(s, onset, end, gamma):
    """Source positions for a channel re-timed within the reach: u -> u ** gamma."""
    u = np.clip((s - onset) / max(end - onset, 1), 0.0, 1.0)
    inside = (s >= onset) & (s < end)
    return np.where(inside, onset + (end - onset) * u ** gamma, s)


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def augment(palm, normal, direction, grab, onset: int, end: int, rng, cfg: AugmentConfig | None = None):
    """One perturbed copy of an episode's base-frame arrays (present frames).

    ``palm``/``normal``/``direction`` (n, 3), ``grab`` (n,); ``onset`` / ``end``:
    rows of movement onset and of the reach's end. Returns (palm, normal,
    direction, grab, onset) of the new copy (its own length)."""
    cfg = cfg or AugmentConfig()
    n = len(palm)
    onset, end = int(np.clip(onset, 0, n - 1)), int(np.clip(end, 0, n - 1))
    end = max(end, onset + 1)
    s = source_times(n, onset, end, rng, cfg)
    g_o = _clip_lognormal(rng, cfg.gamma_sd, *cfg.gamma_range)
    g_g = _clip_lognormal(rng, cfg.gamma_sd, *cfg.gamma_range)
    p = _interp_rows(palm, s)
    nv = _unit(_interp_rows(normal, _retime(s, onset, end, g_o)))
    dv = _unit(_interp_rows(direction, _retime(s, onset, end, g_o)))
    g = _interp_rows(np.asarray(grab, float)[:, None], _retime(s, onset, end, g_g))[:, 0]
    if rng.random() < cfg.p_grab_scale:
        g = g * rng.uniform(*cfg.grab_scale)
    # path: a bump perpendicular to the rest -> end line, and an end offset, both by progress along it
    P0, P1 = palm[onset], palm[end]
    L = P1 - P0
    ll = float(np.linalg.norm(L))
    if ll > 1e-3:
        prog = np.clip(((p - P0) @ L) / ll ** 2, 0.0, 1.0)
        c = rng.uniform(*cfg.bump_peak)
        a, b = 4.0 * c, 4.0 * (1.0 - c)
        shape = prog ** a * (1 - prog) ** b / (c ** a * (1 - c) ** b)
        w = rng.normal(size=3)
        w -= (w @ L) / ll ** 2 * L
        w = _unit(w) * rng.uniform(0.0, cfg.bump) * ll
        p = p + shape[:, None] * w + (prog ** 2)[:, None] * rng.normal(0.0, cfg.end_sd, 3)
    # sensor noise
    p = p + rng.normal(0.0, rng.uniform(0, cfg.noise_palm), p.shape)
    nv = _unit(nv + rng.normal(0.0, rng.uniform(0, cfg.noise_vec), nv.shape))
    dv = _unit(dv + rng.normal(0.0, rng.uniform(0, cfg.noise_vec), dv.shape))
    g = np.clip(g + rng.normal(0.0, rng.uniform(0, cfg.noise_grab), g.shape), 0.0, 1.0)
    new_onset = int(np.searchsorted(s, onset))
    return p, nv, dv, g, min(new_onset, len(s) - 1)
