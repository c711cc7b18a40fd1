"""Mask R-CNN detection rate and error rate, as the paper defines them, per
test condition, against the visible share, with the first weights beside.

Test renders (``perception.dataset``; their own seeds, never used in
training; cached under ``datasets/det_test_<condition>_n<renders>/`` (a set of
another size is another set: the renders depend on the count), rendered on first
use: random subsets of the seven objects, half of them with Baxter's arms at
random joint positions, 320x240):

=====================  ============  ===========  ====
condition              appearance    camera       seed
=====================  ============  ===========  ====
catalogue_head         catalogue     head (58.5)  9001
heldout_head           heldout hues  head         9002
swap_head              swapped       head         9003
catalogue_pitch30      catalogue     pitch30      9004
catalogue_pitch60      catalogue     pitch60      9005
occluded_head          catalogue     head         9006
table_head             catalogue     head         9007
=====================  ============  ===========  ====

``occluded_head`` is the partial-occlusion set (``dataset --occlude``, arms
out in 70 % of the renders): objects placed in front of each other and an
arm pose chosen to hide part of them, so that many objects are 50-90 %
visible; it is not in the default ``--conditions`` (run it with
``--conditions occluded_head``).

``table_head`` (session 4) places the objects over the whole table front the arms
reach (``dataset --region table``: base x 0.45-0.85 m), also nearer the robot
than the scenes' region, where the first RGB-D weights had never seen an
object; not in the default ``--conditions`` either. ``--data-dirs`` evaluates
on other rendered sets (e.g. a validation set), named after their folders.

``heldout``: objects painted in hues the training renders never had
(``dataset.HELDOUT_HUE``); ``swap``: every object in another object's
catalogue colour (a detector that names by paint fails there).

Each ground-truth object with at least 20 visible pixels counts; a
detection (score >= 0.5, best per class) matches the unmatched object of
highest mask IoU >= 0.5.

* detection rate = matched ("classified") objects / ground-truth objects
* error rate (wrong labels) = matched objects with the wrong class / matched
* false positives (detections that match no object) per image
* the visible share of every object: the share of its silhouette (the mesh
  splatted at its true pose, the image border extended so that cut-off
  parts count as hidden) that the segmentation shows; detection rate per
  visible-share bucket (``visible_share.png``, the 50-90 % bucket printed).

The ``+shape`` rows name the objects as the initializer does
(``perception.shape_labels``: the detector's scores of every class combined
with the depth's shape evidence, top height, extent and roundness, against
the catalogue; each object once); ``--noise-seed`` adds Kinect noise to the
depth. The ``new`` rows are the RGB-D, colour-randomised weights
(``models/maskrcnn_rgbd.pt``), the baseline rows the first weights (the
default ``models/maskrcnn_tiny.pt``, trained on the catalogue colours from
the head camera only), ``both+shape`` the two together (``detector.Ensemble``:
every raw detection of both, named by the shape labels), the chance row
a detector that names a matched object at random (error 6/7).

    python -m tradedctl.experiments.detection
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import torch
from scipy.ndimage import binary_closing, binary_erosion
from tqdm import tqdm

from tradedctl import PACKAGE_ROOT
from tradedctl.perception.dataset import generate, load_shards
from tradedctl.perception.detector import Detector, Ensemble, detection_rates, match_detections
from tradedctl.perception.shape_labels import label_by_shape
from tradedctl.scene.camera import CameraModel
from tradedctl.scene import workspace
from tradedctl.scene.catalogue import OBJECT_NAMES

PAPER = {"detection_rate": 92.73, "error_rate": 0.16, "images": 4798}
CONDITIONS = {
    "catalogue_head": ("catalogue", "head", 9001),
    "heldout_head": ("heldout", "head", 9002),
    "swap_head": ("swap", "head", 9003),
    "catalogue_pitch30": ("catalogue", "pitch30", 9004),
    "catalogue_pitch60": ("catalogue", "pitch60", 9005),
    "occluded_head": ("catalogue", "head", 9006),
    "table_head": ("catalogue", "head", 9007),
}
#: Conditions whose objects stand elsewhere than the scenes' region (``dataset.REGIONS``).
REGION = {"table_head": "table"}
#: Conditions rendered with ``dataset.generate(occlude=True)`` and this share of renders with arms out.
OCCLUDED = {"occluded_head": 0.7}
DEFAULT_CONDITIONS = ("catalogue_head", "heldout_head", "swap_head", "catalogue_pitch30", "catalogue_pitch60")
BASELINE = PACKAGE_ROOT / "models" / "maskrcnn_tiny.pt"
NEW = PACKAGE_ROOT / "models" / "maskrcnn_rgbd.pt"
BUCKETS = np.array([0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.01])


def visible_shares(seg, T_base_camera, poses, camera: CameraModel, pad: int = 160, ss: int = 2) -> dict:
    """{class id: visible share in [0, 1]} of the objects in one render (see module doc): the
    object's visible pixels over the area of its unoccluded silhouette (12000 mesh points splatted
    at ``ss``-times the resolution and closed, boundary sub-pixels counted half, the border extended by ``pad`` pixels so that the
    parts outside the image count as hidden)."""
    from tradedctl.geometry import invert
    from tradedctl.perception.registration import model_points
    out = {}
    T_cam_base = invert(np.asarray(T_base_camera, float))
    h, w = seg.shape
    H, W = (h + 2 * pad) * ss, (w + 2 * pad) * ss
    for k, name in enumerate(OBJECT_NAMES):
        T = poses[k]
        if not np.all(np.isfinite(T)):
            continue
        cid = k + 1
        Tc = T_cam_base @ T
        P = model_points(name, 12000, 2) @ Tc[:3, :3].T + Tc[:3, 3]
        P = P[P[:, 2] > 0.05]
        uv = camera.project(P)
        u = np.floor((uv[:, 0] + 0.5 + pad) * ss).astype(int)
        v = np.floor((uv[:, 1] + 0.5 + pad) * ss).astype(int)
        ok = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        sil = np.zeros((H, W), bool)
        sil[v[ok], u[ok]] = True
        sil = binary_closing(sil, iterations=2) | sil
        # the boundary sub-pixels are half covered on average (a point rounds to the sub-pixel
        # that holds it): count them half
        edge = np.count_nonzero(sil & ~binary_erosion(sil))
        area = (sil.sum() - 0.5 * edge) / float(ss * ss)
        out[cid] = float(min(1.0, np.count_nonzero(seg == cid) / area)) if area else 0.0
    return out


def evaluate(det: Detector, data, n: int, progress=True, shape: bool = False, noise_seed=None,
             floor=None) -> dict:
    """Counts of one detector on the first ``n`` renders of ``data``. ``shape``: name the
    objects as the initializer does (``shape_labels``: detector scores and the depth's shape
    evidence, with the render's camera pose); ``noise_seed``: add Kinect noise to the depth;
    ``floor``: the shape labels' detector-score floor (default ``shape_labels.SCORE_FLOOR``)."""
    rgb, seg, depth, Tc, poses = load_shards(data, ("rgb", "seg", "depth", "T_base_camera", "poses"))
    rgb, seg, depth, Tc, poses = rgb[:n], seg[:n], depth[:n], Tc[:n], poses[:n]
    h, w = seg.shape[1:]
    cam0 = CameraModel().scaled(CameraModel().width // w)
    counts, per_class, vis = [], {c: {"gt": 0, "classified": 0, "wrong": 0} for c in OBJECT_NAMES}, []
    rng = np.random.default_rng(noise_seed) if noise_seed is not None else None
    for i in tqdm(range(len(rgb)), desc="detection", disable=not progress):
        d = depth[i] if rng is None else cam0.add_noise(depth[i], rng)
        if shape:
            up = np.asarray(Tc[i])[:3, :3].T @ np.array([0.0, 0.0, 1.0])
            dets = label_by_shape(det.raw(rgb[i], d), d, cam0, up, det.score_threshold,
                                  **({} if floor is None else {"floor": floor}))
        else:
            dets = det.detect(rgb[i], d)
        c = match_detections(dets, seg[i])
        counts.append(c)
        shares = visible_shares(seg[i], Tc[i], poses[i], cam0.with_pose(Tc[i]))
        for g, m in c["pairs"]:
            p = per_class[OBJECT_NAMES[g - 1]]
            p["gt"] += 1
            if m:
                p["classified"] += 1
                p["wrong"] += int(m != g)
            vis.append((shares.get(g, 1.0), int(m != 0), int(m != 0 and m != g), float(poses[i][g - 1][0, 3])))
    tot = detection_rates(counts)
    tot["per_class"] = per_class
    tot["visible"] = vis
    return tot


def bucket_rates(vis) -> list:
    """[(lo, hi, n, detection %)] per visible-share bucket."""
    v = np.array([x[0] for x in vis]) if vis else np.zeros(0)
    d = np.array([x[1] for x in vis]) if vis else np.zeros(0)
    out = []
    for lo, hi in zip(BUCKETS[:-1], BUCKETS[1:]):
        sel = (v >= lo) & (v < hi)
        out.append((float(lo), float(min(hi, 1.0)), int(sel.sum()),
                    100.0 * float(d[sel].mean()) if sel.any() else float("nan")))
    return out


def share_rate(vis, lo=0.5, hi=0.9):
    sel = [x for x in vis if lo <= x[0] < hi]
    return (100.0 * sum(x[1] for x in sel) / len(sel) if sel else float("nan")), len(sel)


def main(argv=None):
    ap = argparse.ArgumentParser(description="Mask R-CNN detection / error rate per test condition")
    ap.add_argument("--n", type=int, default=200, help="renders per condition")
    ap.add_argument("--conditions", default=",".join(DEFAULT_CONDITIONS))
    ap.add_argument("--out", default="results/detection")
    ap.add_argument("--weights", default=str(NEW), help="the detector under test")
    ap.add_argument("--baseline", default=str(BASELINE), help="'' for none")
    ap.add_argument("--score", type=float, default=0.5)
    ap.add_argument("--floor", type=float, default=None,
                    help="the shape labels' detector-score floor (default shape_labels.SCORE_FLOOR)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--noise-seed", type=int, default=None, help="add Kinect depth noise (this seed)")
    ap.add_argument("--no-shape", action="store_true", help="leave out the '+shape' rows")
    ap.add_argument("--rows", default="", help="only these rows, e.g. new,new+shape,baseline")
    ap.add_argument("--data-dirs", default="",
                    help="comma list of rendered sets to evaluate as well (named after their folders)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    n = 20 if a.quick else a.n
    conds = [c for c in a.conditions.split(",") if c]
    dirs = {Path(d).name: Path(d) for d in a.data_dirs.split(",") if d}
    conds += list(dirs)
    models = [("new", a.weights, False)] + ([] if a.no_shape else [("new+shape", a.weights, True)])
    if a.baseline:
        models += [("baseline", a.baseline, False)] + ([] if a.no_shape else [("base+shape", a.baseline, True)])
        if not a.no_shape:
            models += [("both+shape", (a.weights, a.baseline), True)]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res = {}
    if a.rows:
        models = [m for m in models if m[0] in a.rows.split(",")]
    tags = [m[0] for m in models]
    main_tag = next((t for t in ("new+shape", "new") if t in tags), tags[0] if tags else "new")
    for c in conds:
        if c in dirs:
            data = dirs[c]
        else:
            app, cam, seed = CONDITIONS[c]
            # keyed by the count: a render depends on the size of the set it was drawn in
            data = Path(f"datasets/det_test_{c}_n{n}")
        if not (data / "meta.json").is_file() and c not in dirs:
            if c in OCCLUDED:
                generate(data, n, seed, p_arms=OCCLUDED[c], appearance=app, camera=cam, occlude=True)
            else:
                generate(data, n, seed, appearance=app, camera=cam, region=REGION.get(c, "placement"))
        for tag, wpath, shape in models:
            if isinstance(wpath, tuple):
                det = Ensemble([Detector.load(w) for w in wpath], score_threshold=a.score)
            else:
                det = Detector.load(wpath or None, score_threshold=a.score)
            res[(c, tag)] = evaluate(det, data, n, shape=shape, noise_seed=a.noise_seed, floor=a.floor)
    print(f"detection: {n} test renders per condition (own seeds), score >= {a.score}, depth noise "
          f"{'Kinect, seed %d' % a.noise_seed if a.noise_seed is not None else 'none'}; "
          f"new = {a.weights}, baseline = {a.baseline or '-'}")
    head = f"{'condition':20s}{'model':>10s}{'detection %':>13s}{'wrong %':>9s}{'wrong':>7s}{'fp/img':>8s}" \
           f"{'vis50-90 %':>12s}{'objects':>9s}"
    print(head)
    print(f"{'paper':20s}{'':>10s}{PAPER['detection_rate']:13.2f}{PAPER['error_rate']:9.2f}")
    rows = []
    for c in conds:
        for tag, *_ in models:
            t = res[(c, tag)]
            sr, sn = share_rate(t["visible"])
            fp = t["false_pos"] / max(1, t["images"])
            rows.append([c, tag, t["detection_rate"], t["error_rate"], t["wrong"], fp, sr, sn, t["gt"]])
            print(f"{c:20s}{tag:>10s}{t['detection_rate']:13.2f}{t['error_rate']:9.2f}{t['wrong']:7d}{fp:8.3f}"
                  f"{sr:8.1f} ({sn:3d}){t['gt']:7d}")
        print(f"{c:20s}{'chance':>10s}{'':>13s}{100 * 6 / 7:9.2f}")
    print(f"per object ({main_tag}): detection % / wrong %")
    print(f"{'':20s}" + "".join(f"{n_[:9]:>10s}" for n_ in OBJECT_NAMES))
    for c in conds:
        pc = res[(c, main_tag)]["per_class"]
        cells = []
        for name in OBJECT_NAMES:
            p = pc[name]
            dr = 100.0 * p["classified"] / p["gt"] if p["gt"] else float("nan")
            er = 100.0 * p["wrong"] / p["classified"] if p["classified"] else 0.0
            cells.append(f"{dr:5.1f}/{er:<4.1f}")
        print(f"{c:20s}" + "".join(f"{x:>10s}" for x in cells))
    allv = {tag: sum((res[(c, tag)]["visible"] for c in conds), []) for tag, *_ in models}
    print("detection % against the visible share (all conditions):")
    for tag, *_ in models:
        print(f"  {tag:9s}" + "  ".join(f"[{lo:.1f},{hi:.1f}): {r:5.1f} (n={k})"
                                         for lo, hi, k, r in bucket_rates(allv[tag])))
    x0 = workspace.PLACEMENT_X[0]
    print(f"the same, objects inside / nearer the robot than the scenes' placement region (base x >= {x0} m):")
    for tag, *_ in models:
        for side, sel in (("inside", lambda v: v[3] >= x0), ("nearer", lambda v: v[3] < x0)):
            sub = [v for v in allv[tag] if sel(v)]
            if sub:
                print(f"  {tag:9s} {side:6s} " + "  ".join(f"[{lo:.1f},{hi:.1f}): {r:5.1f} (n={k})"
                                                         for lo, hi, k, r in bucket_rates(sub)))
    with open(out / "detection.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["condition", "model", "detection_rate", "error_rate", "wrong", "false_pos_per_image",
                     "detection_vis50_90", "n_vis50_90", "objects"])
        for r in rows:
            wr.writerow([r[0], r[1]] + [f"{x:.3f}" if isinstance(x, float) else x for x in r[2:]])
    with open(out / "visible_share.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["model", "share_lo", "share_hi", "objects", "detection_rate"])
        for tag, *_ in models:
            for lo, hi, k, r in bucket_rates(allv[tag]):
                wr.writerow([tag, lo, hi, k, f"{r:.2f}"])
    (out / "detection.json").write_text(json.dumps(
        {f"{c}/{tag}": {k: v for k, v in res[(c, tag)].items() if k != "visible"} for c, tag in res},
        indent=2) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for tag, *_ in models:
        b = bucket_rates(allv[tag])
        ax.plot([(lo + hi) / 2 * 100 for lo, hi, _, _ in b], [r for *_, r in b], "o-", label=tag)
    ax.axvspan(50, 90, color="0.9", zorder=0)
    ax.axhline(90, color="k", ls=":", lw=0.8)
    ax.set_xlabel("visible share of the object (%)")
    ax.set_ylabel("detection rate (%)")
    ax.set_ylim(0, 101)
    ax.legend(loc="lower right")
    ax.set_title(f"detection against visible share ({', '.join(conds)})", fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "visible_share.png", dpi=120)
    plt.close(fig)
    for c in conds:
        t = res[(c, main_tag)]
        print(f"RESULT {main_tag} {c} detection_rate={t['detection_rate']:.2f} error_rate={t['error_rate']:.2f} "
              f"wrong={t['wrong']} objects={t['gt']} images={t['images']}")
    # the last RESULT line is all numbers (test_experiments parses it): the main row, all conditions pooled
    pool = detection_rates([{k: res[(c, main_tag)][k] for k in ("gt", "classified", "correct", "wrong", "false_pos")}
                            for c in conds]) if conds and main_tag in tags else None
    if pool:
        print(f"RESULT detection_rate={pool['detection_rate']:.2f} error_rate={pool['error_rate']:.2f} "
              f"wrong={pool['wrong']} objects={pool['gt']} conditions={len(conds)}")


if __name__ == "__main__":
    main()
