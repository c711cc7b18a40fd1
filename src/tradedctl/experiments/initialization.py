"""Table I's ``mask`` and ``mesh`` columns and the initialisation time.

Renders held-out scenes with all seven objects (seeded, Kinect depth noise
on, arms at the start pose as in the paper's evaluation images), runs the
full initialiser (Mask R-CNN -> masked cloud -> ``mask_pose`` /
``mesh_pose``) on each frame and scores every object that is visible
(>= 100 ground-truth pixels) against the sim's ground truth with the
YCB-Video toolbox rules (``perception.metrics``): the paper's separate
translation (t) and rotation (R) accuracies as AUCs, the ADD-S AUC and the
<2 cm share; a missed object counts as an infinite error. The MEAN row is
the mean over the seven classes (as Table I). The time is the wall time
of one ``find`` call for the seven objects (detection + registration),
median over the scenes, in this process (one thread); its CPU time is
printed too, since on the shared machine the wall time mostly measures
the other users' load (the load average is printed with it).

Conditions (issue 17; ``--conditions``, scenes seeded by ``--seed`` and the
condition's index, appearance and camera as ``perception.dataset``):
``catalogue_head`` (the paper's setting), ``heldout_head`` (objects painted
in hues never rendered in training), ``catalogue_pitch30`` /
``catalogue_pitch60`` (the camera pitched 30 / 60 deg; the up prior takes
the camera's actual pose, as the node takes it from tf). Beside ADD-S, the
rotation error modulo each object's declared symmetry
(``metrics.rotation_error``, degrees; a miss counts as 180) and ADD for
the asymmetric objects (``metrics.add_or_adds``); the rotation of the cup,
teapot and jug is also split by whether the true pose shows the handle /
spout to the camera (``feature_seen``: where it is hidden, no view tells
the yaw within the run of yaws that keep it hidden). Every condition is run
with the RGB-D weights (``models/maskrcnn_rgbd.pt``, ``--weights``) and the
baseline (the first, default weights ``models/maskrcnn_tiny.pt``;
``--baseline ''`` skips it).

    python -m tradedctl.experiments.initialization --seed 0
"""
from __future__ import annotations

import argparse
import csv
import os
import statistics
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from tradedctl.geometry import invert
from tradedctl.perception import metrics as M
from tradedctl.perception import registration
from tradedctl.perception.initializer import GroundTruthDetector, ObjectInitializer
from tradedctl.scene.catalogue import ASYMMETRIC, OBJECT_NAMES, spec

#: Table I of the paper: mask t, mesh t, mesh R, mesh ADD-S AUC, mesh <2cm.
PAPER = {
    "cube": (89.1, 90.3, 96.0, 93.8, 100.0),
    "sphere": (76.1, 79.2, 97.0, 88.6, 100.0),
    "lego_toy": (66.7, 80.2, 90.2, 90.8, 99.3),
    "teapot": (77.8, 80.0, 90.7, 88.2, 100.0),
    "cup": (90.9, 90.2, 95.0, 92.9, 100.0),
    "jug": (69.8, 77.3, 90.2, 84.6, 98.8),
    "bowl": (69.3, 70.4, 84.4, 80.4, 78.7),
    "MEAN": (77.1, 81.1, 91.9, 88.5, 96.7),
}
COLS = ("mask_t", "mesh_t", "mesh_R", "mesh_auc", "mesh_lt2cm")
MIN_PIXELS = 100


CONDITIONS = {"catalogue_head": ("catalogue", "head"), "heldout_head": ("heldout", "head"),
              "swap_head": ("swap", "head"), "catalogue_pitch30": ("catalogue", "pitch30"),
              "catalogue_pitch60": ("catalogue", "pitch60")}
BASELINE = Path(__file__).resolve().parents[3] / "models" / "maskrcnn_tiny.pt"
NEW = Path(__file__).resolve().parents[3] / "models" / "maskrcnn_rgbd.pt"
MISS_DEG = 180.0


def evaluate(n_scenes: int, seed: int, gt_masks: bool = False, weights=None, noise: bool = True,
             progress: bool = True, condition: str = "catalogue_head", world=None) -> dict:
    from tradedctl.perception.dataset import random_appearance, random_camera_pose
    from tradedctl.scene.camera import CameraModel
    from tradedctl.sim.world import World
    torch.set_num_threads(1)
    appearance, camera_mode = CONDITIONS[condition]
    if gt_masks:
        det = GroundTruthDetector()
    else:
        from tradedctl.perception.detector import Detector
        det = Detector.load(weights)
    world = world or World(seed=seed, noise=noise)
    base_cam = CameraModel()
    init = ObjectInitializer(det, camera=world.camera, mesh_kwargs={"upright": True})
    errs = {n: {c: [] for c in ("mask_t", "mesh_t", "mesh_R", "mesh_adds", "rot", "add", "feature_seen",
                                "mask_adds", "mask_rot", "mask_add")} for n in OBJECT_NAMES}
    times, det_times, reg_times, cpu_times, missed, wrong = [], [], [], [], 0, 0
    for i in tqdm(range(n_scenes), desc=f"initialization {condition}", disable=not progress):
        rng = np.random.default_rng([seed, i, 17])
        T_cam = random_camera_pose(rng, camera_mode)
        world.camera = base_cam if T_cam is None else base_cam.with_pose(T_cam)
        poses = world.set_scene(list(OBJECT_NAMES), seed=seed * 100_003 + i)
        world.set_appearance(**random_appearance(rng, appearance))
        f = world.render()
        det.seg = f.seg  # only used by the ground-truth 'detector'
        res = init.find(f.rgb, f.depth, camera=f.camera)
        if i > 0 or n_scenes == 1:   # the first call warms caches
            times.append(res.seconds)
            det_times.append(res.detect_s)
            reg_times.append(res.register_s)
            cpu_times.append(res.cpu_s)
        found = res.by_name()
        T_cam_base = invert(f.camera.T_base_camera)
        for name in OBJECT_NAMES:
            if np.count_nonzero(f.seg == spec(name).class_id) < MIN_PIXELS:
                continue  # not visible: no camera-based method can initialise it
            T_gt = T_cam_base @ poses[name]
            o = found.get(name)
            pts = registration.model_points(name)
            if o is None:
                missed += 1
            elif M.t_error(o.T_mesh, T_gt) > 0.05:
                wrong += 1        # named so, but found somewhere else: another object's mask
            e = errs[name]
            e["mask_t"].append(M.t_error(o.T_mask if o else None, T_gt))
            e["mesh_t"].append(M.t_error(o.T_mesh if o else None, T_gt))
            e["mesh_R"].append(M.r_error(pts, o.T_mesh if o else None, T_gt))
            e["mesh_adds"].append(M.add_s(pts, o.T_mesh if o else None, T_gt))
            e["rot"].append(M.rotation_error(name, o.T_mesh, T_gt) if o else MISS_DEG)
            e["feature_seen"].append(feature_seen(name, T_gt, f.seg, f.depth, f.camera))
            # the trivial baseline: mask_pose (the centroid + 2 cm, no rotation in the camera frame)
            e["mask_adds"].append(M.add_s(pts, o.T_mask if o else None, T_gt))
            e["mask_rot"].append(M.rotation_error(name, o.T_mask, T_gt) if o else MISS_DEG)
            e["mask_add"].append(M.add_or_adds(name, pts, o.T_mask if o else None, T_gt))
            e["add"].append(M.add_or_adds(name, pts, o.T_mesh if o else None, T_gt))
    world.set_appearance()
    world.camera = base_cam
    rows = {}
    for name in OBJECT_NAMES:
        e = errs[name]
        rows[name] = (M.auc(e["mask_t"]), M.auc(e["mesh_t"]), M.auc(e["mesh_R"]), M.auc(e["mesh_adds"]),
                      M.lt2cm(e["mesh_adds"]), len(e["mesh_adds"]))
    have = [n for n in OBJECT_NAMES if rows[n][5] > 0]
    rows["MEAN"] = tuple(float(np.mean([rows[n][k] for n in have])) for k in range(5)) + (
        sum(rows[n][5] for n in have),)
    return {"rows": rows, "errors": errs, "times": times, "det_times": det_times, "reg_times": reg_times,
            "cpu_times": cpu_times,
            "missed": missed, "wrong": wrong, "world": world}


#: A feature (handle, spout) counts as seen in the true pose when this share of its points is visible.
FEATURE_SEEN_SHARE = 0.03


def feature_seen(name, T_gt, seg, depth, camera):
    """The share of ``name``'s symmetry-breaking feature points (``registration.feature_index``;
    NaN for an object without) that the camera sees in the true pose: facing it, projecting onto
    the object's own ground-truth pixels, at the measured depth (1.5 cm). A hidden handle leaves
    the yaw to the view's ambiguity; the rotation rows are split by it."""
    fs = registration.feature_surface(name)
    if fs is None:
        return float("nan")
    P = fs[0] @ T_gt[:3, :3].T + T_gt[:3, 3]
    N = fs[1] @ T_gt[:3, :3].T
    uv = camera.project(P)
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    h, w = depth.shape
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h) & (np.einsum("ij,ij->i", N, P) < 0)
    seen = np.zeros(len(P), bool)
    seen[ok] = (seg[v[ok], u[ok]] == spec(name).class_id) & (np.abs(depth[v[ok], u[ok]] - P[ok, 2]) < 0.015)
    return float(seen.mean())


def median_p90(values) -> tuple:
    """(median, 90th percentile) of ``values``, NaN for none."""
    v = np.asarray(values, float)
    return (float(np.median(v)), float(np.percentile(v, 90))) if len(v) else (float("nan"), float("nan"))


def rotation_rows(errs) -> dict:
    """{name: (median, p90, n)} of the rotation error modulo symmetry (degrees)."""
    return {name: median_p90(errs[name]["rot"]) + (len(errs[name]["rot"]),) for name in OBJECT_NAMES}


def condition_row(condition, label, found, wrong, errs, adds="mesh_adds", add="add", rot="rot") -> list:
    """One row of the condition table: found %, wrong labels, ADD-S AUC and < 2 cm over every
    object, ADD AUC, and the pooled rotation median / p90 (``catalogue.ASYMMETRIC``), from the
    ``errs`` columns named ``adds`` / ``add`` / ``rot``."""
    alls = sum((errs[k][adds] for k in OBJECT_NAMES), [])
    alla = sum((errs[k][add] for k in OBJECT_NAMES), [])
    rot4 = sum((errs[k][rot] for k in ASYMMETRIC), [])
    return [condition, label, found, wrong, M.auc(alls), M.lt2cm(alls), M.auc(alla), *median_p90(rot4)]


def print_condition_row(row, note: str = ""):
    print(f"{row[0]:20s}{row[1]:>9s}{row[2]:9.1f}{row[3]:6d}{row[4]:10.1f}{row[5]:8.1f}{row[6]:9.1f}"
          f"{row[7]:8.1f}{row[8]:8.1f}" + note)


def print_table(rows):
    head = f"{'':12s}" + "".join(f"{c:>11s}" for c in COLS) + f"{'n':>6s}"
    print(head)
    p = PAPER["MEAN"]
    print(f"{'paper MEAN':12s}" + "".join(f"{v:11.1f}" for v in p) + f"{'':>6s}")
    for name in list(OBJECT_NAMES) + ["MEAN"]:
        r = rows[name]
        print(f"{name:12s}" + "".join(f"{v:11.1f}" for v in r[:5]) + f"{r[5]:6d}")


def plot(errs, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for name in OBJECT_NAMES:
        th, acc = M.accuracy_curve(errs[name]["mesh_adds"])
        ax[0].plot(th * 100, acc, label=f"{name} (AUC {M.auc(errs[name]['mesh_adds']):.1f})")
    allm = sum((errs[n]["mesh_adds"] for n in OBJECT_NAMES), [])
    allt = sum((errs[n]["mask_t"] for n in OBJECT_NAMES), [])
    th, acc = M.accuracy_curve(allm)
    ax[1].plot(th * 100, acc, label="mesh_pose ADD-S")
    th, acc = M.accuracy_curve(sum((errs[n]["mesh_t"] for n in OBJECT_NAMES), []))
    ax[1].plot(th * 100, acc, label="mesh_pose t")
    th, acc = M.accuracy_curve(allt)
    ax[1].plot(th * 100, acc, label="mask_pose t")
    for a, t in zip(ax, ("mesh_pose ADD-S per object", "all objects")):
        a.set_xlabel("threshold (cm)")
        a.set_ylabel("accuracy (%)")
        a.set_xlim(0, 10)
        a.set_ylim(0, 101)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="lower right")
        a.set_title(t)
    fig.tight_layout()
    fig.savefig(out / "accuracy_threshold.png", dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description="Table I mask/mesh columns and the initialisation time")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/initialization")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenes", type=int, default=20, help="scenes per condition")
    ap.add_argument("--conditions", default="catalogue_head,heldout_head,catalogue_pitch30,catalogue_pitch60")
    ap.add_argument("--gt-masks", action="store_true", help="ground-truth masks instead of Mask R-CNN")
    ap.add_argument("--weights", default=str(NEW))
    ap.add_argument("--baseline", default=str(BASELINE), help="baseline weights ('' for none)")
    ap.add_argument("--no-noise", action="store_true")
    a = ap.parse_args(argv)
    n = 3 if a.quick else a.scenes
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    conds = [c for c in a.conditions.split(",") if c]
    models = [("new", a.weights)] + ([("baseline", a.baseline)] if a.baseline and not a.gt_masks else [])
    results, world = {}, None
    for ci, c in enumerate(conds):
        for tag, wts in models:
            r = evaluate(n, a.seed * 10 + ci, a.gt_masks, wts, not a.no_noise, condition=c, world=world)
            world = r.pop("world")
            results[(c, tag)] = r
    print(f"initialization: {n} scenes x 7 objects per condition, seed {a.seed} (+ condition index), "
          f"{'ground-truth masks' if a.gt_masks else 'Mask R-CNN masks'}, noise {not a.no_noise}")
    print(f"{'condition':20s}{'model':>9s}{'found %':>9s}{'wrong':>6s}{'ADD-S AUC':>10s}{'<2cm %':>8s}"
          f"{'ADD AUC':>9s}{'rot med':>8s}{'rot p90':>8s}  (rotation: teapot, jug, cup, lego_toy)")
    csv_rows = []
    for c in conds:
        for tag, _ in models:
            r = results[(c, tag)]
            e = r["errors"]
            nvis = len(sum((e[k]["mesh_adds"] for k in OBJECT_NAMES), []))
            found = 100.0 * (nvis - r["missed"]) / nvis if nvis else float("nan")
            rows_c = [(condition_row(c, tag, found, r["wrong"], e), "")]
            if tag == "new":
                rows_c.append((condition_row(c, "mask_pose", found, r["wrong"], e, "mask_adds", "mask_add",
                                             "mask_rot"), "  (trivial baseline: the same masks, no registration)"))
            for row, note in rows_c:
                csv_rows.append(row)
                print_condition_row(row, note)
    print("rotation error modulo symmetry per object (new model), median / p90 deg (n):")
    print(f"{'':20s}" + "".join(f"{k[:10]:>16s}" for k in OBJECT_NAMES))
    for c in conds:
        rr = rotation_rows(results[(c, "new")]["errors"])
        print(f"{c:20s}" + "".join(f"{rr[k][0]:6.1f}/{rr[k][1]:5.1f} ({rr[k][2]:2d})" for k in OBJECT_NAMES))
    print("cup, teapot, jug by whether the true pose shows the handle / spout (>= "
          f"{100 * FEATURE_SEEN_SHARE:.0f} % of its points seen): rotation median / p90 deg (n); found only")
    for c in conds:
        e = results[(c, "new")]["errors"]
        line = []
        for k in ("cup", "teapot", "jug"):
            r = np.asarray(e[k]["rot"], float)
            fs = np.asarray(e[k]["feature_seen"], float)
            for tag, sel in (("seen", fs >= FEATURE_SEEN_SHARE), ("hidden", fs < FEATURE_SEEN_SHARE)):
                v = r[sel & (r < MISS_DEG)]
                line.append(f"{k} {tag} " + ("{:.1f}/{:.1f}".format(*median_p90(v)) + f" ({len(v)})"
                                             if len(v) else "- (0)"))
        print(f"{c:20s}" + "  ".join(line))
    main_c = conds[0]
    r = results[(main_c, "new")]
    rows = r["rows"]
    print(f"Table I columns, {main_c}, new model:")
    print_table(rows)
    plot(r["errors"], out)
    with open(out / "table.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["object"] + list(COLS) + ["n"] + ["paper_" + c for c in COLS])
        for name in list(OBJECT_NAMES) + ["MEAN"]:
            w.writerow([name] + [f"{v:.2f}" for v in rows[name][:5]] + [rows[name][5]] + list(PAPER[name]))
    with open(out / "conditions.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["condition", "model", "found_pct", "wrong", "adds_auc", "lt2cm", "add_auc", "rot_med_4",
                    "rot_p90_4"])
        for row in csv_rows:
            w.writerow([row[0], row[1]] + [f"{x:.2f}" if isinstance(x, float) else x for x in row[2:]])
    with open(out / "rotation.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["condition", "object", "rot_median_deg", "rot_p90_deg", "n"])
        for c in conds:
            for k, v in rotation_rows(results[(c, "new")]["errors"]).items():
                w.writerow([c, k, f"{v[0]:.2f}", f"{v[1]:.2f}", v[2]])
    med = statistics.median(r["times"]) if r["times"] else float("nan")
    md = statistics.median(r["det_times"]) if r["det_times"] else float("nan")
    mr = statistics.median(r["reg_times"]) if r["reg_times"] else float("nan")
    mc = statistics.median(r["cpu_times"]) if r["cpu_times"] else float("nan")
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"init time, 7 objects ({main_c}): median {med:.3f} s wall (detection {md:.3f} s, registration "
          f"{mr:.3f} s), {mc:.3f} s CPU (~ wall on an idle core), load average {load:.1f} on "
          f"{os.cpu_count()} cores; paper 1-16 s; missed {r['missed']}")
    m = rows["MEAN"]
    print(f"RESULT mask_t={m[0]:.2f} mesh_t={m[1]:.2f} mesh_R={m[2]:.2f} mesh_auc={m[3]:.2f} "
          f"mesh_lt2cm={m[4]:.2f} init_s_7={med:.3f} detect_s_7={md:.3f} register_s_7={mr:.3f} "
          f"init_cpu_s_7={mc:.3f} load_avg={load:.2f} "
          f"instances={m[5]} missed={r['missed']} scenes={n}")


if __name__ == "__main__":
    main()
