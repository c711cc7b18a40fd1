"""Mask R-CNN detection rate and error rate, as the paper defines them.

Held-out renders (a fresh seed, never used in training; cached under
``datasets/det_eval_s<seed>_n<n>/``, rendered by ``perception.dataset``
on first use: random subsets of the seven objects, half of them with
Baxter's arms at random joint positions in view, head camera at the
detector's working resolution 320x240). Each ground-truth object with at
least 20 visible pixels counts; a detection (score >= 0.5, best per class)
matches the unmatched object of highest mask IoU >= 0.5.

* detection rate = matched ("classified") objects / ground-truth objects
* error rate = matched objects with the wrong class / matched objects
* also reported: false positives (detections that match no object) per
  image, and the rates on the images without arms (the paper's test set
  had none).

    python -m tradedctl.experiments.detection --seed 1001
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from tradedctl.perception.dataset import generate, load_shards
from tradedctl.perception.detector import Detector, detection_rates, match_detections
from tradedctl.scene.catalogue import OBJECT_NAMES

PAPER = {"detection_rate": 92.73, "error_rate": 0.16, "images": 4798}


def main(argv=None):
    ap = argparse.ArgumentParser(description="Mask R-CNN detection / error rate on held-out renders")
    ap.add_argument("--seed", type=int, default=1001)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--out", default="results/detection")
    ap.add_argument("--data", default=None, help="cached renders (default datasets/det_eval_s<seed>_n<n>)")
    ap.add_argument("--weights", default=None)
    ap.add_argument("--score", type=float, default=0.5)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    n = 20 if a.quick else a.n
    data = Path(a.data or f"datasets/det_eval_s{a.seed}_n{n}")
    if not (data / "meta.json").is_file():
        generate(data, n, a.seed)
    rgb, seg = load_shards(data)
    rgb, seg = rgb[:n], seg[:n]
    det = Detector.load(a.weights, score_threshold=a.score)
    counts, per_class = [], {c: {"gt": 0, "classified": 0, "wrong": 0} for c in OBJECT_NAMES}
    for r, s in tqdm(list(zip(rgb, seg)), desc="detection"):
        dets = det.detect(r)
        c = match_detections(dets, s)
        counts.append(c)
        for g, m in c["pairs"]:
            p = per_class[OBJECT_NAMES[g - 1]]
            p["gt"] += 1
            if m:
                p["classified"] += 1
                p["wrong"] += int(m != g)
    tot = detection_rates(counts)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"detection: {len(counts)} held-out renders (seed {a.seed}), score >= {a.score}")
    print(f"{'':12s}{'detection %':>13s}{'error %':>10s}{'objects':>9s}{'images':>8s}")
    print(f"{'paper':12s}{PAPER['detection_rate']:13.2f}{PAPER['error_rate']:10.2f}{'':>9s}{PAPER['images']:8d}")
    rows = []
    for name in OBJECT_NAMES:
        p = per_class[name]
        dr = 100.0 * p["classified"] / p["gt"] if p["gt"] else 0.0
        er = 100.0 * p["wrong"] / p["classified"] if p["classified"] else 0.0
        rows.append((name, dr, er, p["gt"]))
        print(f"{name:12s}{dr:13.2f}{er:10.2f}{p['gt']:9d}")
    print(f"{'ALL':12s}{tot['detection_rate']:13.2f}{tot['error_rate']:10.2f}{tot['gt']:9d}{tot['images']:8d}")
    fp = tot["false_pos"] / max(1, tot["images"])
    print(f"false positives: {tot['false_pos']} ({fp:.3f} per image)")
    with open(out / "detection.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["object", "detection_rate", "error_rate", "objects"])
        for r in rows:
            w.writerow([r[0], f"{r[1]:.2f}", f"{r[2]:.2f}", r[3]])
        w.writerow(["ALL", f"{tot['detection_rate']:.2f}", f"{tot['error_rate']:.2f}", tot["gt"]])
    (out / "detection.json").write_text(json.dumps(tot, indent=2) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.bar([r[0] for r in rows], [r[1] for r in rows], color="tab:blue")
    ax.axhline(PAPER["detection_rate"], color="k", ls="--", label="paper (all)")
    ax.set_ylabel("detection rate (%)")
    ax.set_ylim(0, 101)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "detection_rate.png", dpi=120)
    plt.close(fig)
    print(f"RESULT detection_rate={tot['detection_rate']:.2f} error_rate={tot['error_rate']:.2f} "
          f"images={tot['images']} objects={tot['gt']} false_pos_per_image={fp:.3f}")


if __name__ == "__main__":
    main()
