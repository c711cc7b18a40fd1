"""Name the detected objects by their shape as well as their paint.

Mask R-CNN's class scores come mostly from colour: an object painted in a
colour it never saw in training gets the label of whatever shares that
colour, or the label of the nearest look-alike (on the test renders, a cube
is called a sphere, a jug a cup). The depth image says what the object's
*shape* is, independently of its paint and of the renderer: how high its
top stands above the table, how wide it is, and whether its surface is
round. This module combines the two.

1. **Regions.** The detector's raw output (every class with score >= 0.05,
   not just the best per class) is grouped into class-agnostic regions:
   detections whose masks overlap (IoU >= 0.5) are one object seen under
   several names. A region is kept when its *objectness*, the sum of its
   best per-class scores (at most 1), reaches the detector's score
   threshold: when the detector is unsure of the name it spreads its
   confidence over several classes (a half-hidden lego brick behind a jug
   came out cube 0.45, sphere 0.37, lego 0.20: an object, certainly, of
   uncertain name), and the name is then for the shape evidence to settle.
   Such a region is named after the confident ones, and only with a class
   that none of them took (it cannot steal a confident region's name), and
   not at all when it lies mostly on a confident region.
   Each region keeps the best score per class (0 where the detector did not
   propose that class) and the mask of its best detection.
2. **Shape evidence** (:func:`describe`), from the region's depth points in
   the camera frame and the table's up axis (the camera pose from tf):
   * the table height under the object: the mode of the heights of the
     depth pixels in a ring around the mask (other regions excluded), in
     front of the object (the rows below its centre) where there are enough;
     a top height no object could have is not used (the table was misread);
   * the height of the object's top above it (97th percentile of the
     points' heights), which a camera above the table sees whatever the
     object's colour;
   * the horizontal extent (major-axis spread of the points projected on
     the table plane, 3rd-97th percentile), which can only be *smaller*
     than the object's (hidden parts), never much larger, and not much
     below half its largest dimension unless most of it is hidden;
   * the roundness: the RMS residual of a sphere of the catalogue sphere's
     radius fitted to the points, against the same fit of the cube's own
     mesh seen from the camera (computed from the catalogue meshes, not
     hand-set), with the depth noise measured on the table ring.
3. **Class log-likelihoods** (:func:`shape_loglik`) from the catalogue's
   dimensions: a Gaussian on the top height around each resting height of
   the object (an upright object, the lego brick on its sides, any face of
   the cube), a one-sided penalty for an extent beyond the object's
   largest horizontal diagonal, and the roundness term between cube and
   sphere (both simulated on their meshes with the measured point count
   and depth noise). Each term is capped so that a strong detector score can still
   win where the depth is poor.
4. **Assignment** (:func:`assign`): total score = log(detector score,
   floored at ``floor``) + shape log-likelihood, and each catalogue object
   exists once, so regions and classes are matched by the Hungarian method
   (scipy's ``linear_sum_assignment``); a region whose total is below
   ``min_total`` (default: none) is dropped, as is any region beyond the
   seventh. Session 6 (issue 17), from the wrong labels on validation renders
   (seeds 4301, 5301, det_dr 0-99; ``datasets/s6/diag.py``): most labels the
   step made wrong where the detector was right were *displacements*: a false
   detection (a fragment, an arm nearer than the sensor's range) wanted the
   class of a clear region, and the matching, made to name every region,
   renamed the clear one. So (a) a confident region whose detector class is
   also its own best total by :data:`LOCK_MARGIN` keeps it when no other such
   region claims it; (b) the other confident regions may stay unnamed, at
   min(best - :data:`DROP`, :data:`DROP_ABS`); (c) a region with depth on
   under :data:`MIN_DEPTH_SHARE` of its mask is named like an unsure one.
   Session 9: a region *under* the threshold (objectness >= :data:`LOW_OBJECTNESS`)
   is named last, with a class left free that the detector proposed for it, when
   its shape confirms that class and it lies on no kept region (a half-hidden
   object the detector is unsure of; see :data:`LOW_OBJECTNESS`).
   Session 10: where a class is still free, the depth points above the table that no named
   region explains are grouped into clusters and named where their shape fits a free class
   (``perception.residual``: an object the detector proposed nothing for).
   Session 11: a name that does not lead every other class's total by :data:`NAME_MARGIN` is
   not given (the region stays unnamed), and the lego brick rests upright only
   (:data:`LEGO_UPRIGHT`): a partly hidden cube, a lego brick and a sphere's cap were the
   main source of wrong labels.

Written here because it is a few lines of geometry on the catalogue's own
dimensions and meshes; no library classifies point clouds by them.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Dict, List, Optional, Sequence

import numpy as np
from scipy.ndimage import binary_dilation, binary_erosion
from scipy.optimize import linear_sum_assignment

from tradedctl.perception import residual
from tradedctl.scene.catalogue import CATALOGUE, OBJECT_NAMES

#: detections of different classes with at least this mask IoU are one object
REGION_IOU = 0.5
#: a region kept for its objectness alone that lies this much (share of its mask) on a confident
#: region is a part of that object, not another object
WEAK_OVERLAP = 0.3
#: the ring around a mask where the table height is read, in pixels of a 640-wide image
RING_PX = 14
#: height terms: sigma = HEIGHT_SIGMA + HEIGHT_REL * resting height; log-likelihood capped at -CAP
HEIGHT_SIGMA = 0.005
HEIGHT_REL = 0.06
#: a visible extent below EXTENT_LOW x the object's largest dimension (less the tolerance) is
#: penalised too: more than half of the object would have to be hidden
EXTENT_LOW = 0.5
#: a top height more than HEIGHT_NONE sigmas from every object's is not used (table misread)
HEIGHT_NONE = 4.0
EXTENT_TOL = 0.015
EXTENT_SIGMA = 0.01
CAP = 6.0
ROUND_CAP = 6.0
#: the detector scores' floor in :func:`assign` (log(max(score, floor))): how far a confident
#: detector outweighs the shape evidence, log(1 / floor) = 6.2 at 0.002. Session 5 (issue 17):
#: lowered from 0.02 (3.9), chosen on the validation sets only (``datasets/s5/floor_sweep.py``:
#: the occlusion set of seed 4301, a pitch-30 set of seed 5301, det_dr's first 100): at pitch 30
#: the shape evidence (a table height misread in front of the object) had overridden detections
#: of score 0.97-1.00; pooled wrong labels 3.4 -> 2.5 % (2.3 -> 1.9 % with the session-4
#: weights), nothing found less.
SCORE_FLOOR = 0.002
#: the roundness log-likelihood reaches -0.5 * ROUND_SPREAD**2 at the other shape's expected
#: residual (a decision half-way between them); at most ROUND_POINTS points are fitted
ROUND_SPREAD = 4.0
ROUND_POINTS = 300
#: shape_assignment (session 6): a confident region keeps the detector's best class, whatever the
#: other regions need, when that class is also its own best total by at least LOCK_MARGIN and no
#: other such region claims it. Session 7: 3 -> 2, the smallest margin of 1.3 / 1.6 / 2 / 2.5 / 3 that
#: keeps a confident wrong name overruled where the shape disagrees (1.3 and 1.6 fail
#: ``test_shape_overrules_a_confident_wrong_name``: a sphere called lego, which the lego fits loosely,
#: locks at ~1.3-1.9). On the tuning validation sets (seeds 4301, 5301, det_dr 0-99) every margin of
#: 1.3-3 gives the same labels; on the held-out validation sets (seeds 6301, 6401, 6501) the
#: session-4 weights' wrong labels 8 -> 6 -> 5 at 3 / 2.5 / 2 (round-1 weights 7 -> 3), found the same.
LOCK_MARGIN = 2.0
#: assign: a confident region may be left unnamed at a total of min(its best - DROP, DROP_ABS)
DROP = 4.0
DROP_ABS = -6.0
#: a region with depth on less than this share of its mask (e.g. an arm nearer than the sensor's
#: range) has no shape evidence: it is named like an unsure one, after the confident regions
MIN_DEPTH_SHARE = 0.3
#: describe (session 8): the detector's masks spill 20-60 pixels past a small object's outline,
#: onto the table behind it and onto neighbours (at a camera pitch of 25-35 deg, where the
#: background behind a cube is 5-50 cm deeper). Those points made a 4 cm cube 8-12 cm tall and
#: 13-33 cm wide, and the shape overruled a detector score of 0.8-1.0. So a mask pixel more than
#: DEPTH_JUMP m behind one of its 4-neighbours in the mask is cut (the far side of a depth edge),
#: and the shape is read on the largest 4-connected piece left (0: off). Chosen by the pipeline
#: rule (found - 10 x wrong, pooled over the tuning validation sets: seeds 4301, 5301, 8101 and
#: det_dr 0-99; ``datasets/s8/ev.sh``) of 0.015 / 0.025 / 0.04 / 0.06 / 0.1 m (with HEIGHT_LOW 1.5): 83.0 / 83.0 /
#: 83.5 / 84.0 / 81.6; the session-7 step, without the three changes: 77.4 (wrong labels 36 -> 22 of 2261, found the same); the held-out
#: validation sets (seeds 6301, 6401, 6501, 8201), beside: wrong 16 -> 7 of 1808.
DEPTH_JUMP = 0.06
#: shape_assignment (session 8): such a region (depth on under MIN_DEPTH_SHARE of its mask) gets
#: no shape terms: a jug 0.4 m from the camera, depth on 3 % of it, was read as a cube (rule 81.6 -> 82.0)
NO_DEPTH_NO_SHAPE = 1
#: shape_loglik (session 8): a top LOWER than a class's height is also what a partly hidden object
#: shows (an arm or a nearer object over its upper part: a jug measured 8-13 cm, a cup's or a
#: teapot's height, and lost its name at detector scores of 0.7-0.99 on the pitch-25-35 validation
#: renders), a top higher than the class's is not: below, the height sigma is HEIGHT_LOW times wider.
#: By the same rule (at DEPTH_JUMP 0.025) of 1 / 1.5 / 2 / 3: 82.0 / 83.0 / 81.6 / 79.2.
HEIGHT_LOW = 1.5
#: shape_assignment (session 9, issue 17: half-hidden objects at a low camera pitch that the detector
#: proposes only under the score threshold): a region whose objectness is under the threshold but at
#: least LOW_OBJECTNESS (1 or more: off) is still named, after the confident and the unsure regions,
#: when it has depth (MIN_DEPTH_SHARE), lies on no region already kept (WEAK_OVERLAP, measured on the
#: kept regions' surface pieces, :func:`surface_piece`, with LOW_SURFACE: their whole masks spill onto
#: the neighbours they hide), takes a class nobody took that the detector proposed for it
#: (LOW_PROPOSED), and its shape confirms that class: the top and the extent both measured, the top
#: within HEIGHT_NONE sigmas of the class's height, the class's shape log-likelihood at least -LOW_LL
#: and at least LOW_MARGIN above every other class's. With LOW_DROPPED the unsure regions dropped as
#: lying on a confident one (by their whole masks) are candidates too. Chosen by the pipeline rule
#: (found - 10 x wrong, pooled over the tuning validation sets: seeds 4301, 5301, 8101 and det_dr
#: 0-99; ``datasets/s9/ev9.sh``), session-8 weights: off 85.0 (94.83 / 0.98 %, 21 wrong);
#: LOW_OBJECTNESS 0.05 / 0.1 / 0.2 without LOW_PROPOSED 84.8 / 84.8 / 85.2; with it 0.1 / 0.2 / 0.3 / 0.4
#: 85.2 / 85.2 / **85.6** (95.31 / 0.97 %, 21) / 85.4; at 0.1 without it: LOW_LL 0.5 / 1 / 2 85.1 / 84.8 / 84.8,
#: LOW_MARGIN 0.5 84.9, without LOW_SURFACE 84.5, without LOW_DROPPED 84.7; at 0.2 with LOW_PROPOSED:
#: LOW_MARGIN 1 84.9, LOW_LL 0.5 85.1. Beside (no choice made there): the held-out validation sets
#: (seeds 6301, 6401, 6501, 8201) 95.63 / 0.46 (8) -> 95.85 / 0.46 (8), two session-9 sets of the
#: occlusion test set's generator (seeds 9306, 9316; 2125 objects) 93.22 / 0.66 (13) -> 93.79 / 0.70 (14).
LOW_OBJECTNESS = 0.3
LOW_LL = 1.0
LOW_MARGIN = 0.0
LOW_SURFACE = 1
LOW_DROPPED = 1
LOW_PROPOSED = 1
#: (session 9) the unsure regions' overlap test on the confident regions' surface pieces (0: whole masks;
#: 1 gave 84.9 by the same rule, not taken)
WEAK_SURFACE = 0
#: Tried in session 9 and not kept: a confident region lying by more than a share of its (whole) mask
#: on a better confident one treated as an unsure one, i.e. as that object seen twice. Seen on an
#: occlusion-generator validation render (seed 9316): a second mask of a lego (lego 0.77, IoU 0.43 with
#: the first) locked "lego", and the lego itself (0.88) was called a cup. By the rule on the tuning sets,
#: shares 0.5 / 0.3 / 0.2: 85.3 / 86.4 (94.83 / 0.84 %, 18 wrong) / 86.4 against 85.6 without; not taken:
#: at 0.3 it finds less on both pitch-25-35 sets (seed 8101 96.73 -> 96.17 %, 8201 96.00 -> 95.30) and on
#: the occlusion sets (6301, 9306, 9316), and the held-out sets' rule falls 91.2 -> 90.7; its gain is
#: 3 wrong labels fewer on seed 4301 (the code: commit bd01597, ``SURE_DUP``).


#: _resting_heights (session 11, issue 17): the lego brick rests upright only (studs up), as the
#: catalogue declares (its symmetry "z2": "studs up, so no flip"), as every scene places it
#: (``scene.scenes``: upright, a random yaw) and as registration fits it (yaws about the up axis);
#: 0: also on its side and end (3.2, 6.4 cm), as in sessions 5-10. Those heights let a cube's top
#: (4.1-4.3 cm measured) fit the lego's side at -0.8 to -1.2 and a sphere whose mask spilled onto
#: a taller neighbour (a 6.2 cm top) its end: on the session-10 tuning validation sets (seeds
#: 5301, 4301, 10301; 816 objects; ``datasets/s11/diag.py`` on the cached raw detections, the
#: computation of ``experiments.detection``) 10 of the 19 wrong labels were cube / lego / sphere
#: look-alikes, and 6 of them went with this: by the session-5 rule (found - 10 x wrong, pooled)
#: 65.95 (91.42 % / 2.55 %, 19 wrong, 34 false positives) -> 74.43 (91.79 / 1.74 %, 13, 38);
#: held-out beside (seeds 6301, 6401, 6501, 10401; 1123 objects): 81.08 (94.30 / 1.32 %, 14) ->
#: 84.21 (94.57 / 1.04 %, 11).
LEGO_UPRIGHT = 1
#: shape_assignment (session 11, issue 17): a region keeps its name only where that name's total
#: (log detector score, floored, + shape log-likelihood) leads by at least NAME_MARGIN the total of
#: every other class that no other region is named with (each object exists once); else it is left
#: unnamed, marked ``ambiguous``: a partly hidden cube against a lego, a sphere's cap against a cube,
#: where neither the detector nor the shape tells them apart, costs a miss rather than a wrong label
#: (the rule weighs a wrong label ten misses). Applied before the depth residual, which counts such a
#: region as seen (it does not name its points again); a request may still name it
#: (:func:`for_the_request`). -inf: off. Chosen by the same rule on the same tuning sets, with
#: LEGO_UPRIGHT: off 74.43 (91.79 / 1.74 %, 13 wrong, 38 false positives); 1.5 81.38 (89.58 / 0.82 %,
#: 6, 26); **2.0 81.95** (88.85 / 0.69 %, 5, 27); 2.5 80.10 (87.13 / 0.70 %, 5, 26); applied after the
#: residual instead (its points free for it): 1.5 / 2.0 / 2.5 79.74 / 80.30 / 78.29. Not kept: the
#: margin over all seven classes, held by another region or not (as ``residual.RES_MARGIN``), after
#: the residual: 0.5 / 1.0 / 1.25 / 1.5 / 2.0 80.96 / 80.84 / 82.55 (88.11 / 0.56 %, 4 wrong) / 82.27 /
#: 81.28, but it leaves unnamed every object whose paint lies (``test_shape_overrules_a_confident_
#: wrong_name``: the right class at detector score 0.1 trails the lie's 0.9 whatever the shape says;
#: only the matching, the lie's class being held by its own object, settles it), which the swapped and
#: held-out colour conditions need. Its cost is found objects (2.9 points on the tuning sets, nearly
#: all on the two occlusion sets). The integrator added a swapped-colour validation set (seed 7301, head
#: camera, 60 renders, 227 objects; the tuning sets have no swapped colours, the test's swapped condition
#: lost found objects with the margin) to the pool, LEGO_UPRIGHT on: -inf 77.98 (93.38 / 1.54 %, 15),
#: 1.0 82.46, 1.5 84.87, **2.0 85.21** (90.51 / 0.53 %, 5), 2.5 83.69; that set alone -inf 90.23 (99.12 /
#: 0.89 %, 2 wrong) against 2.0 96.48 (96.48 / 0 %): the same choice.
NAME_MARGIN = 2.0


@dataclass
class Region:
    mask: np.ndarray            # (H, W) bool: the best detection's mask
    box: np.ndarray             # (4,) of the best detection
    scores: np.ndarray          # (7,) best detector score per catalogue class (0: not proposed)
    best: float                 # the best score of any class
    ambiguous: bool = False     # named, but not by NAME_MARGIN: an object whose name is not settled

    @property
    def objectness(self) -> float:
        """Sum of the per-class scores, at most 1: how sure the detector is that an object is there."""
        return float(min(1.0, self.scores.sum()))


@dataclass
class ShapeEvidence:
    n_points: int
    top: float                  # top of the object above the table, m (nan: unknown)
    extent: float               # horizontal major-axis extent, m
    roundness: float            # RMS residual of the sphere fit, m (nan: too few points)
    noise: float                # depth noise on the table ring, m
    view: Optional[np.ndarray] = None   # unit ray to the points' centroid, camera frame
    up: Optional[np.ndarray] = None     # the table's up axis, camera frame


def _iou(a, b) -> float:
    inter = np.count_nonzero(a & b)
    union = np.count_nonzero(a | b)
    return inter / union if union else 0.0


def regions(dets: Sequence, score_threshold: float) -> List[Region]:
    """Class-agnostic regions of raw detections (objects with ``label`` 1..7, ``score``,
    ``mask``, ``box``), best score first; a region is kept when its objectness (the sum of its
    best per-class scores, at most 1) reaches ``score_threshold``."""
    out: List[Region] = []
    for d in sorted(dets, key=lambda d: -d.score):
        for r in out:
            if _iou(r.mask, d.mask) >= REGION_IOU:
                r.scores[d.label - 1] = max(r.scores[d.label - 1], d.score)
                break
        else:
            s = np.zeros(len(OBJECT_NAMES))
            s[d.label - 1] = d.score
            out.append(Region(d.mask, np.asarray(d.box, float), s, float(d.score)))
    return [r for r in out if r.objectness >= score_threshold]


def _heights(points, up):
    return points @ up


def _sphere_rms(points, radius: float, iterations: int = 8, keep: float = 0.8) -> float:
    """Trimmed RMS radial residual (the best ``keep`` share of the points: mixed edge pixels
    of a detector's mask do not count) of the best sphere of fixed ``radius`` (Gauss-Newton on
    the centre, the trimmed points re-chosen each step), started behind the visible surface's
    centroid."""
    if len(points) < 12:
        return float("nan")
    c = points.mean(0)
    view = c / (np.linalg.norm(c) + 1e-12)
    c = c + radius * view
    k = max(8, int(keep * len(points)))
    for _ in range(iterations):
        d = points - c
        n = np.linalg.norm(d, axis=1) + 1e-12
        r = n - radius
        sel = np.argsort(np.abs(r))[:k]
        J = -d[sel] / n[sel, None]
        step, *_ = np.linalg.lstsq(J, -r[sel], rcond=None)
        c = c + step
        if np.linalg.norm(step) < 1e-5:
            break
    r = np.sort(np.abs(np.linalg.norm(points - c, axis=1) - radius))[:k]
    return float(np.sqrt(np.mean(r * r)))


def _mode(x, bin_m: float = 0.004) -> float:
    if len(x) == 0:
        return float("nan")
    lo = float(np.min(x))
    h = np.bincount(((x - lo) / bin_m).astype(int))
    k = int(np.argmax(h))
    sel = x[(x >= lo + (k - 1) * bin_m) & (x < lo + (k + 2) * bin_m)]
    return float(np.median(sel))


def on_mask_box(mask: np.ndarray, reach: int, fn) -> np.ndarray:
    """``fn`` of a mask, computed on the mask's bounding box padded by ``reach + 1`` pixels and put
    back in an image of zeros: for a binary morphology that reaches at most ``reach`` pixels from
    the mask (a dilation or an erosion by ``reach`` iterations of the cross; the image's edge is the
    box's where they meet), the whole image's result bit for bit, without working on the whole
    image (session 11: used by the table's ring here and the initializer's erosion)."""
    m = np.asarray(mask, bool)
    rows, cols = np.nonzero(m.any(axis=1))[0], np.nonzero(m.any(axis=0))[0]
    out = np.zeros_like(m)
    if len(rows) == 0:
        return out
    pad = int(reach) + 1
    r0, r1 = max(0, int(rows[0]) - pad), min(m.shape[0], int(rows[-1]) + 1 + pad)
    c0, c1 = max(0, int(cols[0]) - pad), min(m.shape[1], int(cols[-1]) + 1 + pad)
    out[r0:r1, c0:c1] = fn(m[r0:r1, c0:c1])
    return out


def _ring(mask: np.ndarray, ring_px: int) -> np.ndarray:
    """``binary_dilation(mask, ring_px) & ~binary_dilation(mask, 2)``, on the mask's box
    (:func:`on_mask_box`: the two whole-image dilations cost ~20 ms an object on 640 x 480, about
    0.14 s of a 7-object find; ``test_shape_labels``' ring test checks the identity, edges included)."""
    return on_mask_box(mask, ring_px, lambda box: binary_dilation(box, iterations=ring_px)
                       & ~binary_dilation(box, iterations=2))


def table_height(region_mask, depth, camera, up_cam, others: Optional[np.ndarray] = None):
    """(height, noise) of the table under a region, along the unit ``up_cam`` in the camera frame
    (the dot product of its points with ``up_cam``; nan, nan where too little is seen): the mode of
    the heights of the depth pixels in a ring around the mask (``others`` kept out), in front of
    the object (the rows below its centre) where there are enough, and the spread of the ring
    pixels within 1 cm of it (the depth noise). Used here and by ``registration.mesh_pose``."""
    up = np.asarray(up_cam, float)
    up = up / np.linalg.norm(up)
    ring_px = max(3, int(round(RING_PX * depth.shape[1] / 640.0)))
    ring = _ring(np.asarray(region_mask, bool), ring_px)
    if others is not None:
        ring &= ~others
    # the table in front of the object (image rows below its centre), where a camera above the
    # table sees table rather than the background behind it; the whole ring if that is too small
    rows = np.nonzero(region_mask)[0]
    front = ring.copy()
    front[: int(rows.mean()) + 1] = False
    rp = camera.backproject(depth, front)
    if len(rp) < 20:
        rp = camera.backproject(depth, ring)
    if len(rp) < 20:
        return float("nan"), float("nan")
    rh = _heights(rp, up)
    table = _mode(rh)
    near = rh[np.abs(rh - table) < 0.01]
    return table, (float(np.std(near)) if len(near) >= 5 else float("nan"))


def surface_piece(mask, depth, jump: Optional[float] = None) -> np.ndarray:
    """The part of ``mask`` (H, W bool) on one surface of the depth image: the mask's pixels with
    depth, less every pixel more than ``jump`` (default :data:`DEPTH_JUMP`) m deeper than one of its
    4-neighbours in the mask (the far side of a depth edge: background or a neighbour behind), and
    of what is left the largest 4-connected piece. The mask itself where that leaves under half
    of its pixels with depth or fewer than 8 pixels (nothing is clearly one surface)."""
    from scipy.ndimage import label
    jump = DEPTH_JUMP if jump is None else float(jump)
    d = np.asarray(depth, float)
    ok = np.asarray(mask, bool) & np.isfinite(d) & (d > 0)
    n_ok = int(ok.sum())
    if n_ok < 8:
        return np.asarray(mask, bool)
    z = np.where(ok, d, np.nan)
    far = np.zeros_like(ok)
    with np.errstate(invalid="ignore"):
        dv = z[1:, :] - z[:-1, :]          # lower pixel minus upper pixel
        dh = z[:, 1:] - z[:, :-1]
        far[1:, :] |= dv > jump
        far[:-1, :] |= -dv > jump
        far[:, 1:] |= dh > jump
        far[:, :-1] |= -dh > jump
    keep = ok & ~far
    lab, n = label(keep)
    if n == 0:
        return np.asarray(mask, bool)
    sizes = np.bincount(lab.ravel())[1:]
    piece = lab == (int(np.argmax(sizes)) + 1)
    if piece.sum() < max(8, 0.5 * n_ok):
        return np.asarray(mask, bool)
    return piece


def describe(region_mask, depth, camera, up_cam, others: Optional[np.ndarray] = None,
             points=None, piece: Optional[np.ndarray] = None) -> ShapeEvidence:
    """Shape evidence of one region (see module doc). ``others``: a bool image of the other
    regions' masks (kept out of the ring); ``points``: the region's depth points in the camera
    frame if the caller has them (else back-projected from the mask); ``piece``: the mask's
    :func:`surface_piece` if the caller has it."""
    up = np.asarray(up_cam, float)
    up = up / np.linalg.norm(up)
    if points is None:
        if DEPTH_JUMP > 0:
            m = surface_piece(region_mask, depth) if piece is None else piece
        else:
            m = region_mask
        core = binary_erosion(m)
        pts = camera.backproject(depth, core if core.sum() >= 20 else m)
    else:
        pts = np.asarray(points, float)
    if len(pts) < 8:
        return ShapeEvidence(len(pts), float("nan"), float("nan"), float("nan"), float("nan"))
    h = _heights(pts, up)
    top = float("nan")
    table, noise = table_height(region_mask, depth, camera, up, others)
    if np.isfinite(table):
        top = float(np.percentile(h, 97) - table)
    flat = pts - np.outer(h, up)
    flat = flat - flat.mean(0)
    # major axis of the horizontal spread
    cov = flat.T @ flat / len(flat)
    w, v = np.linalg.eigh(cov)
    proj = flat @ v[:, -1]
    extent = float(np.percentile(proj, 97) - np.percentile(proj, 3))
    rad = 0.5 * CATALOGUE["sphere"].extents[0]
    sub = pts if len(pts) <= ROUND_POINTS else pts[np.random.default_rng(0).choice(len(pts), ROUND_POINTS,
                                                                                    replace=False)]
    c = pts.mean(0)
    return ShapeEvidence(len(pts), top, extent, _sphere_rms(sub, rad), noise, c / np.linalg.norm(c), up)


def _resting_heights(name: str) -> List[float]:
    dx, dy, dz = CATALOGUE[name].extents
    if CATALOGUE[name].symmetry == "cube" or (name == "lego_toy" and not LEGO_UPRIGHT):
        return sorted({dx, dy, dz})
    return [dz]


def _max_extent(name: str) -> float:
    d = sorted(CATALOGUE[name].extents)
    return float(np.hypot(d[-1], d[-2]))   # the largest diagonal of any resting pose


def _frame(up_cam, yaw: float) -> np.ndarray:
    """R (camera <- object) of an object resting upright (its z along ``up_cam``) at ``yaw``."""
    z = np.asarray(up_cam, float) / np.linalg.norm(up_cam)
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s_ = np.cos(yaw), np.sin(yaw)
    return np.column_stack([c * x + s_ * y, -s_ * x + c * y, z])


def expected_roundness(name: str, n: int, sigma: float, view, up_cam, seed: int = 0) -> float:
    """The sphere-fit residual (:func:`_sphere_rms`) that catalogue object ``name`` would give
    seen along ``view`` (camera frame, towards the object) with ``n`` points and depth noise
    ``sigma`` along the rays: simulated on the catalogue mesh, the roundest of a few yaws."""
    from tradedctl.perception.registration import model_normals, model_points
    p, nrm = model_points(name), model_normals(name)
    rng = np.random.default_rng(seed)
    view = np.asarray(view, float) / np.linalg.norm(view)
    rad = 0.5 * CATALOGUE["sphere"].extents[0]
    out = []
    for yaw in (0.0, np.pi / 8, np.pi / 4):
        R = _frame(up_cam, yaw)
        pc, nc = p @ R.T, nrm @ R.T
        vis = pc[(nc @ view) < -0.1]
        if len(vis) < 8:
            continue
        k = min(n, len(vis))
        sel = vis[rng.choice(len(vis), k, replace=False)] + view * 1.0
        sel = sel + np.outer(sigma * rng.standard_normal(k), view)
        out.append(_sphere_rms(sel, rad))
    return float(min(out)) if out else float("nan")


def _height_z2(top: float, name: str) -> float:
    """The squared distance, in sigmas (HEIGHT_SIGMA + HEIGHT_REL * H, HEIGHT_LOW times wider
    below H), of a measured top from the nearest resting height H of ``name``."""
    return min(((top - H) / ((HEIGHT_SIGMA + HEIGHT_REL * H) * (HEIGHT_LOW if top < H else 1.0))) ** 2
               for H in _resting_heights(name))


def shape_loglik(ev: ShapeEvidence) -> np.ndarray:
    """(7,) log-likelihood of each catalogue class given the shape evidence; 0 where the
    evidence is missing."""
    ll = np.zeros(len(OBJECT_NAMES))
    z2 = np.array([_height_z2(ev.top, n) for n in OBJECT_NAMES]) if np.isfinite(ev.top) else None
    if z2 is not None and z2.min() > HEIGHT_NONE ** 2:
        z2 = None            # no object stands this high: the table under it was misread
    for i, name in enumerate(OBJECT_NAMES):
        if z2 is not None:
            ll[i] -= min(CAP, 0.5 * z2[i])
        if np.isfinite(ev.extent):
            over = ev.extent - _max_extent(name) - EXTENT_TOL
            under = EXTENT_LOW * max(CATALOGUE[name].extents) - EXTENT_TOL - ev.extent
            miss = max(over, under, 0.0)
            if miss > 0:
                ll[i] -= min(CAP, 0.5 * (miss / EXTENT_SIGMA) ** 2)
    if np.isfinite(ev.roundness) and ev.view is not None:
        # what the sphere and the cube would give here (same point count, the measured noise),
        # simulated on their meshes; the evidence is where the measured residual falls between
        sig = ev.noise if np.isfinite(ev.noise) else 0.002
        n = min(ev.n_points, ROUND_POINTS)
        r_s = expected_roundness("sphere", n, sig, ev.view, ev.up)
        r_c = expected_roundness("cube", n, sig, ev.view, ev.up)
        tau = max((r_c - r_s) / ROUND_SPREAD, 1e-4)
        ll[OBJECT_NAMES.index("sphere")] -= min(ROUND_CAP, 0.5 * (max(0.0, ev.roundness - r_s) / tau) ** 2)
        ll[OBJECT_NAMES.index("cube")] -= min(ROUND_CAP, 0.5 * (max(0.0, r_c - ev.roundness) / tau) ** 2)
    return ll


def class_totals(r: Region, loglik: np.ndarray, floor: float = SCORE_FLOOR) -> np.ndarray:
    """A region's total per class: log(max(detector score, floor)) + shape log-likelihood."""
    return np.log(np.maximum(r.scores, floor)) + loglik


def assign(regs: Sequence[Region], logliks: Sequence[np.ndarray], floor: float = SCORE_FLOOR,
           min_total: float = -np.inf, taken=(), drop: float = np.inf) -> Dict[int, int]:
    """{region index: class id 1..7}, each class at most once (Hungarian), maximising
    log(max(score, floor)) + shape log-likelihood; a region whose total is below ``min_total``
    is left out, and so are the class ids in ``taken``. ``drop``: a region may also be left
    unnamed, at a cost of ``drop`` below its own best total (so that a region no class fits,
    a false detection, does not push another region off its name)."""
    if not regs:
        return {}
    tot = np.array([class_totals(r, ll, floor) for r, ll in zip(regs, logliks)])
    free = np.array([c + 1 not in set(taken) for c in range(tot.shape[1])])
    if not free.any():
        return {}
    cols_free = np.nonzero(free)[0]
    cost = tot[:, cols_free]
    if np.isfinite(drop):
        # one "unnamed" column per region, usable by that region only
        best = cost.max(axis=1)
        dummy = np.full((len(regs), len(regs)), -1e9)
        dummy[np.arange(len(regs)), np.arange(len(regs))] = np.minimum(best - drop, DROP_ABS)
        cost = np.hstack([cost, dummy])
    rows, cols = linear_sum_assignment(-cost)
    return {int(r): int(cols_free[c]) + 1 for r, c in zip(rows, cols)
            if c < len(cols_free) and tot[r, cols_free[c]] >= min_total}


def label_by_shape(raw_dets: Sequence, depth, camera, up_cam, score_threshold: float = 0.5,
                   floor: float = SCORE_FLOOR, min_total: float = -np.inf, wanted=None) -> list:
    """The detector's raw output relabelled by shape (module doc): one detection per region
    that keeps a class, as ``Detection`` records (``score``: the region's best detector score),
    best first. Without a known up axis (``up_cam`` None) the detector's own best-per-class
    labels are returned. ``wanted``: the names a caller asks for (None: all); see
    :func:`for_the_request`."""
    from tradedctl.perception.detector import Detection
    from tradedctl.scene.catalogue import name_of_class
    wanted_ids = None if wanted is None else [OBJECT_NAMES.index(n) + 1 for n in wanted]
    regs, _, lls, lab = shape_assignment(raw_dets, depth, camera, up_cam, score_threshold, floor, min_total,
                                         wanted_ids)
    if wanted_ids is not None and lls is not None:
        lab = for_the_request(regs, lls, lab, wanted_ids)
    out = [Detection(c, name_of_class(c), regs[i].best, regs[i].box, regs[i].mask) for i, c in lab.items()]
    return sorted(out, key=lambda d: -d.score)


#: :func:`for_the_request`: the least detector score of the requested class in the region renamed.
REQUEST_SCORE = 0.3


def for_the_request(regs, lls, lab, wanted_ids) -> Dict[int, int]:
    """``lab`` ({region index: class id}) with, where a requested class (``wanted_ids``) was
    left unnamed, a region named with a class nobody asked for renamed to it, when the
    detector proposed the requested class there with a score of at least REQUEST_SCORE and
    its shape log-likelihood is at least -LOW_LL (the best such class; regions in the order
    of their best score). Regions already named with a requested class are kept as they are.
    Session 11: a region left unnamed as ``ambiguous`` (:data:`NAME_MARGIN`) is a candidate too.
    Session 9, found on Table III's episode seed 3 (jug, lego_toy, sphere; a look-alike pair):
    the lego behind the jug scored cube 0.70 / lego 0.36 with the lego's shape the best fit
    (log-likelihood 0.0 against -0.5), was named cube and, as no cube was asked for, the lego
    was "not detected". The initializer's benchmarks ask for every object, so they do not
    pass through here."""
    missing = [c for c in wanted_ids if c not in lab.values()]
    if not missing:
        return lab
    lab = dict(lab)
    cand = [i for i, c in lab.items() if c not in wanted_ids] + [i for i, r in enumerate(regs)
                                                                if r.ambiguous and i not in lab]
    for i in sorted(cand, key=lambda i: -regs[i].best):
        ok = [c for c in missing if regs[i].scores[c - 1] >= REQUEST_SCORE and lls[i][c - 1] >= -LOW_LL]
        if ok:
            c = max(ok, key=lambda c: np.log(regs[i].scores[c - 1]) + lls[i][c - 1])
            lab[i] = c
            missing.remove(c)
    return lab


def _depth_share(mask, depth) -> float:
    n = np.count_nonzero(mask)
    return float(np.count_nonzero(mask & np.isfinite(depth) & (depth > 0))) / n if n else 0.0


def shape_assignment(raw_dets: Sequence, depth, camera, up_cam, score_threshold: float = 0.5,
                     floor: float = SCORE_FLOOR, min_total: float = -np.inf, wanted_ids=None):
    """The steps of :func:`label_by_shape`, for it and for diagnosis: (regions, their shape
    evidence, their class log-likelihoods, {region index: class id}). Without an up axis the
    evidence and log-likelihoods are None and each region takes its best class not yet taken.
    ``wanted_ids``: the class ids a caller asks for (None: all); the depth residual does not run
    when every one of them is already named (it only adds names of free classes)."""
    low_thr = min(score_threshold, LOW_OBJECTNESS)
    regs_all = regions(raw_dets, low_thr)
    regs = [r for r in regs_all if r.objectness >= score_threshold]
    low = [r for r in regs_all if r.objectness < score_threshold]
    if up_cam is not None and not regs:
        # nothing proposed at the threshold: the depth residual may still hold objects
        return _add_residual([], [], [], {}, [], raw_dets, depth, camera, up_cam, floor, wanted_ids)
    if up_cam is None:
        seen, lab = set(), {}
        for i, r in enumerate(regs):
            c = int(np.argmax(r.scores)) + 1
            if c not in seen:
                seen.add(c)
                lab[i] = c
        return regs, None, None, lab
    # confident regions (one class at the threshold) are named first; a region kept only for
    # its objectness may then take a class that none of them took, unless it lies mostly on a
    # confident region (then it is a part of that object seen twice)
    # a region with little depth has no shape evidence to stand on: it is named like an unsure one
    has_depth = [_depth_share(r.mask, depth) >= MIN_DEPTH_SHARE for r in regs]
    depth_ok = {id(r): ok for r, ok in zip(regs, has_depth)}
    sure = [r for r, ok in zip(regs, has_depth) if r.best >= score_threshold and ok]
    sure_m = [surface_piece(q.mask, depth) if WEAK_SURFACE else q.mask for q in sure]
    weak = [r for r, ok in zip(regs, has_depth) if not any(r is q for q in sure)
            and not any(np.count_nonzero(r.mask & q) > WEAK_OVERLAP * np.count_nonzero(r.mask) for q in sure_m)]
    if LOW_DROPPED and low_thr < score_threshold:
        low = low + [r for r in regs if not any(r is q for q in sure) and not any(r is q for q in weak)]
    regs = sure + weak
    # the confident regions' evidence is what it would be without the unsure ones (their
    # table rings exclude the confident masks only), so that adding them changes nothing there
    union_sure = np.zeros(depth.shape, bool)
    for r in sure:
        union_sure |= r.mask
    union = union_sure.copy()
    for r in weak:
        union |= r.mask
    # each region's surface piece once: its shape evidence and the low-score path's overlap test read it
    pieces = [surface_piece(r.mask, depth) for r in regs]
    evs = [describe(r.mask, depth, camera, up_cam, others=union_sure & ~r.mask, piece=pc)
           for r, pc in zip(sure, pieces)]
    evs += [describe(r.mask, depth, camera, up_cam, others=union & ~r.mask, piece=pc)
            for r, pc in zip(weak, pieces[len(sure):])]
    lls = [shape_loglik(e) for e in evs]
    if NO_DEPTH_NO_SHAPE:
        # a region with depth on under MIN_DEPTH_SHARE of its mask has too little of it to say a shape
        lls = [ll if depth_ok[id(r)] else np.zeros_like(ll) for ll, r in zip(lls, regs)]
    # a confident region whose own best total is the detector's own best class, by LOCK_MARGIN,
    # keeps that class when no other such region claims it: another region's needs (a false
    # detection's above all) do not displace it; the rest are matched with the unnamed option
    claims = {}
    for i, (r, ll) in enumerate(zip(sure, lls)):
        tot = class_totals(r, ll, floor)
        c = int(np.argmax(r.scores))
        if tot[c] - np.max(np.delete(tot, c)) >= LOCK_MARGIN and tot[c] >= min_total:
            claims.setdefault(c + 1, []).append(i)
    locked = {v[0]: c for c, v in claims.items() if len(v) == 1}
    rest = [i for i in range(len(sure)) if i not in locked]
    lab_r = assign([sure[i] for i in rest], [lls[i] for i in rest], floor=floor, min_total=min_total,
                   taken=locked.values(), drop=DROP)
    lab = dict(locked)
    lab.update({rest[i]: c for i, c in lab_r.items()})
    lab2 = assign(weak, lls[len(sure):], floor=floor, min_total=min_total, taken=lab.values())
    lab.update({len(sure) + i: c for i, c in lab2.items()})
    if low and len(set(lab.values())) < len(OBJECT_NAMES):
        regs, evs, lls, lab = _name_low(regs, evs, lls, lab, low, depth, camera, up_cam, floor, min_total, pieces)
    lab = _unambiguous(regs, lls, lab, floor)
    return _add_residual(regs, evs, lls, lab, pieces, raw_dets, depth, camera, up_cam, floor, wanted_ids)


def _unambiguous(regs, lls, lab, floor):
    """``lab`` less the regions whose name does not lead, by NAME_MARGIN, the total of every other
    class that no other region is named with (each object exists once: a class another region
    holds is no alternative); those regions are marked ``ambiguous`` (the depth residual counts
    them as seen, a request may still name them: :func:`for_the_request`)."""
    if lls is None or not np.isfinite(NAME_MARGIN):
        return lab
    out = {}
    for i, c in lab.items():
        held = {k for j, k in lab.items() if j != i}
        alt = [k - 1 for k in range(1, len(OBJECT_NAMES) + 1) if k != c and k not in held]
        tot = class_totals(regs[i], lls[i], floor)
        if not alt or tot[c - 1] - np.max(tot[alt]) >= NAME_MARGIN:
            out[i] = c
        else:
            regs[i].ambiguous = True
    return out


def _add_residual(regs, evs, lls, lab, pieces, raw_dets, depth, camera, up_cam, floor, wanted_ids=None):
    """Session 10: the depth-residual proposals (``perception.residual``) appended to the named
    regions, their evidence and log-likelihoods, where a class is still free. ``pieces``: the
    surface pieces of the first regions (the rest are computed here). ``wanted_ids`` (session 11):
    the requested class ids (None: all); where every one is already named the step does not run,
    since it only names free classes, which nobody asked for."""
    if not residual.RESIDUAL or len(set(lab.values())) >= len(OBJECT_NAMES):
        return regs, evs, lls, lab
    if wanted_ids is not None and all(c in lab.values() for c in wanted_ids):
        return regs, evs, lls, lab
    pieces = list(pieces) + [surface_piece(r.mask, depth) for r in regs[len(pieces):]]
    base = len(regs)
    seen = [i for i, r in enumerate(regs) if r.ambiguous]
    add = residual.residual_regions(regs, pieces, lab, raw_dets, depth, camera, up_cam, floor, seen)
    regs, evs, lls, lab = list(regs), list(evs), list(lls), dict(lab)
    for k, (r, e, ll, c) in enumerate(add):
        regs.append(r)
        evs.append(e)
        lls.append(ll)
        lab[base + k] = c
    return regs, evs, lls, lab


def _height_fits(top: float, name: str) -> bool:
    """Whether a measured top lies within HEIGHT_NONE sigmas of a resting height of ``name``
    (the sigmas of :func:`shape_loglik`)."""
    return _height_z2(top, name) <= HEIGHT_NONE ** 2


def _name_low(regs, evs, lls, lab, low, depth, camera, up_cam, floor, min_total, pieces):
    """Session 9: the regions under the score threshold (objectness >= LOW_OBJECTNESS) that the
    shape confirms (see :data:`LOW_OBJECTNESS`), named with the classes left; appended to the
    regions, the evidence and the log-likelihoods. ``pieces``: the regions' surface pieces."""
    kept = np.zeros(depth.shape, bool)
    for r, pc in zip(regs, pieces):
        kept |= pc if LOW_SURFACE else r.mask
    cand = []
    for r in low:
        n = np.count_nonzero(r.mask)
        if not n or _depth_share(r.mask, depth) < MIN_DEPTH_SHARE:
            continue
        if np.count_nonzero(r.mask & kept) > WEAK_OVERLAP * n:
            continue
        if any(np.count_nonzero(r.mask & q.mask) > WEAK_OVERLAP * n for q in cand):
            continue
        cand.append(r)
    if not cand:
        return regs, evs, lls, lab
    union = kept.copy()
    for r in cand:
        union |= r.mask
    cev = [describe(r.mask, depth, camera, up_cam, others=union & ~r.mask) for r in cand]
    cll = [shape_loglik(e) for e in cev]
    # with LOW_PROPOSED, only the classes the detector proposed for a region are open to it
    lab3 = assign(cand, [np.where(r.scores > 0, ll, -1e6) if LOW_PROPOSED else ll for r, ll in zip(cand, cll)],
                  floor=floor, min_total=min_total, taken=lab.values())
    base = len(regs)
    regs, evs, lls, lab = list(regs) + cand, list(evs) + cev, list(lls) + cll, dict(lab)
    for i, c in lab3.items():
        e, ll = cev[i], cll[i]
        if not (np.isfinite(e.top) and np.isfinite(e.extent)) or not _height_fits(e.top, OBJECT_NAMES[c - 1]):
            continue
        if ll[c - 1] < -LOW_LL or ll[c - 1] - np.max(np.delete(ll, c - 1)) < LOW_MARGIN:
            continue
        if LOW_PROPOSED and cand[i].scores[c - 1] <= 0:
            continue
        lab[base + i] = c
    return regs, evs, lls, lab
