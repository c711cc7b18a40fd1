"""What the intent node's predictor costs a hand frame, frame by frame and when it catches up on
queued frames (issue 13, session 11: "the intent node keeps up with 180 Hz hand frames while the
rest of the system runs").

    python -m tradedctl.experiments.intent_cost [--seed 0] \\
        [--models ensemble=datasets/intent_models/eh32d4_a_s10 single=] [--bursts 1 8 32 180] \\
        [--objects 3 7] [--reaches 3] [--rounds 3] [--family b] [--out results/intent_cost] [--quick]

No ROS: it drives :class:`tradedctl.intent.predictor.IntentPredictor` as the node's worker does
(``ros/intent_node.IntentCore``: the frames queued since the last answer go through
``update_many`` in one call; burst 1 is ``update``, a node that keeps up, and the trivial
baseline: how the node answered until session 10). Per model (``NAME=DIR``; an empty DIR: the
committed ``models/intent_set``), object count and burst size: ``--reaches`` simulated reaches
(``--family``'s Normal users, user seeds ``seed*1000 + i``, layout seeds ``seed*1000 + n*100 + i``)
fed in bursts of that many frames; each call's CPU time (``time.process_time``, this process
only, so other processes' load counts only through the cache and the clock they leave it)
divided by its frames gives the cost a frame of its frames. Rounds alternate the burst sizes so
a change of the machine's load falls on each alike; the load average is printed beside.

Columns: the median and p99 of the cost a frame (over frames), the mean, and the sustained
rate, frames per CPU second (1 / mean): what the node can take when it has a core to itself;
180 Hz needs at least 180. ``RESULT`` keys ``<model>_<n>obj_b<burst>_{median_ms,p99_ms,hz}``.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

#: Hand frames a second of the Leap driver and the simulated users: the rate to keep up with.
RATE = 180.0


def reaches(family: str, n_objects: int, count: int, seed: int):
    """``count`` reaches of ``family``'s Normal users at ``n_objects`` objects: [(frames, positions)]."""
    from tradedctl.intent.families import make_user
    from tradedctl.intent.layout import DIRECTIONS, random_layout
    out = []
    for i in range(count):
        layout = random_layout(seed * 1000 + n_objects * 100 + i, n=n_objects)
        user = make_user(family, "normal", seed * 1000 + i)
        ep = user.episode(layout, layout.names[i % n_objects], DIRECTIONS[i % 2], seed=i)
        out.append((ep.frames, layout.as_dict()))
    return out


def run_bursts(pred, data, burst: int) -> tuple:
    """Feed each reach's frames to ``pred`` ``burst`` at a time (a new episode per reach): the
    cost a frame of every frame (s, its call's CPU time / its frames), and the frames answered."""
    costs, answered = [], 0
    for frames, pos in data:
        pred.reset()
        for k in range(0, len(frames), burst):
            chunk = [(f, pos, None) for f in frames[k:k + burst]]
            t0 = time.process_time()
            res = pred.update_many(chunk)
            dt = time.process_time() - t0
            costs += [dt / len(chunk)] * len(chunk)
            answered += sum(r is not None for r in res)
    return np.asarray(costs), answered


def main(argv=None):
    ap = argparse.ArgumentParser(description="the intent predictor's CPU a frame, frame by frame and in bursts")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--models", nargs="+", default=["ensemble=datasets/intent_models/eh32d4_a_s10", "single="],
                    help="NAME=DIR (empty DIR: the committed models/intent_set)")
    ap.add_argument("--bursts", nargs="+", type=int, default=[1, 8, 32, 180])
    ap.add_argument("--objects", nargs="+", type=int, default=[3, 7])
    ap.add_argument("--reaches", type=int, default=3, help="reaches per object count")
    ap.add_argument("--rounds", type=int, default=3, help="passes over the burst sizes, alternated")
    ap.add_argument("--family", default="b")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the node: 1)")
    ap.add_argument("--out", default="results/intent_cost")
    ap.add_argument("--quick", action="store_true", help="one reach, one round, the committed model")
    a = ap.parse_args(argv)
    if a.quick:
        a.models, a.reaches, a.rounds, a.objects = ["single="], 1, 1, [3]
    torch.set_num_threads(a.threads)
    from tqdm import tqdm
    from tradedctl.intent.predictor import IntentPredictor, load_config
    cfg = load_config()
    specs = [m.split("=", 1) if "=" in m else (m, "") for m in a.models]
    data = {n: reaches(a.family, n, a.reaches, a.seed) for n in a.objects}
    costs = {}          # (model, n, burst) -> [per-frame costs]
    load = [os.getloadavg()[0]]
    jobs = [(r, name, d, n, b) for r in range(a.rounds) for name, d in specs for n in a.objects for b in a.bursts]
    preds = {name: IntentPredictor.from_params(dict(cfg, model="set", model_dir=d or None)) for name, d in specs}
    for name, _ in specs:                                   # warm up (first calls allocate)
        run_bursts(preds[name], data[a.objects[0]][:1], 8)
    frames_answered = {}
    for r, name, d, n, b in tqdm(jobs, desc="intent_cost"):
        c, ans = run_bursts(preds[name], data[n], b)
        costs.setdefault((name, n, b), []).append(c)
        frames_answered[(name, n, b)] = ans
        load.append(os.getloadavg()[0])
    rows = []
    for (name, n, b), cs in costs.items():
        c = np.concatenate(cs)
        rows.append(dict(model=name, objects=n, burst=b, frames=int(len(c)), answered=frames_answered[(name, n, b)],
                         median_ms=1e3 * float(np.median(c)), p99_ms=1e3 * float(np.percentile(c, 99)),
                         mean_ms=1e3 * float(c.mean()), hz=float(1.0 / c.mean())))
    print(f"intent predictor CPU a frame (time.process_time, torch threads {a.threads}; {a.family} Normal reaches, "
          f"seed {a.seed}; load average {min(load):.1f}-{max(load):.1f}); 180 Hz leaves {1e3 / RATE:.2f} ms a frame")
    print(f"{'model':10s} {'obj':>3s} {'burst':>5s} {'frames':>7s} {'median ms':>9s} {'p99 ms':>7s} {'mean ms':>7s} "
          f"{'frames/CPU s':>12s} {'x 180 Hz':>8s}")
    for w in rows:
        print(f"{w['model']:10s} {w['objects']:3d} {w['burst']:5d} {w['frames']:7d} {w['median_ms']:9.3f} "
              f"{w['p99_ms']:7.3f} {w['mean_ms']:7.3f} {w['hz']:12.0f} {w['hz'] / RATE:8.2f}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "intent_cost.json", "w") as f:
        json.dump(dict(rows=rows, load=load, seed=a.seed, family=a.family, models=dict(specs)), f, indent=1)
    print("RESULT " + " ".join(f"{w['model']}_{w['objects']}obj_b{w['burst']}_{k}={w[k]:.4f}"
                               for w in rows for k in ("median_ms", "p99_ms", "hz")))


if __name__ == "__main__":
    main()
