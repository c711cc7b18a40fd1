"""The intent node's own lag at 180 Hz, without a master or ROS transport (session 11, issue 13).

    python -m tradedctl.ros.intent_pace [--seed 0] [--model-dir DIR] [--objects 3] [--reaches 3]
        [--max-batch 1 180] [--rounds 1] [--out results/intent_pace]

:class:`tradedctl.ros.intent_node.IntentCore` as the node builds it (config/intent.yaml, the
threaded worker) is fed ``tradedctl/Hand`` messages at the hand's own pace (180 a wall second) by
this process's main thread, as rospy's callback threads would, and an ``ObjectsState`` every 0.1 s
(stamps); ``--reaches`` simulated family-B Normal reaches (user seeds ``seed*1000 + i``), one
episode each. Per ``--max-batch`` (1: the node until session 10, one frame at a time, the trivial
baseline; the default 180: the worker takes what is queued as one batch), alternated over
``--rounds``: each Intent's age (``IntentCore``'s ``on_age``: its frame's arrival to its publication: the node's own lag,
which ``scripts/intent_lag`` cannot separate from the transport), the frames dropped past
``max_queue``, the seconds the worker needs after the last frame to answer the rest, and the CPU
share this process got (CPU s per wall s; on the shared machine the load decides it, so it is
printed beside). ``RESULT`` keys ``b<max_batch>_{age_ms_median,age_ms_p99,age_ms_max,dropped,catch_up_s}``.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import rospy

RATE = 180.0


def events(seed: int, n_objects: int, reaches: int):
    """[("objects" | "hand", msg)] of ``reaches`` reaches, 20 s of stamps apart (new episodes)."""
    from tradedctl.geometry import make_pose
    from tradedctl.intent.families import make_user
    from tradedctl.intent.layout import DIRECTIONS, random_layout
    from tradedctl.ros.intent import frame_to_hand_msg
    from tradedctl.ros.sim import objects_state_msg
    out = []
    for i in range(reaches):
        layout = random_layout(seed * 1000 + n_objects * 100 + i, n=n_objects)
        ep = make_user("b", "normal", seed * 1000 + i).episode(layout, layout.names[i % n_objects],
                                                                DIRECTIONS[i % 2], seed=i)
        poses = {n: make_pose(t=p) for n, p in layout.as_dict().items()}
        t0 = 100.0 + 20.0 * i
        last = -1.0
        for f in ep.frames:
            if f.t - last >= 0.1:
                last = f.t
                out.append(("objects", objects_state_msg(poses, {}, np.eye(4), "base", rospy.Time.from_sec(t0 + f.t))))
            out.append(("hand", frame_to_hand_msg(f, rospy.Time.from_sec(t0 + f.t))))
    return out


def run(evs, params: dict, timeout: float = 120.0) -> dict:
    """Feed ``evs`` at RATE hand frames a wall second into a threaded IntentCore; its figures."""
    from tradedctl.ros.frames import constant_frames
    from tradedctl.ros.intent_node import IntentCore
    got = []
    ages = []
    core = IntentCore(params, constant_frames(), got.append, threaded=True, on_age=lambda m, a: ages.append(a))
    c0, w0 = time.process_time(), time.monotonic()
    due, hands = w0, 0
    try:
        for kind, m in evs:
            if kind == "objects":
                core.on_objects(m)
                continue
            due += 1.0 / RATE
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            core.on_hand(m)
            hands += 1
        w_last = time.monotonic()
        while (core.queue or core.run_lock.locked()) and time.monotonic() - w_last < timeout:
            time.sleep(0.005)
        catch_up = time.monotonic() - w_last
    finally:
        core.close()
    wall, cpu = time.monotonic() - w0, time.process_time() - c0
    age = np.array(ages)
    pct = (lambda q: 1e3 * float(np.percentile(age, q)) if len(age) else float("nan"))
    return dict(hand_frames=hands, intents=len(got), dropped=core.dropped, age_ms_median=pct(50), age_ms_p95=pct(95),
                age_ms_p99=pct(99), age_ms_max=1e3 * float(age.max()) if len(age) else float("nan"),
                catch_up_s=catch_up, cpu_share=cpu / wall, load=os.getloadavg()[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description="the intent node's own lag at 180 Hz (no master)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model-dir", default="", help="set model directory (empty: the committed models/intent_set)")
    ap.add_argument("--objects", type=int, default=3)
    ap.add_argument("--reaches", type=int, default=3)
    ap.add_argument("--max-batch", nargs="+", type=int, default=[1, 180])
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--out", default="results/intent_pace")
    a = ap.parse_args(argv)
    import torch
    torch.set_num_threads(1)                  # as scripts/intent
    from tradedctl.intent.predictor import load_config
    evs = events(a.seed, a.objects, a.reaches)
    rows = {}
    for r in range(a.rounds):
        for b in a.max_batch:
            params = dict(load_config(), model="set", model_dir=a.model_dir or None, max_batch=b)
            res = run(evs, params)
            rows.setdefault(b, []).append(res)
            print(f"round {r} max_batch {b}: " + " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                                         for k, v in res.items()), flush=True)
    print(f"intent node's own lag at {RATE:.0f} Hz (model {a.model_dir or 'models/intent_set'}, {a.objects} objects, "
          f"{a.reaches} family-B Normal reaches, seed {a.seed})")
    print(f"{'max_batch':>9s} {'frames':>6s} {'intents':>7s} {'dropped':>7s} {'age median':>10s} {'p95':>7s} "
          f"{'p99':>7s} {'max ms':>7s} {'catch-up s':>10s} {'CPU share':>9s} {'load':>5s}")
    summary = {}
    for b, rs in rows.items():
        for res in rs:
            print(f"{b:9d} {res['hand_frames']:6d} {res['intents']:7d} {res['dropped']:7d} {res['age_ms_median']:10.1f} "
                  f"{res['age_ms_p95']:7.1f} {res['age_ms_p99']:7.1f} {res['age_ms_max']:7.1f} {res['catch_up_s']:10.2f} "
                  f"{res['cpu_share']:9.2f} {res['load']:5.1f}")
        summary[b] = {k: float(np.median([x[k] for x in rs])) for k in
                      ("age_ms_median", "age_ms_p99", "age_ms_max", "dropped", "catch_up_s")}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "intent_pace.json", "w") as f:
        json.dump(dict(rows={str(b): rs for b, rs in rows.items()}, args=vars(a)), f, indent=1)
    print("RESULT " + " ".join(f"b{b}_{k}={v:.4f}" for b, s in summary.items() for k, v in s.items()))


if __name__ == "__main__":
    main()
