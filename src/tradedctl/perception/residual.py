"""Depth-residual proposals: objects the detector did not propose, found in the depth image.

Session 10 (issue 17). An object the detector proposes no region for (at a low camera pitch,
mostly one under half visible behind a nearer object) still leaves points in the depth image:
above the table, on no kept region. After the regions are named (``shape_labels``), this step
takes the depth pixels that stand above the table and that no named region explains (not on
a named region's *surface piece*, :func:`shape_labels.surface_piece`: a kept region's whole
mask spills onto the neighbour it hides), groups them into depth-connected clusters, and names
a cluster of enough points whose shape (the package's shape evidence, ``shape_labels.describe``
and ``shape_loglik``: top height, extent, roundness) fits a class still free. It only adds
names. It must not name

* the robot's arms or body: a cluster must stand on the table (:func:`standing_share`: under
  its lower outline the table in front of it or a nearer object, not the table *behind* it as
  under a hovering gripper, nor its own continuation below the table's level as on the robot's
  pedestal beside the table), lie on nothing taller than any object (RES_TALL), stay off the
  image border (RES_BORDER), and its top must fit the class's resting height (``shape_labels.
  _height_fits``) and its extent the class's (``shape_loglik``'s extent term);
* the table's edge or the background: only points above the table count (the table height
  read around the named regions, as the shape step reads it), and the cluster's own table is
  re-read around it;
* a piece of an object already named (a mask that falls short of its object): a cluster
  depth-connected, through points above the table, to most of a named region's surface piece
  (RES_TOUCH) is that object's, not another.

Every added region carries a score (its trust, :func:`_trust`): the shape's posterior of the
name among the seven classes, times RES_TRUST, so it stays under the detector's score threshold
and a consumer sorts it after every detected object.

Written here: a few lines of image labelling (``scipy.ndimage.label``) on the package's own
shape evidence; no library proposes objects from a depth residual against a catalogue.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import label

#: Chosen by the session-5 rule (found - 10 x wrong, pooled over the session-10 tuning validation
#: sets: seed 5301 pitch 30, seed 4301 occlusion with random cameras, seed 10301 pitch-30
#: occlusion; 816 objects; ``datasets/s10/ev.py`` on cached raw detections): off 65.17 (90.81 % /
#: 2.56 %, 19 wrong, 32 false positives); on, as below, **65.95** (91.42 / 2.55 %, 19 wrong, 34).
#: Alternatives (with RES_MIN_PX 40 unless said): 65.48 at RES_MIN_PX 40 (found +2), RES_MIN_PX 30 /
#: 20 65.80, RES_MARGIN 0.5 65.48, RES_LL 2 with RES_MARGIN 0.5 65.48 (+2 false positives),
#: RES_MARGIN_FREE 65.48 (+2), RES_TOUCH 0.01 / 0.3 65.48, RES_ABOVE 0.008 65.48 (-1), RES_BORDER 0
#: 65.48 (+2: the robot's pedestal beside the table), **RES_STAND 0 64.61** (one wrong label more, +3
#: false positives). RES_JUMP, RES_TALL, RES_LOCAL, RES_STEP and RES_TABLE_TOL were set from the
#: diagnosis on those renders (arms and the pedestal named as objects), not swept.
RESIDUAL = 1
#: a pixel counts as above the table this far (m) above the table height (3-4 noise sigmas at 1 m)
RES_ABOVE = 0.012
#: depth-connected: 4-neighbours whose depths differ by at most this (m)
RES_JUMP = 0.03
#: a cluster is a part of a named object (its mask fell short) when it is depth-connected to at
#: least this share of that object's surface piece (a spill of the piece onto the object it hides
#: is a small share)
RES_TOUCH = 0.5
#: the least pixels of a cluster, in a 320-wide image (scaled with the width)
RES_MIN_PX = 10
#: a cluster with less than this share of its lower outline on the table or on a nearer object
#: (:func:`standing_share`, looking RES_STEP m lower) does not stand on the table (0: off)
RES_STAND = 0.5
RES_STEP = 0.03
#: a cluster's own table (read in a ring around it) must lie within RES_TABLE_TOL of the named
#: regions' (0: not checked)
RES_LOCAL = 1
#: a pixel is on the table within this (m) of the table height
RES_TABLE_TOL = 0.02
#: a cluster within this many pixels of the image border is left alone (0: not): what it is a piece
#: of lies beyond the image (the robot's body beside the table, an arm), and its shape is cut
RES_BORDER = 2
#: a cluster lying on a structure (joined across depth steps up to RES_JUMP_COARSE m) whose top
#: stands more than RES_TALL m above the table (higher than any catalogue object) is a piece of it
RES_TALL = 0.25
RES_JUMP_COARSE = 0.10
#: the named class's shape log-likelihood must be at least -RES_LL and RES_MARGIN above every
#: other class's total (log detector score, floored, + shape)
RES_LL = 1.0
RES_MARGIN = 1.0
#: the margin over the free classes only (1) or over all seven (0)
RES_MARGIN_FREE = 0
#: the added region's score: the shape's posterior of its name times RES_TRUST (< the detector's
#: threshold, so a residual region is matched and sorted after every detected one)
RES_TRUST = 0.45


def _table_height(masks, depth, camera, up):
    """The table height around the named regions (one ring around all their masks, as
    ``shape_labels.table_height`` reads it under one region), else the mode of the heights of the
    image's lower half; nan when nothing is seen."""
    from tradedctl.perception.shape_labels import _mode, table_height
    if masks.any():
        h = table_height(masks, depth, camera, up)[0]
        if np.isfinite(h):
            return float(h)
    m = np.zeros(depth.shape, bool)
    m[depth.shape[0] // 2:] = True
    pts = camera.backproject(depth, m)
    return _mode(pts @ up) if len(pts) >= 20 else float("nan")


def heights(depth, camera, up):
    """(H, W) height of every pixel's point along ``up`` (nan without depth)."""
    d = np.asarray(depth, float)
    h, w = d.shape
    v, u = np.mgrid[0:h, 0:w]
    x = (u - camera.cx) / camera.fx * d
    y = (v - camera.cy) / camera.fy * d
    out = x * up[0] + y * up[1] + d * up[2]
    return np.where(np.isfinite(d) & (d > 0), out, np.nan)


def clusters(depth, above, jump: float = None) -> np.ndarray:
    """Labels (H, W int, 0 = none) of the 4-connected pieces of ``above`` whose neighbouring
    depths differ by at most ``jump``: each pixel on the far side of a larger step is cut."""
    jump = RES_JUMP if jump is None else float(jump)
    z = np.where(above, np.asarray(depth, float), np.nan)
    far = np.zeros(above.shape, bool)
    with np.errstate(invalid="ignore"):
        dv = z[1:, :] - z[:-1, :]
        dh = z[:, 1:] - z[:, :-1]
        far[1:, :] |= dv > jump
        far[:-1, :] |= -dv > jump
        far[:, 1:] |= dh > jump
        far[:, :-1] |= -dh > jump
    lab, _ = label(above & ~far)
    return lab


def standing_share(mask, depth, camera, up, hh, table: float) -> float:
    """How much of a cluster stands on the table: of the pixels of its lower outline (those whose
    pixel RES_STEP m lower, along the image direction of -``up`` at the cluster's depth, is not in
    it), the share (among those with depth there) whose pixel that far below is (a) not more than
    RES_JUMP behind it and (b) on the table (``hh``: the pixels' heights, within RES_TABLE_TOL of
    ``table``) or above it (a nearer object hiding the cluster's lower part). An object on the
    table has the table in front of its base there, or the object that hides it; an arm or a
    gripper over the table has the table *behind* it (a), and a vertical surface that goes on
    below the table's level (the robot's pedestal beside the table, a table leg) has its own
    lower part (b)."""
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return 0.0
    d = np.asarray(depth, float)
    v, u = ys.mean(), xs.mean()
    z = float(np.nanmedian(d[ys, xs]))
    c = np.array([(u - camera.cx) / camera.fx * z, (v - camera.cy) / camera.fy * z, z])
    lo = c - RES_STEP * np.asarray(up, float)
    step = np.array([camera.fx * lo[0] / lo[2] + camera.cx - u, camera.fy * lo[1] / lo[2] + camera.cy - v])
    if not np.all(np.isfinite(step)) or np.linalg.norm(step) < 1.0:
        return 1.0
    du, dv = np.round(step).astype(int)
    h, w = mask.shape
    y2, x2 = ys + dv, xs + du
    ok = (y2 >= 0) & (y2 < h) & (x2 >= 0) & (x2 < w)
    y2, x2, y1, x1 = y2[ok], x2[ok], ys[ok], xs[ok]
    edge = ~mask[y2, x2]
    if not edge.any():
        return 0.0
    z1, z2 = d[y1[edge], x1[edge]], d[y2[edge], x2[edge]]
    h2 = hh[y2[edge], x2[edge]]
    seen = np.isfinite(z2) & np.isfinite(z1)
    if not seen.any():
        return 0.0
    z1, z2, h2 = z1[seen], z2[seen], h2[seen]
    ok = (z2 - z1 <= RES_JUMP) & (h2 > table - RES_TABLE_TOL)
    return float(np.mean(ok))


def _at_border(mask, px: int) -> bool:
    return bool(mask[:px].any() or mask[-px:].any() or mask[:, :px].any() or mask[:, -px:].any())


def _tallest(mask, coarse, hh) -> float:
    """The height (98th percentile) of the coarse structures the cluster ``mask`` lies on."""
    ks = np.unique(coarse[mask])
    ks = ks[ks > 0]
    if not len(ks):
        return float("-inf")
    return float(np.nanpercentile(hh[np.isin(coarse, ks)], 98))


def _trust(total, c) -> float:
    t = np.asarray(total, float)
    p = np.exp(t - t.max())
    return float(RES_TRUST * p[c] / p.sum())


def residual_regions(regs, pieces, lab, raw_dets, depth, camera, up_cam, floor, seen=()):
    """[(Region, ShapeEvidence, log-likelihood, class id)] of the clusters the step names (module
    doc); ``regs`` / ``pieces`` / ``lab``: the shape step's regions, their surface pieces and
    names ({region index: class id}); ``raw_dets``: the detector's raw output (its scores over a
    cluster are the class prior, floored at ``floor``); ``seen`` (session 11): the indices of regions
    left unnamed as ambiguous, objects seen whose points are explained as the named ones' are."""
    from tradedctl.perception import shape_labels as S
    from tradedctl.scene.catalogue import OBJECT_NAMES
    free = [c for c in range(1, len(OBJECT_NAMES) + 1) if c not in lab.values()]
    if not RESIDUAL or not free:
        return []
    up = np.asarray(up_cam, float)
    up = up / np.linalg.norm(up)
    depth = np.asarray(depth, float)
    named = [i for i in lab] + [i for i in seen if i not in lab]
    masks = np.zeros(depth.shape, bool)
    kept = np.zeros(depth.shape, bool)
    for i in named:
        masks |= regs[i].mask
        kept |= pieces[i]
    table = _table_height(masks, depth, camera, up)
    if not np.isfinite(table):
        return []
    hh = heights(depth, camera, up)
    with np.errstate(invalid="ignore"):
        above = hh > table + RES_ABOVE
    # one labelling over the free points above the table and the named pieces' points above it:
    # a cluster joined to most of a named piece is a part of that object
    lab_img = clusters(depth, above)
    touch = set()
    for i in named:
        ks = lab_img[pieces[i] & above]
        ks = ks[ks > 0]
        if len(ks):
            cnt = np.bincount(ks)
            k = int(np.argmax(cnt))
            if cnt[k] >= RES_TOUCH * len(ks):
                touch.add(k)
    cand = above & ~kept
    # the structures the clusters belong to, joined across larger depth steps: a cluster that is a
    # piece of something taller than any object (an arm, the robot's body beside the table) is not one
    coarse = clusters(depth, cand, RES_JUMP_COARSE) if RES_TALL > 0 else None
    ids, counts = np.unique(lab_img[cand], return_counts=True)
    min_px = RES_MIN_PX * (depth.shape[1] / 320.0) ** 2
    cands = []
    for k, n in zip(ids, counts):
        if k == 0 or k in touch or n < min_px:
            continue
        m = cand & (lab_img == k)
        if RES_BORDER and _at_border(m, RES_BORDER):
            continue
        if standing_share(m, depth, camera, up, hh, table) < RES_STAND:
            continue
        if coarse is not None and _tallest(m, coarse, hh) - table > RES_TALL:
            continue
        # the table around the cluster (the other points above it and the named masks kept out) is
        # the table the named regions stand on: not the floor beyond its edge under an arm
        others = masks | (above & ~m)
        if RES_LOCAL and not abs(S.table_height(m, depth, camera, up, others)[0] - table) <= RES_TABLE_TOL:
            continue
        ev = S.describe(m, depth, camera, up, others=others)
        if not (np.isfinite(ev.top) and np.isfinite(ev.extent)):
            continue
        ll = S.shape_loglik(ev)
        sc = np.zeros(len(OBJECT_NAMES))
        for d in raw_dets:
            inter = np.count_nonzero(d.mask & m)
            if inter and inter / np.count_nonzero(d.mask | m) >= S.REGION_IOU:
                sc[d.label - 1] = max(sc[d.label - 1], d.score)
        cands.append((m, ev, ll, sc, np.log(np.maximum(sc, floor)) + ll))
    # the clusters in the order of their best class's lead over the others: the clearest first
    out = []
    for m, ev, ll, sc, tot in sorted(cands, key=lambda t: -(np.max(t[4]) - np.sort(t[4])[-2])):
        if not free:
            break
        c = max(free, key=lambda c: tot[c - 1])
        if not S._height_fits(ev.top, OBJECT_NAMES[c - 1]) or ll[c - 1] < -RES_LL:
            continue
        rivals = [k - 1 for k in free if k != c] if RES_MARGIN_FREE else [k for k in range(len(tot)) if k != c - 1]
        if rivals and tot[c - 1] - np.max(tot[rivals]) < RES_MARGIN:
            continue
        ys, xs = np.nonzero(m)
        box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)
        out.append((S.Region(m, box, sc, _trust(tot, c - 1)), ev, ll, c))
        free.remove(c)
    return out
