"""Train the Mask R-CNN detector from scratch on rendered scenes.

Seeded, tqdm progress, a checkpoint every ``--ckpt-minutes`` and at every
epoch end (``<out>/last.pt`` with the optimizer and the position in the
schedule; ``--resume`` continues from it), the best validation checkpoint
(``<out>/best.pt``, by the paper's detection rate on a held-out slice of the
data) and with ``--export`` the compact fp16 weights for the repo
(``models/maskrcnn_tiny.pt`` plus ``models/maskrcnn_tiny.json`` saying how
they were made).

AdamW with a linear warm-up and a cosine decay over the planned epochs;
one thread by default (the machine is shared). Example::

    python -m tradedctl.perception.dataset --out datasets/det_train --n 2500 --seed 1
    python -m tradedctl.perception.train_detector --data datasets/det_train \\
        --out datasets/det_run --epochs 8 --export models/maskrcnn_tiny.pt

Fine-tuning into the RGB-D, colour-randomised detector (issue 17): ``--init-from``
an exported model (its stem gets zero weights for the new depth channels,
``detector.expand_input``), ``--depth`` (6 input channels; the data set must
have depth), ``--dr`` (the colour-randomisation augmentations of
``augment.DR``), ``--warmup`` steps (short: the model is trained already).

Several data sets (session 4, issue 17): ``--data`` takes a comma list of
``path[:share[:start]]``: each epoch draws ``share`` times the set's images
(from index ``start`` on; a share below 1 is a fresh random subset every epoch,
above 1 repeats images), so that a small new set (occlusion, the whole table
front) is seen often while an old large one keeps its place. ``--val-data``
(comma list of ``path[:start[:stop]]``) validates on sets of their own seeds
instead of the first ``--n-val`` images; the best checkpoint is chosen by the
pooled score, and every set's figures are printed and kept in the history.
"""
from __future__ import annotations

import argparse
import math
import random
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from tradedctl.perception.dataset import DetectionDataset, collate, load_shards
from tradedctl.perception.detector import (DEFAULT_CONFIG, Detector, build_model, detection_rates,
                                           expand_input, match_detections, save_checkpoint, save_weights)


def seed_all(seed: int):
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def validate_counts(model, rgb, seg, min_pixels=20, depth=None) -> list:
    """Per-image match counts of the raw detector on (rgb, seg[, depth])."""
    det = Detector(model)
    counts = []
    with torch.no_grad():
        for i, (r, s) in enumerate(zip(rgb, seg)):
            d = depth[i] if depth is not None else None
            counts.append(match_detections(det.detect(r, d), s, min_pixels=min_pixels))
    model.train()
    return counts


def validate(model, rgb, seg, min_pixels=20, depth=None) -> dict:
    return detection_rates(validate_counts(model, rgb, seg, min_pixels, depth))


def train(data, out, epochs=8, batch=4, lr=2e-3, seed=0, n_val=100, ckpt_minutes=4.0,
          resume=False, export=None, max_minutes=None, threads=1, augment=True, limit=None,
          progress=True, config=None, grow=False, expected_n=None, val_minutes=None,
          reset_best=False, init_from=None, depth=False, dr=False, warmup=None, val_data=None,
          paste=0.0, val_first=False):
    torch.set_num_threads(threads)
    seed_all(seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    multi = val_data is not None or "," in str(data) or ":" in str(data)

    def read(path):
        if depth:
            return load_shards(path, ("rgb", "seg", "depth"))
        return (*load_shards(path), None)

    def load():
        rgb, seg, dep = read(data)
        if limit:
            rgb, seg = rgb[:limit], seg[:limit]
            dep = dep[:limit] if dep is not None else None
        return rgb, seg, dep

    from tradedctl.perception.augment import DR
    aug_params = dict(DR) if dr else {}
    if not multi:
        rgb, seg, dep = load()
        # the validation slice is the *first* n_val images, so that the
        # training set can grow (``grow``: shards still being rendered are
        # picked up at every epoch start)
        n_val = min(n_val, max(1, len(rgb) // 10))
        val_sets = [(str(data), rgb[:n_val].copy(), seg[:n_val].copy(),
                     dep[:n_val].copy() if dep is not None else None)]
        ds = DetectionDataset(rgb[n_val:], seg[n_val:], augment=augment, seed=seed,
                              depth=dep[n_val:] if dep is not None else None, aug_params=aug_params,
                              p_paste=paste)
        shares = None
    else:
        parts, shares = [], []
        for spec in str(data).split(","):
            f = spec.split(":")
            r, sg, d = read(f[0])
            start = int(f[2]) if len(f) > 2 else 0
            parts.append((r[start:], sg[start:], d[start:] if d is not None else None))
            shares.append((len(r) - start, float(f[1]) if len(f) > 1 else 1.0))
        ds = DetectionDataset(np.concatenate([p_[0] for p_ in parts]), np.concatenate([p_[1] for p_ in parts]),
                              augment=augment, seed=seed, aug_params=aug_params, p_paste=paste,
                              depth=np.concatenate([p_[2] for p_ in parts]) if depth else None)
        del parts
        val_sets = []
        for spec in str(val_data or "").split(","):
            if not spec:
                continue
            f = spec.split(":")
            r, sg, d = read(f[0])
            a0 = int(f[1]) if len(f) > 1 else 0
            a1 = int(f[2]) if len(f) > 2 else len(r)
            val_sets.append((spec, r[a0:a1].copy(), sg[a0:a1].copy(), d[a0:a1].copy() if d is not None else None))
        n_val = sum(len(v[1]) for v in val_sets)

    def epoch_order(ep):
        """Image indices of epoch ``ep`` (seeded): all images, or each set's share."""
        g = torch.Generator().manual_seed(seed * 1000 + ep)
        if shares is None:
            return torch.randperm(len(ds), generator=g).tolist()
        idx, off = [], 0
        for n, share in shares:
            k = int(round(n * share))
            reps = [torch.randperm(n, generator=g) for _ in range(max(1, math.ceil(share)))]
            idx.append(torch.cat(reps)[:k] + off)
            off += n
        idx = torch.cat(idx)
        return idx[torch.randperm(len(idx), generator=g)].tolist()

    cfg = dict(DEFAULT_CONFIG, **(config or {}))
    init_info = None
    if init_from:
        st = torch.load(init_from, map_location="cpu", weights_only=False)
        cfg = dict(DEFAULT_CONFIG, **st.get("config", {}))
    if depth:
        cfg["in_channels"] = 6
    model = build_model(cfg)
    if init_from:
        sd = {k: v.float() if v.is_floating_point() else v for k, v in st["model"].items()}
        model.load_state_dict(expand_input(sd, cfg["in_channels"]))
        init_info = str(init_from)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)
    plan_n = max(len(epoch_order(0)), (expected_n or 0) - n_val)
    total = epochs * math.ceil(plan_n / batch)
    warm = min(200, total // 10 + 1) if warmup is None else int(warmup)

    def lr_at(step):
        # cosine over the planned steps, or over the wall-time budget when
        # ``max_minutes`` is set (robust to a shared, busy machine)
        if step < warm:
            return lr * (0.1 + 0.9 * step / warm)
        frac = (step - warm) / max(1, total - warm)
        if max_minutes:
            frac = max(frac, minutes() / max_minutes)
        return lr * 0.5 * (1 + math.cos(math.pi * min(1.0, frac)))

    state = {"epoch": 0, "step": 0, "epoch_start": 0, "best": -1.0, "history": []}
    last = out / "last.pt"
    if resume and last.is_file():
        ck = torch.load(last, map_location="cpu", weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        state.update(ck["extra"])
        if reset_best:   # e.g. the validation slice changed
            state["best"] = -1.0
        print(f"resumed from {last}: epoch {state['epoch']} step {state['step']}")
    model.train()
    t_start = time.time() - 60 * state.get("minutes", 0.0)

    def minutes():
        return (time.time() - t_start) / 60
    t_ckpt = t_val = time.time()
    info = {"data": str(data), "seed": seed, "epochs": epochs, "batch": batch, "lr": lr,
            "train_images": len(ds), "epoch_images": len(epoch_order(0)), "val_images": n_val,
            "val_data": val_data, "paste": paste, "grow": grow, "augment": augment, "config": cfg,
            "init_from": init_info, "depth": bool(depth), "dr": bool(dr), "aug_params": aug_params}

    def checkpoint():
        state["minutes"] = minutes()
        save_checkpoint(last, model, cfg, opt, extra=state)

    def evaluate_and_export(run, keep=True):
        per, pooled = {}, []
        for name, v_rgb, v_seg, v_dep in val_sets:
            r = validate_counts(model, v_rgb, v_seg, depth=v_dep)
            pooled += r
            per[name] = {k: detection_rates(r)[k] for k in ("detection_rate", "error_rate", "false_pos", "gt")}
        val = detection_rates(pooled)
        state["history"].append({"epoch": state["epoch"], "step": state["step"], "loss": run,
                                 "detection_rate": val["detection_rate"], "error_rate": val["error_rate"],
                                 "false_pos": val["false_pos"], "minutes": minutes(),
                                 **({"val_sets": per} if len(per) > 1 else {})})
        print(f"epoch {state['epoch']} step {state['step']} val: detection {val['detection_rate']:.2f}% "
              f"error {val['error_rate']:.2f}% false_pos {val['false_pos']} loss {run}", flush=True)
        if len(per) > 1:
            for name, v in per.items():
                print(f"  {name}: detection {v['detection_rate']:.2f}% error {v['error_rate']:.2f}% "
                      f"false_pos {v['false_pos']} gt {v['gt']}", flush=True)
        score = val["detection_rate"] - 10 * val["error_rate"] - 0.1 * val["false_pos"]
        if not keep:
            state["best"] = score
            print(f"starting weights: score {score:.2f} (checkpoints must beat it)", flush=True)
        elif score > state["best"]:
            state["best"] = score
            save_checkpoint(out / "best.pt", model, cfg, extra=dict(state))
            if export:
                save_weights(export, model, cfg, dict(info, **{
                    "epoch": state["epoch"], "step": state["step"], "train_images": len(ds),
                    "minutes": minutes(),
                    "val": {k: val[k] for k in ("detection_rate", "error_rate", "false_pos", "gt")},
                    **({"val_sets": per} if len(per) > 1 else {}),
                    "history": state["history"]}))

    if val_first and not state["history"]:
        # the starting weights' validation: only checkpoints that beat it are kept and exported
        evaluate_and_export(None, keep=False)

    stop = False
    run = None
    while state["epoch"] < epochs and not stop:
        ep = state["epoch"]
        if grow and not multi and ep > 0 and state["step"] == state["epoch_start"]:
            rgb, seg, dep = load()
            ds.rgb, ds.seg = rgb[n_val:], seg[n_val:]
            ds.depth = dep[n_val:] if dep is not None else None
        ds.epoch = ep
        order = epoch_order(ep)
        steps_per_epoch = math.ceil(len(order) / batch)
        start = min(state["step"] - state["epoch_start"], steps_per_epoch)  # resume mid-epoch
        bar = tqdm(range(start, steps_per_epoch), desc=f"epoch {ep + 1}/{epochs}", disable=not progress)
        for b in bar:
            idx = order[b * batch:(b + 1) * batch]
            imgs, tgts = collate([ds[i] for i in idx])
            keep = [k for k, t in enumerate(tgts) if len(t["labels"])]
            state["step"] += 1
            if not keep:
                continue
            for gparam in opt.param_groups:
                gparam["lr"] = lr_at(state["step"])
            losses = model([imgs[k] for k in keep], [tgts[k] for k in keep])
            loss = sum(losses.values())
            if not torch.isfinite(loss):
                print("non-finite loss, batch skipped")
                opt.zero_grad()
                continue
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 10.0)
            opt.step()
            run = float(loss) if run is None else 0.95 * run + 0.05 * float(loss)
            bar.set_postfix(loss=f"{run:.3f}", lr=f"{lr_at(state['step']):.1e}")
            if time.time() - t_ckpt > ckpt_minutes * 60:
                checkpoint()
                t_ckpt = time.time()
            if val_minutes and time.time() - t_val > val_minutes * 60:
                evaluate_and_export(run)
                t_val = time.time()
            if max_minutes and minutes() > max_minutes:
                stop = True
                break
        if not stop:
            state["epoch"] += 1
            state["epoch_start"] = state["step"]
        evaluate_and_export(run)
        t_val = time.time()
        checkpoint()
        t_ckpt = time.time()
    return model, state


def main(argv=None):
    ap = argparse.ArgumentParser(description="train the Mask R-CNN detector from scratch")
    ap.add_argument("--data", default="datasets/det_train",
                    help="a data set, or a comma list of path[:share[:start]] (see module doc)")
    ap.add_argument("--val-data", default=None,
                    help="comma list of path[:start[:stop]]: validate on these instead of the first --n-val")
    ap.add_argument("--out", default="datasets/det_run")
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-val", type=int, default=100)
    ap.add_argument("--ckpt-minutes", type=float, default=4.0)
    ap.add_argument("--max-minutes", type=float, default=None,
                    help="wall-time budget: training stops there and the cosine decay follows it")
    ap.add_argument("--val-minutes", type=float, default=None, help="validate/export this often too")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--limit", type=int, default=None, help="use only the first N images")
    ap.add_argument("--no-augment", action="store_true")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--reset-best", action="store_true", help="with --resume: forget the best validation score")
    ap.add_argument("--grow", action="store_true", help="re-read the shards at every epoch (data still rendering)")
    ap.add_argument("--expected-n", type=int, default=None, help="images the schedule is planned for (with --grow)")
    ap.add_argument("--export", default=None, help="write compact weights here (e.g. models/maskrcnn_tiny.pt)")
    ap.add_argument("--init-from", default=None, help="start from these exported weights (fine-tuning)")
    ap.add_argument("--depth", action="store_true", help="RGB-D model: 3 depth-feature channels after RGB")
    ap.add_argument("--dr", action="store_true", help="colour-randomisation augmentations (augment.DR)")
    ap.add_argument("--warmup", type=int, default=None, help="warm-up steps (default min(200, total/10))")
    ap.add_argument("--paste", type=float, default=0.0,
                    help="share of samples with a copy-pasted occluder (dataset.paste_occluder)")
    ap.add_argument("--val-first", action="store_true",
                    help="validate the starting weights first; keep only checkpoints that beat them")
    a = ap.parse_args(argv)
    train(a.data, a.out, a.epochs, a.batch, a.lr, a.seed, a.n_val, a.ckpt_minutes, a.resume, a.export,
          a.max_minutes, a.threads, not a.no_augment, a.limit, grow=a.grow, expected_n=a.expected_n,
          val_minutes=a.val_minutes, reset_best=a.reset_best, init_from=a.init_from, depth=a.depth, dr=a.dr,
          warmup=a.warmup, val_data=a.val_data, paste=a.paste, val_first=a.val_first)


if __name__ == "__main__":
    main()
