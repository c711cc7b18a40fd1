"""The per-object intent model (``set``): any number of objects (1-7), one set of weights.

Each object is scored with shared weights from its own features and the
hand's, plus a context of the others (deep sets: mean and max pooling of the
objects' embeddings, Zaheer et al. 2017); a softmax across the objects gives
P(object), so the same model serves 2, 3 or 7 objects and the result does not
depend on their order. A direction head reads the hand and the
P(object)-weighted embedding of the objects (where the hand is relative to
the object it is going for: above it or beside it).

Features (:class:`SetFeaturizer`, one definition for training, the batch
evaluation and the streaming predictor) are causal windows over the hand's
recent past, all in the base frame (the Leap mapping of
:mod:`tradedctl.intent.hand`), all relative (no absolute positions, so that
objects anywhere in the placement region look alike):

* hand (:data:`N_HAND`): the palm's displacement since the episode's first
  0.1 s (the reference) and over the last 1/6, 1/2 and 1 s, the length of
  the last; palm normal and hand direction and their change since the
  reference; grab strength and its change. Every quantity is a 50 ms mean
  (9 frames), so the Noisy user's per-frame noise is averaged down.
* per object (:data:`N_OBJECT`): the vector from the palm to the object and
  its length; the object's position relative to the reference and its
  length; the cosines between the displacements (since the reference, over
  the last 1/6, 1/2 s) and the directions to two aim points above and to the
  right of the object, softened so that a hand at rest reads ~0; and four
  path-independent ones: the share of the palm's travel over the last 1/6 and
  1/2 s that closed its distance to the object (+1: straight at it, 0:
  sideways, -1: away; whatever the path's curvature before), the progress
  along the rest -> object line and the distance from that line.

No recurrence: the windows are the memory (1 s), so streaming gives exactly
the batch result and a change of the object set needs no reset of the hand
history. One optional goal-geometry term (session 9, ``extent``, not read by
the network) keeps a running state instead: the reach's extent read from
where the palm's speed peaked (:func:`reach_state`, :class:`ReachTracker`).
It rests on the minimum-jerk model of a point-to-point reach (Flash & Hogan
1985; ``shared/reference/baxter-planning-intent.md`` section 4.3): a
bell-shaped speed profile whose peak lies half way, so the extent is about
twice the distance covered when the speed peaked; a reach-to-grasp skews the
profile the other way, with a long low-velocity phase (Jeannerod 1984), which
puts the peak earlier, so twice that distance is a lower bound more than an
estimate. Under a change of tempo t -> s t the distances are unchanged and
the speeds only scale, so the distance at the peak, unlike the speed, is the
same for a slow and a fast person. Written here rather than taken from a library: nothing packages a
deep-sets classifier with these streaming hand features.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from tradedctl.intent.hand import FRAME_RATE, HandArrays, HandFrame, LeapMapping, stack_frames

SMOOTH = 9                   # frames averaged for every quantity (50 ms)
LAGS = (30, 90, 180)         # frames: 1/6, 1/2, 1 s
REF_FRAMES = 18              # the reference: mean of the episode's first 0.1 s
HISTORY = max(LAGS) + SMOOTH  # frames a streaming featurizer keeps
MAG = 10.0                   # 1/m, scale of displacements
SOFT = (0.01, 0.004, 0.008)  # m, softening of the cosines (since the reference, 1/6 s, 1/2 s)
AIMS = np.array([[0.0, 0.0, 0.08], [0.0, -0.06, 0.04]])   # m, base: above / right of the object origin
N_HAND = 3 * 4 + 1 + 3 * 4 + 2
N_OBJECT = 4 + 4 + 2 * 3 + 4
#: Version of the feature definition (a cache key: features cached before a change are not reused).
FEATURES_VERSION = 2


def _smoothed(x):
    """Causal 9-frame means of x (T, k) (fewer at the start)."""
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), x]), axis=0)
    idx = np.arange(len(x))
    lo = np.maximum(idx + 1 - SMOOTH, 0)
    return (c[idx + 1] - c[lo]) / (idx + 1 - lo)[:, None]


def _cos(d, a, soft):
    """cos between displacements d (T, 3) and aim vectors a (T, N, 2, 3), softened by |d|."""
    dn = np.linalg.norm(d, axis=-1)
    return (a * d[:, None, None, :]).sum(-1) / ((dn[:, None, None] + soft) * (np.linalg.norm(a, axis=-1) + 1e-6))


def window_features(palm, normal, direction, grab, objects, ref):
    """Features of frames (T,) of one episode -> hand (T, N_HAND), objects (T, N, N_OBJECT).

    ``palm``/``normal``/``direction`` (T, 3) in the base frame, ``grab`` (T,),
    ``objects`` (N, 3) base frame; ``ref`` (T, 10): the reference (palm, normal,
    direction, grab) in force at each frame. Row t reads rows max(0, t - HISTORY + 1)..t only.
    """
    S = _smoothed(np.column_stack([palm, normal, direction, grab]))
    idx = np.arange(len(S))
    return _features(S, [S[np.maximum(idx - lag, 0)] for lag in LAGS], ref, objects)


def _features(S, S_lags, ref, objects):
    """The features of smoothed rows S (T, 10), their lagged rows (one (T, 10) per lag)
    and the reference ``ref`` (T, 10)."""
    p, n, d, g = S[:, :3], S[:, 3:6], S[:, 6:9], S[:, 9:10]
    rp, rn, rd, rg = ref[:, :3], ref[:, 3:6], ref[:, 6:9], ref[:, 9:10]
    disp = [p - rp] + [p - L[:, :3] for L in S_lags]
    hand = np.column_stack([MAG * x for x in disp] + [MAG * np.linalg.norm(disp[-1], axis=1, keepdims=True),
                                                      n, d, n - rn, d - rd, g, g - rg]).astype(np.float32)
    obj = np.asarray(objects, dtype=float).reshape(-1, 3)
    r = obj[None] - p[:, None]                                 # (T, N, 3) palm -> object
    q = obj[None] - rp[:, None]                                # reference -> object
    aim_r = r[:, :, None, :] + AIMS                            # (T, N, 2, 3)
    aim_q = q[:, :, None, :] + AIMS
    cos = [_cos(disp[0], aim_q, SOFT[0]), _cos(disp[1], aim_r, SOFT[1]), _cos(disp[2], aim_r, SOFT[2])]
    rn = np.linalg.norm(r, axis=-1)
    closing = []
    for L, soft in zip(S_lags[:2], SOFT[1:]):
        moved = np.linalg.norm(p - L[:, :3], axis=-1)[:, None]
        closing.append(((np.linalg.norm(obj[None] - L[:, None, :3], axis=-1) - rn) / (moved + soft))[..., None])
    qq = np.maximum((q * q).sum(-1), 1e-6)
    prog = (disp[0][:, None, :] * q).sum(-1) / qq                                # (T, N)
    off = np.linalg.norm(disp[0][:, None, :] - prog[..., None] * q, axis=-1)
    feats = np.concatenate([MAG * r, MAG * rn[..., None],
                            MAG * q, MAG * np.linalg.norm(q, axis=-1, keepdims=True)] + cos + closing
                           + [np.clip(prog, -1.0, 2.0)[..., None], MAG * off[..., None]], axis=-1)
    return hand, feats.astype(np.float32)


#: Columns of the hand features: the smoothed palm normal (base), the smoothed grab strength.
COL_NORMAL, COL_GRAB = slice(13, 16), 25
#: Direction evidence (physical, not fitted to data): the palm's roll (the Leap SDK's,
#: atan2(n_x, -n_y) in the Leap frame) at least SIDE = 45 deg, halfway between palm down (top)
#: and palm sideways (right), for right; below it for top, where the hand must also be
#: closing (grab >= CLOSING, about a third closed) OR be over the object: the palm within
#: OVER = 4.5 cm of the object's vertical axis, horizontally. A right grab point lies 3.5 cm
#: plus half the object's footprint beside the axis, at least 5.5 cm (the cube's); OVER keeps
#: 1 cm from that. So a hand that does not close (or closes only at the end) still shows a top grab.
SIDE, CLOSING, OVER = np.pi / 4, 0.35, 0.045


def palm_roll(hand) -> np.ndarray:
    """|roll| (rad) of the smoothed palm normal of hand features (T, N_HAND)."""
    n = np.atleast_2d(hand)[:, COL_NORMAL]
    return np.abs(np.arctan2(-n[:, 1], -n[:, 2]))      # Leap x = -base y, Leap y = base z


def direction_evidence(hand, direction, over=None) -> np.ndarray:
    """Per frame: does the hand show ``direction`` (an index of DIRECTIONS, per frame
    or one)? ``hand``: hand features (T, N_HAND) (or one row); ``over``: per frame,
    is the palm over the object (None: never)."""
    h = np.atleast_2d(hand)
    roll, g = palm_roll(h), h[:, COL_GRAB]
    top = (g >= CLOSING) if over is None else (g >= CLOSING) | np.asarray(over, bool)
    return np.where(np.asarray(direction) == 1, roll >= SIDE, (roll < SIDE) & top)


#: Approach evidence: the palm has covered at least this share of the way from where it
#: rested to the predicted object's origin, in 3-D or horizontally (either). A third, not
#: more: the grab point of a tall object lies up to ~0.23 m above its origin, so the palm
#: never gets near the origin (first tried: a half, which left 5 % of the validation
#: reaches undecided). Horizontally too (session 4): a top grasp of a tall object (jug,
#: teapot) that stood less than ~0.33 m from where the palm rested never covered a third
#: of the 3-D way, the palm stopping 0.18-0.26 m above the origin, and left the reach
#: undecided to the end (10 of 14 undecided Normal reaches of an A-trained model on 72
#: extra family-B validation persons; with the horizontal share 99.7 % decided, was 98.8 %).
APPROACH = 1.0 / 3.0


#: Heading evidence: while the palm is still in transport (it moved at least STILL = 3 cm,
#: base frame, over the last 1/2 s: 6 cm/s, a tenth of a slow reach's peak speed), the goal's
#: object must be one the palm is heading for: its heading score (the larger of the 1/2 s
#: displacement's cosines to the object's two aim points, above and beside it) at most
#: HEADING_MARGIN = 0.1 below the best object's. Why: a model trained on one family of users
#: took the object nearest to the palm mid-transport for the target while the palm was
#: still heading for another one (the cosines 0.7-0.9 against 0.0-0.5; session 3, the
#: B-trained model on family A's validation persons). Where the hand is going is the
#: physical evidence of the object; a hand that has stopped says nothing by its heading.
#: Over 1/2 s, not 1/6 s: the Noisy user's 1 cm per-frame jitter leaves ~8 mm in a 1/6 s
#: displacement of 50 ms means, as much as a slow hand's motion (first tried: 1 cm over
#: 1/6 s, which held half the Noisy validation reaches of the training family undecided).
STILL, HEADING_MARGIN = 0.03, 0.1
COL_COS_REST = slice(8, 10)     # per-object features: cosines of the displacement since the reference to the aims
COL_COS_SIXTH = slice(10, 12)   # per-object features: cosines of the 1/6 s displacement to the aims
COL_COS_LAG = slice(12, 14)     # per-object features: cosines of the 1/2 s displacement to the aims
COL_DISP_LAG = slice(6, 9)      # hand features: the palm's 1/2 s displacement (x MAG)


def heading_evidence(hand, objects, obj) -> np.ndarray:
    """Per frame: is the palm at rest, or heading for object ``obj`` (see :data:`STILL`)?"""
    h, o = np.atleast_2d(hand), np.asarray(objects)
    if o.ndim == 2:
        o = o[None]
    rows = np.arange(len(o))
    score = o[..., COL_COS_LAG].max(-1)                                     # (T, N)
    idx = np.broadcast_to(np.asarray(obj), rows.shape)
    still = np.linalg.norm(h[:, COL_DISP_LAG], axis=-1) < MAG * STILL
    return still | (score[rows, idx] >= score.max(-1) - HEADING_MARGIN)


#: Top evidence from the palm's height (session 5). Some people close the hand in the homing
#: stroke, before a late palm turn has begun: a right reach then shows a closing hand, palm
#: down, near the object, and the rule committed to ``top`` 0.1-0.4 s before the palm turned
#: (an A-trained model on family-B users: 16 of 1152 Normal validation reaches decided with
#: the wrong direction, every one a right reach; 2 of 72 in-process Table III picks on
#: development seeds 100-111 and 200-211). Where the palm is tells them apart: a top grab
#: point is 3 cm above the object's top, a right one beside it at 0.55 of its height h
#: (``layout.Layout.grab_point``). So while the reach goes on, ``top`` needs the palm above
#: the object's top by half that clearance, TOP_HEIGHT = (1, 1.5 cm): h + 1.5 cm above the
#: origin (first tried: midway between the two grab heights, 0.775 h + 1.5 cm, which let a
#: right reach of the 4 cm sphere through with the palm 5 cm up, still descending from its
#: pre-grasp point). Lower than that (a Biased user's offset; a palm that did not go all the
#: way up), ``top`` waits for a hand whose reach is over: the palm stopped (:data:`STILL`) and
#: the grab settled (changed by less than SETTLE_GRAB = 0.05 over the last SETTLE_ROWS = 30
#: frames, 1/6 s). The height alone left 4 % of the Biased validation reaches undecided; with
#: the finished reach, none more (validation, A-trained model on family B: wrong-direction
#: goals 16 / 10 / 17 -> 6 / 4 / 7 of 1152 Normal / Noisy / Biased, decided unchanged).
TOP_HEIGHT, SETTLE_GRAB, SETTLE_ROWS = (1.0, 0.015), 0.05, 30


def object_heights(names) -> np.ndarray:
    """(N,) catalogue heights (m) of the objects ``names``; NaN for a name the catalogue
    does not know (no height test for it)."""
    from tradedctl.scene import catalogue
    return np.array([catalogue.CATALOGUE[n].extents[2] if n in catalogue.CATALOGUE else np.nan
                     for n in names], dtype=float)


def lagged_grab(hand) -> np.ndarray:
    """(T,) the smoothed grab SETTLE_ROWS rows before each row of a sequence's hand features
    (the first row's before the sequence has that many), as :meth:`SetFeaturizer.grab_before`."""
    h = np.atleast_2d(hand)
    return h[np.maximum(np.arange(len(h)) - SETTLE_ROWS, 0), COL_GRAB]


def _height_and_finish(hand, o, idx, heights, grab_before):
    """Per frame: (the palm is high enough for a top grab of object ``idx``, the reach is
    finished: the palm stopped and the grab settled); see :data:`TOP_HEIGHT`. A NaN
    height counts as high (no height test)."""
    h = np.atleast_2d(hand)
    rows = np.arange(len(o))
    hz = np.asarray(heights, dtype=float)[idx]
    above = -o[rows, idx, 2] / MAG                            # the palm's height above the origin
    high = ~(above < TOP_HEIGHT[0] * hz + TOP_HEIGHT[1])     # NaN height: no test
    g_before = lagged_grab(h) if grab_before is None else np.asarray(grab_before, dtype=float).reshape(-1)
    still = np.linalg.norm(h[:, COL_DISP_LAG], axis=-1) < MAG * STILL
    settled = np.abs(h[:, COL_GRAB] - g_before) < SETTLE_GRAB
    return high, still & settled


def top_height_evidence(hand, objects, obj, heights, grab_before=None) -> np.ndarray:
    """Per frame: may the palm be at a top grab of object ``obj`` (see :data:`TOP_HEIGHT`)?
    ``heights``: (N,) object heights (:func:`object_heights`; None or NaN: no test);
    ``grab_before``: (T,) the grab SETTLE_ROWS rows earlier (None: from ``hand``'s own rows,
    a whole sequence)."""
    o = np.asarray(objects)
    if o.ndim == 2:
        o = o[None]
    if heights is None:
        return np.ones(len(o), bool)
    high, finished = _height_and_finish(hand, o, np.broadcast_to(np.asarray(obj), (len(o),)), heights, grab_before)
    return high | finished


#: Right evidence at a finished reach (session 6). Some people end a right grasp with the palm
#: rolled only 35-45 deg, under :data:`SIDE`: an A-trained model left 18 of 1920 family-B Noisy
#: validation reaches undecided, most of them right grasps held still at 36-44 deg to the end.
#: So once the reach is over (the palm stopped and the grab settled, as for :data:`TOP_HEIGHT`),
#: with the hand closed (grab >= CLOSING) and the palm NOT where a top grab is (below the
#: object's top + 1.5 cm; a name the catalogue does not know gets no relaxation), ``right`` is
#: shown from RIGHT_FINISHED = 35 deg of roll. Chosen on validation persons only (A-trained model
#: on family B, B-trained on family A): undecided 18 -> 12 of 1920 Noisy, 4 -> 1, 5 -> 1, 11 -> 6
#: of 1152 Normal / Noisy / Biased, with no more wrong goals (both right unchanged). Lowering SIDE
#: itself (session 5, 40 or 35 deg for every frame) decided earlier and more wrongly; without the
#: palm-height test a true top reach of a tall cup went right; without the closed hand, 2 more
#: wrong objects.
RIGHT_FINISHED = np.radians(35.0)


def goal_evidence(hand, objects, obj, direction, heading: bool = True, heights=None,
                  grab_before=None, net_obj=None) -> np.ndarray:
    """Per frame: does the hand show the goal (object index ``obj`` and ``direction``,
    per frame or one)? The direction as :func:`direction_evidence` (and, with ``heights``
    given: for ``top``, the palm's height or a finished reach, :func:`top_height_evidence`;
    for ``right``, also a finished reach, closed, below the top grab, with the palm rolled
    :data:`RIGHT_FINISHED`),
    the palm has covered :data:`APPROACH` of its way to that object (in 3-D or horizontally)
    and (``heading``) is heading for it or has stopped (:func:`heading_evidence`).
    ``objects``: object features (T, N, N_OBJECT); ``heights``: (N,) the objects' heights
    (:func:`object_heights`; None: no height test); ``grab_before``: see
    :func:`top_height_evidence` (the streaming predictor passes it); ``net_obj``: per frame,
    the object the network alone ranks first, where the goal geometry is mixed into the
    object probabilities (:func:`object_logits`): the goal's object must be it too (None: no
    test)."""
    o = np.asarray(objects)
    if o.ndim == 2:
        o = o[None]
    rows = np.arange(len(o))
    idx = np.broadcast_to(np.asarray(obj), rows.shape)
    left, whole = o[rows, idx, 3], o[rows, idx, 7]          # |palm -> object|, |rest -> object| (x MAG)
    left_h = np.linalg.norm(o[rows, idx, :2], axis=-1)       # the same, horizontally (base z is up)
    whole_h = np.linalg.norm(o[rows, idx, 4:6], axis=-1)
    over = left_h <= MAG * OVER
    approached = (left <= (1 - APPROACH) * whole) | (left_h <= (1 - APPROACH) * whole_h)
    ok = direction_evidence(hand, direction, over)
    if heights is not None:
        high, finished = _height_and_finish(hand, o, idx, heights, grab_before)
        right = np.asarray(direction) == 1
        h = np.atleast_2d(hand)
        late_right = right & finished & ~high & (h[:, COL_GRAB] >= CLOSING) & (palm_roll(h) >= RIGHT_FINISHED)
        ok = (ok & (right | high | finished)) | late_right
    ok &= approached
    if net_obj is not None:
        ok &= np.asarray(net_obj) == idx
    return ok & heading_evidence(hand, o, idx) if heading else ok


#: Goal geometry (session 6): a per-object term, the same for every family of users, added to
#: the network's object logits. After Dragan & Srinivasa's MaxEnt goal posterior (RSS 2012):
#: P(G | path S->U) is proportional to exp(-C(S->U) - V_G(U)) / exp(-V_G(S)), V_G the
#: straight-line distance to G; the path length C is common to every goal and cancels across
#: them, leaving the progress d(S, G) - d(U, G). Here it is the share of the way covered,
#: (d(S, G) - d(U, G)) / (d(S, G) + 5 cm), toward the nearer of the object's two grab points
#: (the catalogue's: 3 cm above its top, or beside it at 0.55 of its height,
#: :func:`grab_offsets`), with the palm's heading toward the object since the reference and
#: over the last 1/2 s (the cosines of the per-object features). The network learns from its
#: training family how a reach unfolds (which sub-movement heads where, when the palm turns),
#: which does not carry over to other people; where the hand has got to and where it is
#: heading does. The mixing is ``net_scale * logits + weights . terms``, fitted (NLL of the
#: object over the moving part) on the training family's validation persons only
#: (:func:`tradedctl.intent.calibration.fit_geometry`). With it, a goal also needs the
#: network's own first object to be the goal's (``goal_evidence(net_obj=...)``): mixed alone,
#: the rule (chosen on the training family, where the mixing made every goal right) committed
#: earlier and more wrongly on the other family's validation persons (A-trained model, 72
#: family-B Normal persons: both right 98.4 -> 97.6 %; with the agreement 98.1 %). Tried:
#: the fixed aim points of the features (:data:`AIMS`) instead of the catalogue's grab points
#: (per-frame 89.2 % instead of 90.6 %, both right 96.5 %: a tall object's grab points are
#: far from them), the unnormalised progress (87.6 %), the headings alone (87.7 %).
#:
#: Session 7: a fourth term, the palm's heading toward the object over the last 1/6 s (the
#: cosine of the features' 1/6 s displacement to its aim points), mixed jointly with the
#: others as before (the same fit, on the training family's validation persons). Family B's
#: transport heads for a pre-grasp point and then turns toward the object; the recent heading
#: shows that turn before the 1/2 s one does. Validation persons of the other family (user
#: seeds 3225-3296, 72 a kind, 1152 reaches each), per-frame object over the moving part,
#: 3 terms -> 4: A-trained model on B Normal / Noisy / Biased 90.6 / 89.9 / 89.2 -> 90.9 /
#: 90.0 / 89.6 %, B-trained on A 88.7 / 87.7 / 86.9 -> 89.5 / 87.9 / 87.7 %; both right
#: unchanged or up (98.1 / 98.4 / 97.0 -> 98.3 / 98.5 / 97.0 %, B on A unchanged), decided
#: unchanged; with 5 objects (24 persons a family, seeds 3601-3624) 80.8 -> 81.2 % and
#: 79.9 -> 80.7 %, both right 95.2 -> 95.6 % and 99.4 -> 99.6 %. Tried there and not taken
#: (``logs/s7``): a sticky-HMM filter over the goal object on these probabilities,
#: p_t ~ ((1 - eps) p_{t-1} + eps / N) exp(beta z_t), whose (eps, beta) fitted by NLL on the
#: training family's validation came out the identity (eps = 1, beta = 1: no filtering) for
#: both models; with filtering the per-frame accuracy fell (0.3, 0.3: 88.7 -> 88.5 %): the
#: windowed features already carry 1 s of the past, and the network's errors last as long as
#: the part of the reach that misleads it, so accumulating them does not average them out.
#: A product of experts (the geometry fitted alone, added to the temperature-scaled logits):
#: +1.2 for the B-trained model but +0.1 for the A-trained one; more terms (the closing shares,
#: the distance ratio): within 0.3 of these.
GEOMETRY_TERMS_S7 = ("progress", "heading_rest", "heading_half", "heading_sixth")
#: Session 8: more per-object terms for :func:`goal_geometry` (the inputs of a model trained
#: with geometry inputs, :class:`IntentSet` ``geometry_inputs``, or the mixing): the palm's
#: heading since the reference / over the last 1/2 s / 1/6 s toward the best of the object's
#: approach points (:data:`APPROACH_OUT`), and the distance (x MAG) of the palm now / of the
#: reference to the nearer grab point. These need the hand features (``hand``).
APPROACH_TERMS = ("approach_rest", "approach_half", "approach_sixth", "grab_distance", "grab_distance_rest")
#: Approach points of an object, relative to its grab points (base frame, m): a person who will
#: grasp from above or from the right heads first for a pre-grasp point a few cm out of the grab
#: point (family B: 3-6 cm; Jeannerod's transport then homing), or straight for it (family A).
#: An approach heading is the best cosine over the object's origin, its two grab points and
#: these two pre-grasp points (above the top grab point; at the right one's side, a little up).
APPROACH_OUT = np.array([[0.0, 0.0, 0.045], [0.0, -0.045, 0.02]])
#: The hand-feature column (x MAG) of the palm's displacement over the last 1/6 s.
COL_DISP_SIXTH = slice(3, 6)
#: Every term :func:`goal_geometry` knows but the reach terms (:data:`REACH_TERMS`, defined below).
KNOWN_TERMS = GEOMETRY_TERMS_S7 + APPROACH_TERMS
#: The terms a calibration mixes (session 8): the progress and the three headings, each toward
#: the best of the object's approach points instead of the features' two fixed aim points.
#: Chosen on the training family's validation persons (fit on every second one, scored on the
#: others: NLL of the object over the moving part), the other family's validation persons
#: beside (``logs/s8/appx.py``; per-frame object, moving part):
#: A-trained model: NLL 0.2865 -> 0.2806, 88.2 -> 88.6 % (family B's 72 Normal / Biased
#: persons: 90.9 -> 91.2 / 89.5 -> 89.7 %); B-trained: NLL 0.2379 -> 0.2313, 89.6 -> 89.9 %
#: (family A's: 89.5 -> 89.6 / 88.0 -> 88.2 %). Also tried there, not taken (within 0.1 or
#: worse on the other family): all seven headings together, the end point extrapolated along
#: the 1/6 s heading at the current speed (0.15-0.6 s ahead), its distance to the approach
#: points as a term, and a penalty on objects nearer than twice the distance covered while the
#: hand still accelerates (a bell-shaped speed profile peaks half way).
GEOMETRY_TERMS = ("progress", "approach_rest", "approach_half", "approach_sixth")
#: Session 9: the reach's extent, tempo-invariant (see the module docstring: minimum jerk, Flash &
#: Hogan 1985). A model trained on one family of users took, on the other family's slower reaches, a
#: nearer object for the goal a third of the way out: it reads the hand's speed, and family A's hand
#: moves about half as fast as family B's at the same share of the way. Distances and ratios of
#: speeds do not depend on the tempo: :func:`reach_state` keeps, causally over the sequence's hand
#: features, the running peak v_peak of the palm's speed v (its 1/6 s displacement,
#: :data:`COL_DISP_SIXTH`). Once the speed has fallen to REACH_PAST_PEAK of a peak of at least
#: REACH_VMIN with the palm at least REACH_XMIN out (a still or drifting hand, a 1-2 cm false start
#: shows none), the reach is past its peak, and from then on its extent is estimated from the
#: minimum-jerk phase that has that share of the peak speed: E = x / s(tau) (2 x at the peak, x where
#: the hand stops; x where the speed was measured, :func:`_reach_estimate`). A ratio of speeds, not
#: a time: the same at any tempo (but for the fixed 1/6 s over which the speed is measured); the
#: phase is read from the speed's share, not from where the peak was, so a noisy, flat peak moves
#: it little (first tried: twice the way covered at the speed's arg-max, 5-7 % short on a
#: minimum-jerk reach with 1 mm jitter). Before the peak the extent is unknown (NaN) and the term
#: is 0 for every object (no evidence: a hand a third of the way to a far object is also a third of
#: the way to a nearer one).
#: A later sub-movement that speeds up again reads as an earlier phase (E nearer 2 x). The term is
#: -min_k log(E / d_k)^2 over the distances d_k from the reference to the object's grab and
#: pre-grasp points (:data:`APPROACH_OUT`): a Gaussian in the log of the extent, the same width for
#: a near and a far object. It needs ``reach`` (the state per frame) in :func:`goal_geometry`; a
#: model whose metadata do not name it ignores it. Not a network input (:class:`IntentSet` rejects
#: it): the state is not in the features. Not used by a shipped model: mixed by the calibration
#: (:func:`tradedctl.intent.train_set.calibrate`, the training family's validation persons) into
#: the s8b cross-family models, its weight came out 0.03 (B) and -0.07 (A) and no figure moved by
#: more than 0.1 point, there or on the other family's validation persons; as a network input
#: (scratch, ``logs/s9``) it lost a Biased goal in 48 on the training family with either of two
#: seeds. Why: on the other family the B-trained model errs while the palm is 0.15-0.55 of the way
#: out, mostly before its speed peaks (the extent unknown), and where it is known it favours the
#: true object over the model's wrong one in only 26-40 % of those frames (README, Grasp intent).
REACH_TERMS = ("extent",)
REACH_VMIN, REACH_XMIN, REACH_PAST_PEAK = 0.12, 0.04, 0.9     # m/s, m, share of the peak speed
#: Columns of :func:`reach_state`: the extent estimate E (m; NaN: unknown yet), the speed's share of its peak.
REACH_STATE = 2
#: The terms of a model calibrated before session 7 (metadata without ``heading_sixth``).
GEOMETRY_TERMS_S6 = GEOMETRY_TERMS_S7[:3]
KNOWN_TERMS = KNOWN_TERMS + REACH_TERMS
#: The heading terms' per-object feature columns.
_HEADING_COLUMNS = {"heading_rest": COL_COS_REST, "heading_sixth": COL_COS_SIXTH, "heading_half": COL_COS_LAG}


def grab_offsets(names) -> np.ndarray:
    """(N, 2, 3) the nominal grab points of the objects ``names`` relative to their origins,
    top and right (:func:`tradedctl.intent.layout.grab_offset`); :data:`AIMS` for a name the
    catalogue does not know."""
    from tradedctl.intent.layout import grab_offset
    from tradedctl.scene import catalogue
    out = np.repeat(AIMS[None], len(names), axis=0).astype(float)
    for i, n in enumerate(names):
        if n in catalogue.CATALOGUE:
            out[i] = [grab_offset(n, "top"), grab_offset(n, "right")]
    return out


def _reach_kinematics(hand):
    """Per row of hand features (T, N_HAND): the distance from the reference, the same at the middle of
    the last 1/6 s (where the speed is measured: a slow reach does not read it later than a fast one),
    and the speed over the last 1/6 s (m, m, m/s). Elementwise only, so a single row gives the same
    numbers as a sequence's."""
    h = np.asarray(hand, dtype=np.float64)
    d, d6 = h[:, 0:3] / MAG, h[:, COL_DISP_SIXTH] / MAG

    def norm(a):
        return np.sqrt(a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1] + a[:, 2] * a[:, 2])
    return norm(d), norm(d - 0.5 * d6), norm(d6) * (FRAME_RATE / LAGS[0])


def _past_peak(x, v, v_peak):
    """Per row: has the reach's speed peaked here (see :data:`REACH_TERMS`)?"""
    return (v_peak >= REACH_VMIN) & (x >= REACH_XMIN) & (v <= REACH_PAST_PEAK * v_peak)


def _reach_estimate(x, mid, v, v_peak, known):
    """The state columns (E, v / v_peak) of :func:`reach_state`: the minimum-jerk phase tau >= 1/2 whose
    speed is v / v_peak of the peak's (16 tau^2 (1 - tau)^2 = v / v_peak), and E = mid / s(tau) (``mid``:
    the distance where the speed was measured), s the minimum-jerk share of the way (10 tau^3 -
    15 tau^4 + 6 tau^5): 2 mid at the peak, x where the hand stops, never less than x."""
    rho = np.clip(v / np.maximum(v_peak, 1e-9), 0.0, 1.0)
    tau = 0.5 * (1.0 + np.sqrt(1.0 - np.sqrt(rho)))
    share = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    return np.stack([np.where(known, np.maximum(mid / share, x), np.nan), rho], -1)


def reach_state(hand) -> np.ndarray:
    """(T, REACH_STATE) the reach state (see :data:`REACH_TERMS`) of a whole sequence's hand features
    (T, N_HAND), rows in order from its first frame; row t reads rows 0..t only, as
    :class:`ReachTracker` fed the same rows one at a time."""
    x, mid, v = _reach_kinematics(np.atleast_2d(hand))
    if not len(x):
        return np.zeros((0, REACH_STATE))
    v_peak = np.maximum.accumulate(v)
    return _reach_estimate(x, mid, v, v_peak, np.logical_or.accumulate(_past_peak(x, v, v_peak)))


class ReachTracker:
    """Streaming :func:`reach_state`: one row of hand features at a time, the same numbers."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.v_peak, self.known = -np.inf, False

    def update(self, hand_row) -> np.ndarray:
        """(REACH_STATE,) the state after one more row of hand features (N_HAND,)."""
        x, mid, v = _reach_kinematics(np.asarray(hand_row).reshape(1, -1))
        self.v_peak = max(self.v_peak, float(v[0]))
        vp = np.array([self.v_peak])
        self.known = self.known or bool(_past_peak(x, v, vp)[0])
        return _reach_estimate(x, mid, v, vp, np.array([self.known]))[0]


def _approach_cos(d, pts, soft):
    """The best softened cosine of displacements d (..., N or 1, 3) toward points pts (..., N, K, 3)."""
    dn = np.linalg.norm(d, axis=-1)[..., None]
    return ((pts * d[..., None, :]).sum(-1) / ((dn + soft) * (np.linalg.norm(pts, axis=-1) + 1e-6))).max(-1)


def goal_geometry(objects, offsets=None, terms=GEOMETRY_TERMS, hand=None, reach=None) -> np.ndarray:
    """(..., N, len(terms)) the geometry ``terms`` (of :data:`KNOWN_TERMS`) of object features
    (..., N, N_OBJECT): computed from the features alone, so streaming and batch give the same
    numbers. ``offsets``: (..., N, 2, 3) or (N, 2, 3) the objects' grab points
    (:func:`grab_offsets`; None: :data:`AIMS`); ``hand``: the hand features (..., N_HAND) of the
    same frames (the objects' leading shape, without N; needed by the approach headings over
    1/2 s and 1/6 s); ``reach``: the reach state (..., REACH_STATE) of the same frames
    (:func:`reach_state` of the whole sequence, or :class:`ReachTracker`; needed by
    :data:`REACH_TERMS`)."""
    o = np.asarray(objects, dtype=np.float64)
    r, q = o[..., 0:3] / MAG, o[..., 4:7] / MAG                 # palm -> object, reference -> object (m)
    aims = np.broadcast_to(AIMS, o.shape[:-1] + (2, 3)) if offsets is None else \
        np.broadcast_to(np.asarray(offsets, float), o.shape[:-1] + (2, 3))
    pts = None
    out = []
    for name in terms:
        if name == "progress":
            share = []
            for k in range(2):
                start = np.linalg.norm(q + aims[..., k, :], axis=-1)
                share.append((start - np.linalg.norm(r + aims[..., k, :], axis=-1)) / (start + 0.05))
            out.append(np.maximum(*share))
        elif name in _HEADING_COLUMNS:        # the palm's heading toward the nearer aim point
            out.append(o[..., _HEADING_COLUMNS[name]].max(-1))
        elif name in APPROACH_TERMS:
            if pts is None:                   # origin, grab points, pre-grasp points (..., N, 5, 3)
                pts = np.concatenate([np.zeros(aims.shape[:-2] + (1, 3)), aims, aims + APPROACH_OUT], -2)
            if name == "approach_rest":       # the displacement since the reference: q - r (per object)
                out.append(_approach_cos(q - r, q[..., None, :] + pts, SOFT[0]))
            elif name in ("approach_half", "approach_sixth"):
                if hand is None:
                    raise ValueError(f"geometry term {name!r} needs the hand features")
                h = np.asarray(hand, dtype=np.float64)
                cols, soft = (COL_DISP_LAG, SOFT[2]) if name == "approach_half" else (COL_DISP_SIXTH, SOFT[1])
                out.append(_approach_cos(h[..., None, cols] / MAG, r[..., None, :] + pts, soft))
            else:
                base = r if name == "grab_distance" else q
                out.append(MAG * np.linalg.norm(base[..., None, :] + aims, axis=-1).min(-1))
        elif name == "extent":
            if reach is None:
                raise ValueError(f"geometry term {name!r} needs the reach state (setmodel.reach_state)")
            E = np.asarray(reach, dtype=np.float64)[..., 0]
            d = np.linalg.norm(q[..., None, :] + np.concatenate([aims, aims + APPROACH_OUT], -2), axis=-1)
            known = np.isfinite(E)[..., None]
            u = np.log(np.where(known, E[..., None], 1.0)[..., None] / np.maximum(d, 1e-3))   # (..., N, 4)
            out.append(np.where(known, -(u * u).min(-1), 0.0))
        else:
            raise ValueError(f"unknown geometry term {name!r}; known: {KNOWN_TERMS}")
    return np.stack(out, -1)


def needs_reach(geometry) -> bool:
    """Does the goal-geometry mixing ``geometry`` (a model's metadata, or None) read the reach state?"""
    return bool(geometry) and bool(set(geometry.get("terms", ())) & set(REACH_TERMS))


def object_logits(lo, objects, T_object: float = 1.0, geometry=None, offsets=None, hand=None,
                  reach=None) -> np.ndarray:
    """Calibrated object logits (..., N) from the network's ``lo`` (..., N): ``lo / T_object``,
    or with ``geometry`` (the model's metadata: ``terms`` (default :data:`GEOMETRY_TERMS_S6`),
    ``net_scale``, ``weights`` of the terms) ``net_scale * lo + weights . goal_geometry(objects,
    offsets, terms, hand, reach)``."""
    lo = np.asarray(lo, dtype=np.float64)
    if not geometry:
        return lo / T_object
    terms = tuple(geometry.get("terms", GEOMETRY_TERMS_S6))
    if not set(terms) <= set(KNOWN_TERMS) or len(terms) != len(geometry["weights"]):
        raise ValueError(f"geometry terms {terms} must be of {KNOWN_TERMS}, one weight each")
    return float(geometry["net_scale"]) * lo + goal_geometry(objects, offsets, terms, hand, reach) @ np.asarray(
        geometry["weights"], float)


def _base_arrays(arr: HandArrays, mapping: LeapMapping):
    return (mapping.to_base(arr.palm), LeapMapping.vector_to_base(arr.normal),
            LeapMapping.vector_to_base(arr.direction), arr.grab.astype(float))


def running_reference(palm, normal, direction, grab):
    """(T, 10) reference in force at each frame: running mean of the first REF_FRAMES."""
    X = np.column_stack([palm, normal, direction, grab])
    c = np.cumsum(X[:REF_FRAMES], axis=0) / np.arange(1, min(len(X), REF_FRAMES) + 1)[:, None]
    if len(X) > REF_FRAMES:
        c = np.concatenate([c, np.repeat(c[-1:], len(X) - REF_FRAMES, axis=0)])
    return c


def sequence_features(hand, objects, mapping: LeapMapping):
    """Batch features of one episode's present frames (HandArrays or a list of
    HandFrame) -> hand (T, N_HAND), objects (T, N, N_OBJECT)."""
    arr = hand if isinstance(hand, HandArrays) else stack_frames(hand)
    pb, nb, db, gb = _base_arrays(arr, mapping)
    return window_features(pb, nb, db, gb, objects, running_reference(pb, nb, db, gb))


class SetFeaturizer:
    """Streaming :func:`sequence_features`: one frame at a time, the same numbers."""

    def __init__(self, mapping: LeapMapping):
        self.mapping = mapping
        self.reset()

    def reset(self):
        self.buf = np.zeros((0, 10))
        self.ref_sum, self.ref_n = np.zeros(10), 0
        self._reach = ReachTracker()
        self.reach = np.full(REACH_STATE, np.nan)    # the reach state after the last step()

    @property
    def travel(self) -> float:
        """m (base frame): the smoothed palm's distance from the reference now."""
        if not len(self.buf):
            return 0.0
        p = self.buf[-SMOOTH:, :3].mean(0)
        return float(np.linalg.norm(p - self.ref_sum[:3] / max(self.ref_n, 1)))

    def step(self, frame: HandFrame, objects):
        """Features (hand (N_HAND,), objects (N, N_OBJECT)) of one more present frame; also
        updates :attr:`reach` (:func:`reach_state`'s row of that frame)."""
        self.push(frame)
        h, o = self.features(objects)
        self.reach = self._reach.update(h)
        return h, o

    def push(self, frame: HandFrame):
        arr = stack_frames([frame])
        row = np.column_stack(_base_arrays(arr, self.mapping))[0]
        self.buf = np.concatenate([self.buf, row[None]])[-HISTORY:]
        if self.ref_n < REF_FRAMES:
            self.ref_sum, self.ref_n = self.ref_sum + row, self.ref_n + 1

    def grab_before(self) -> float:
        """The smoothed grab SETTLE_ROWS present frames before the last one pushed (the
        row :func:`lagged_grab` gives in batch)."""
        b = self.buf
        i = max(len(b) - 1 - SETTLE_ROWS, 0)
        return float(np.float32(b[max(0, i + 1 - SMOOTH):i + 1, 9].mean()))

    def features(self, objects):
        """Features of the last frame pushed, for these objects (only the last rows are
        computed; the same numbers as :func:`window_features`' last row)."""
        b, last = self.buf, len(self.buf) - 1

        def smoothed(i):
            return b[max(0, i + 1 - SMOOTH):i + 1].mean(0)[None]
        h, o = _features(smoothed(last), [smoothed(max(last - lag, 0)) for lag in LAGS],
                         (self.ref_sum / self.ref_n)[None], objects)
        return h[0], o[0]


def travel_of(palm_base, ref) -> np.ndarray:
    """Per-frame travel (m) of batch arrays, as :attr:`SetFeaturizer.travel`."""
    return np.linalg.norm(_smoothed(palm_base) - ref[:, :3], axis=1)


#: Hand-feature columns of the palm's posture (normal, direction and their change since the
#: reference). ``object_hand="transport"`` keeps them out of the object head.
COL_POSTURE = slice(13, 25)
#: Hand-feature columns of the palm's lagged displacements (1/6, 1/2, 1 s) and the 1 s one's length:
#: its speed. ``object_hand="no_speed"`` keeps them out of the object head (session 8b).
COL_SPEED = slice(3, 13)
OBJECT_HAND = ("all", "transport", "no_speed")


class IntentSet(nn.Module):
    """Shared per-object scorer with deep-sets context + a direction head.

    ``object_hand``: what of the hand the object scorer reads. ``"all"`` (the
    default, and the committed model): every hand feature. ``"transport"``: the
    palm's displacements and the grab only, not its posture (:data:`COL_POSTURE`);
    the direction head still reads all of them. ``"no_speed"`` (session 8b): every hand
    feature but the palm's lagged displacements (:data:`COL_SPEED`), so the object scorer
    cannot read the hand's speed (family A reaches about half as fast as family B). The idea: when the palm turns is
    a per-person habit (early with the transport, Desmurget et al. 1996, or late,
    after it, Paulignan et al. 1991), not a property of the target; a B-trained
    scorer switched to a wrong object on family A's reaches near the moment the
    palm turned. Tried in session 3: it did not remove that switch (the
    transport-only scorer made it before the turn, toward the object nearest the
    palm; what removed it is the rule's heading evidence, :func:`heading_evidence`),
    and it was not better on the training family's validation persons by more
    than 1 point, so ``"all"`` stays the default.

    ``geometry_inputs`` (session 8): names of :func:`goal_geometry` terms appended to each
    object's features (computed inside :meth:`forward` from the features, the hand's and the
    objects' grab points ``offsets``), so the scorer learns from them rather than only having
    them mixed in after it; () (the default, and every model before session 8): none.

    ``dropout`` / ``input_noise`` (session 8b, training only, not saved: in eval mode they do
    nothing, so a model loads without them): dropout on the hand and object embeddings, and
    Gaussian noise (in normalised units) on the hand and object features.
    """
    kind = "set"

    def __init__(self, hidden: int = 64, object_hand: str = "all", geometry_inputs=(), dropout: float = 0.0,
                 input_noise: float = 0.0):
        super().__init__()
        self.dropout, self.input_noise = float(dropout), float(input_noise)
        if object_hand not in OBJECT_HAND:
            raise ValueError(f"unknown object_hand {object_hand!r}; known: {OBJECT_HAND}")
        self.geometry_inputs = tuple(geometry_inputs)
        if not set(self.geometry_inputs) <= set(KNOWN_TERMS) - set(REACH_TERMS):
            raise ValueError(f"unknown geometry inputs {self.geometry_inputs}; known: "
                             f"{tuple(t for t in KNOWN_TERMS if t not in REACH_TERMS)}")
        self.hidden, self.object_hand = hidden, object_hand
        n_obj = N_OBJECT + len(self.geometry_inputs)
        keep = np.ones(N_HAND, bool)
        if object_hand == "transport":
            keep[COL_POSTURE] = False
        elif object_hand == "no_speed":
            keep[COL_SPEED] = False
        self.register_buffer("obj_cols", torch.as_tensor(np.nonzero(keep)[0]), persistent=False)
        self.register_buffer("h_mean", torch.zeros(N_HAND))
        self.register_buffer("h_std", torch.ones(N_HAND))
        self.register_buffer("o_mean", torch.zeros(n_obj))
        self.register_buffer("o_std", torch.ones(n_obj))
        self.hand = nn.Sequential(nn.Linear(N_HAND, hidden), nn.ReLU())
        self.hand_obj = nn.Sequential(nn.Linear(int(keep.sum()), hidden), nn.ReLU()) \
            if object_hand != "all" else None
        self.phi = nn.Sequential(nn.Linear(n_obj + hidden, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                                 nn.ReLU())
        self.rho = nn.Sequential(nn.Linear(3 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.dir = nn.Sequential(nn.Linear(4 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, 2))

    def set_normalisation(self, h_mean, h_std, o_mean, o_std):
        for name, v in (("h_mean", h_mean), ("h_std", np.maximum(h_std, 1e-6)), ("o_mean", o_mean),
                        ("o_std", np.maximum(o_std, 1e-6))):
            getattr(self, name).copy_(torch.as_tensor(np.asarray(v), dtype=torch.float32))

    def with_geometry(self, h, o, offsets=None):
        """The object features the scorer reads: ``o`` (..., N, N_OBJECT) and, with
        ``geometry_inputs``, its :func:`goal_geometry` terms (``offsets``: the objects' grab
        points (N, 2, 3) or (..., N, 2, 3), None: :data:`AIMS`) appended."""
        if not self.geometry_inputs:
            return o
        g = goal_geometry(o.detach().cpu().numpy(), offsets, self.geometry_inputs, h.detach().cpu().numpy())
        return torch.cat([o, torch.as_tensor(g, dtype=o.dtype)], -1)

    def forward(self, h, o, mask=None, offsets=None):
        """h (..., N_HAND), o (..., N, N_OBJECT), mask (..., N) bool (True: a real object),
        ``offsets``: the objects' grab points (only read with ``geometry_inputs``, see
        :meth:`with_geometry`) -> object logits (..., N) (-inf where masked), direction logits (..., 2)."""
        o = self.with_geometry(h, o, offsets)
        if mask is None:
            mask = torch.ones(o.shape[:-1], dtype=torch.bool)
        hn = (h - self.h_mean) / self.h_std
        on = (o - self.o_mean) / self.o_std
        if self.training and self.input_noise > 0:
            hn = hn + self.input_noise * torch.randn_like(hn)
            on = on + self.input_noise * torch.randn_like(on)
        eh = self.hand(hn)
        eo = eh if self.hand_obj is None else self.hand_obj(hn[..., self.obj_cols])
        if self.dropout > 0:
            eh = nn.functional.dropout(eh, self.dropout, self.training)
            eo = eh if self.hand_obj is None else nn.functional.dropout(eo, self.dropout, self.training)
        N = o.shape[-2]
        e = self.phi(torch.cat([on, eo[..., None, :].expand(*eo.shape[:-1], N, -1)], -1))
        if self.dropout > 0:
            e = nn.functional.dropout(e, self.dropout, self.training)
        m = mask[..., None].to(e.dtype)
        mean = (e * m).sum(-2) / m.sum(-2).clamp(min=1.0)
        mx = torch.where(mask[..., None], e, torch.full_like(e, -1e4)).max(-2).values
        ctx = torch.cat([mean, mx], -1)
        lo = self.rho(torch.cat([e, ctx[..., None, :].expand(*ctx.shape[:-1], N, -1)], -1))[..., 0]
        lo = torch.where(mask, lo, torch.full_like(lo, -1e9))
        a = torch.softmax(lo, -1)[..., None]
        z = (a * e).sum(-2)
        ld = self.dir(torch.cat([eh, z, ctx], -1))
        return lo, ld


#: How :class:`IntentSetEnsemble` pools its members: ``logit``, the mean of their log-softmax
#: outputs (a geometric mean of the probabilities; under the softmax the same as the mean of
#: their logits), or ``prob``, the log of the mean of their probabilities.
POOLS = ("logit", "prob")


class IntentSetEnsemble(nn.Module):
    """K :class:`IntentSet` members of one architecture trained on the same data with
    different seeds (initial weights, frame phase and order; ``train_set --ensemble K``),
    pooled (:data:`POOLS`) into one pair of logits per frame, which the calibration then
    treats as one model's (temperatures, goal-geometry mixing and rule fitted to the pooled
    logits on the validation split). Session 9: the network learns the 16 training persons by
    heart within one pass (best at epoch 0), and averaging members of different seeds is the
    standard cure for that variance that does not depend on the generator of the users
    (Lakshminarayanan et al., 2017, deep ensembles). Written here rather than taken from a
    library: the members are this module's own ``IntentSet`` and the pooling is two lines.

    ``forward`` has :class:`IntentSet`'s signature and result, so the batch evaluation, the
    calibration and the streaming predictor take it unchanged; each member reads each frame
    alone (no recurrence), so streaming still equals batch, and each is order invariant, so
    the pool is too. Saved as one state dict (``members.<i>.<key>``) with ``ensemble`` in the
    metadata (:func:`tradedctl.intent.models.load`); metadata without it loads one IntentSet.
    """
    kind = "set"

    def __init__(self, members, pool: str = "logit"):
        super().__init__()
        if pool not in POOLS:
            raise ValueError(f"unknown pool {pool!r}; known: {POOLS}")
        members = list(members)
        if not members:
            raise ValueError("an ensemble needs at least one member")
        spec = {(m.hidden, m.object_hand, tuple(m.geometry_inputs)) for m in members}
        if len(spec) != 1:
            raise ValueError(f"ensemble members must share hidden, object_hand and geometry_inputs, got {spec}")
        self.members = nn.ModuleList(members)
        self.pool = pool

    @property
    def hidden(self):
        return self.members[0].hidden

    @property
    def object_hand(self):
        return self.members[0].object_hand

    @property
    def geometry_inputs(self):
        return self.members[0].geometry_inputs

    def forward(self, h, o, mask=None, offsets=None):
        """As :meth:`IntentSet.forward`: object logits (..., N) (about -1e9 where masked),
        direction logits (..., 2), pooled over the members."""
        outs = [m(h, o, mask, offsets) for m in self.members]
        pooled = []
        for head in range(2):
            ls = torch.stack([torch.log_softmax(out[head], -1) for out in outs])
            pooled.append(ls.mean(0) if self.pool == "logit" else torch.logsumexp(ls, 0) - np.log(len(outs)))
        lo = pooled[0] if mask is None else torch.where(mask, pooled[0], torch.full_like(pooled[0], -1e9))
        return lo, pooled[1]
