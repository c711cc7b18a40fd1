"""Accuracy of the grasp intent prediction against the fraction of the episode
observed (the paper's Fig. "prediction accuracy over the episode").

    python -m tradedctl.experiments.intent [--seed 0] [--out results/intent] [--quick]

Held-out episodes: held-out simulated persons (user seeds 201-203) in a
held-out layout, 18 episodes each (the paper: 18 episodes of one layout),
evaluated with the committed weights (``models/intent_{mlp,gru}``). At each
fraction f = 0..100 % of an episode (start key press to end key press) the
prediction of that frame is scored (a dropped frame keeps the last
prediction). Reported:

* overall accuracy = mean over the curve (the paper's "overall"), and its
  ceiling: a perfect predictor that is right from movement onset on and at
  chance (1/3, 1/2) during the rest;
* accuracy over the moving part (onset to end, on its own 0..100 % grid);
* the fraction from which object accuracy stays at 100 %; direction accuracy
  at termination; accuracy at 30 %;
* the goal rule (t = 80, k = 300): how often it fires, and how often the
  identified goal is right;
* the same for the paper's noisy and biased users;
* a geometric heading reference (:func:`heading_reference`) over the moving
  part, to show how much the first centimetres of a reach tell;
* the goal rule on the scenes traded control uses (:func:`scene_check`).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from tradedctl.intent import dataset, models
from tradedctl.intent.goal import GoalRule
from tradedctl.intent.hand import LeapMapping
from tradedctl.intent.predictor import predict_sequence

PAPER = {"object_acc": 79.4, "direction_acc": 77.4, "object_100_at": 70.0, "direction_final": 89.0}
FRACTIONS = np.linspace(0.0, 1.0, 101)


def frame_predictions(model, seq):
    """Per-frame (object, direction) predictions of an episode (n_frames,), -1 before any."""
    po, pd = predict_sequence(model, seq.X)
    obj = np.full(seq.n_frames, -1)
    dire = np.full(seq.n_frames, -1)
    obj[seq.index], dire[seq.index] = po.argmax(1), pd.argmax(1)
    present = np.zeros(seq.n_frames, bool)
    present[seq.index] = True
    for i in range(1, seq.n_frames):          # carry the last prediction over drop-outs
        if not present[i]:
            obj[i], dire[i] = obj[i - 1], dire[i - 1]
    return obj, dire, po, pd


def moving_index(seq) -> np.ndarray:
    """Frame indices of the 101 points of an episode's moving part (onset to end)."""
    return seq.onset + np.round(FRACTIONS * (seq.n_frames - 1 - seq.onset)).astype(int)


def first_goal(rule: GoalRule, po, pd):
    """(row, object, direction) where ``rule`` first identifies a goal on the
    per-frame probabilities, or None."""
    oi, di = po.argmax(1), pd.argmax(1)
    j = rule.first(zip(oi.tolist(), di.tolist()))
    return None if j is None else (j, int(oi[j]), int(di[j]))


def evaluate(model, seqs, k=300, t=80):
    n = len(seqs)
    co, cd = np.zeros((n, 101)), np.zeros((n, 101))
    mo, md = np.zeros((n, 101)), np.zeros((n, 101))
    ceil_o, ceil_d = np.zeros((n, 101)), np.zeros((n, 101))
    fired, goal_ok_o, goal_ok_d, goal_frac = [], [], [], []
    for i, s in enumerate(seqs):
        obj, dire, po, pd = frame_predictions(model, s)
        idx = np.round(FRACTIONS * (s.n_frames - 1)).astype(int)
        co[i], cd[i] = obj[idx] == s.obj, dire[idx] == s.direction
        rest = idx < s.onset
        ceil_o[i], ceil_d[i] = np.where(rest, 1 / 3, 1.0), np.where(rest, 1 / 2, 1.0)
        midx = moving_index(s)
        mo[i], md[i] = obj[midx] == s.obj, dire[midx] == s.direction
        hit = first_goal(GoalRule(t, k), po, pd)
        fired.append(hit is not None)
        if hit:
            goal_ok_o.append(hit[1] == s.obj)
            goal_ok_d.append(hit[2] == s.direction)
            goal_frac.append(s.index[hit[0]] / (s.n_frames - 1))
    curve_o, curve_d = 100 * co.mean(0), 100 * cd.mean(0)
    full = np.nonzero(curve_o < 100.0 - 1e-9)[0]
    o100 = 0.0 if len(full) == 0 else (101.0 if full[-1] == 100 else FRACTIONS[full[-1] + 1] * 100)
    return {
        "curve_object": curve_o, "curve_direction": curve_d,
        "curve_ceiling_object": 100 * ceil_o.mean(0), "curve_ceiling_direction": 100 * ceil_d.mean(0),
        "object_acc": curve_o.mean(), "direction_acc": curve_d.mean(),
        "object_ceiling": 100 * ceil_o.mean(), "direction_ceiling": 100 * ceil_d.mean(),
        "object_acc_moving": 100 * mo.mean(), "direction_acc_moving": 100 * md.mean(),
        "curve_object_moving": 100 * mo.mean(0),
        "object_100_at": o100, "direction_final": curve_d[-1], "object_final": curve_o[-1],
        "object_at30": curve_o[30], "direction_at30": curve_d[30],
        "goal_fired": 100 * np.mean(fired),
        "goal_object": 100 * np.mean(goal_ok_o) if goal_ok_o else 0.0,
        "goal_direction": 100 * np.mean(goal_ok_d) if goal_ok_d else 0.0,
        "goal_at": 100 * np.mean(goal_frac) if goal_frac else 100.0,
        "episodes": n,
        "rest_fraction": 100 * np.mean([s.onset / s.n_frames for s in seqs]),
    }


def heading_reference(episodes, seqs, mapping) -> np.ndarray:
    """Object accuracy over the moving part (onset to end, 101 points) of a
    geometric reference that is told the movement onset: it picks the object
    one of whose two grab points (top, right; the catalogue's) lies most
    nearly along the palm's displacement since onset (0.1 s means, Leap frame).
    No deployed predictor knows the onset or the grab points; this measures
    how much the early trajectory tells at all."""
    acc = []
    for e, s in zip(episodes, seqs):
        P = np.array([f.palm_center for f in e.frames])
        aims = np.array([[mapping.to_leap(e.layout.grab_point(n, d)) for d in ("top", "right")]
                         for n in e.layout.names])                       # (3 objects, 2, 3)
        p0 = P[max(s.onset - 18, 0):s.onset + 1].mean(0)
        u = aims - p0
        u /= np.linalg.norm(u, axis=2, keepdims=True)
        row = []
        for i in moving_index(s):
            d = P[max(i - 17, 0):i + 1].mean(0) - p0
            row.append(int(np.argmax((u @ d).max(1))) == s.obj)
        acc.append(row)
    return 100.0 * np.mean(acc, axis=0)


def scene_check(loaded: dict, mapping, n_scenes: int = 30) -> dict:
    """The goal rule on the scenes traded control uses (``scene.scenes.place`` of
    ``control.episode.episode_objects``, the teleop persons): for each of
    ``n_scenes`` seeded scenes, a Normal user reaches for every object from both
    directions. Per model: % of the decided goals (goal rule, else the last
    prediction) with the right object / direction, % right at the last frame."""
    from tradedctl.control.episode import episode_objects, episode_user
    from tradedctl.intent.layout import Layout
    from tradedctl.scene.scenes import place
    hits = {k: [] for k in loaded}
    for seed in range(n_scenes):
        poses = place(sorted(episode_objects(seed)), seed)
        layout = Layout.from_dict({n: T[:3, 3] for n, T in poses.items()})
        person = episode_user("normal", seed, mapping)
        for name in layout.names:
            for d in ("top", "right"):
                seq = dataset.to_sequence(person.episode(layout, name, d), mapping)
                for k, model in loaded.items():
                    po, pd = predict_sequence(model, seq.X)
                    hit = first_goal(GoalRule(), po, pd)
                    goal = hit[1:] if hit else (po[-1].argmax(), pd[-1].argmax())
                    hits[k].append((goal[0] == seq.obj, goal[1] == seq.direction, po[-1].argmax() == seq.obj))
    return {k: dict(zip(("goal_object", "goal_direction", "final_object"), 100.0 * np.mean(v, axis=0)))
            for k, v in hits.items()}


def plot(results: dict, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    x = FRACTIONS * 100
    for ax, key, title in ((axes[0], "object", "target object"), (axes[1], "direction", "grab direction")):
        for name, r in results.items():
            ax.plot(x, r[f"curve_{key}"], label=name.upper())
        first = next(iter(results.values()))
        ax.plot(x, first[f"curve_ceiling_{key}"], "k--", lw=1, label="ceiling (chance during rest)")
        ax.axhline({"object": 100 / 3, "direction": 50}[key], color="grey", lw=0.8, ls=":")
        ax.set_title(f"{title} prediction accuracy")
        ax.set_xlabel("fraction of the episode observed (%)")
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("accuracy (%)")
    axes[1].legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description="intent accuracy over the episode")
    ap.add_argument("--seed", type=int, default=0, help="episode seed of the held-out set")
    ap.add_argument("--out", default="results/intent")
    ap.add_argument("--quick", action="store_true", help="6 episodes of one user, no noisy/biased")
    ap.add_argument("--model-dir", default=None)
    ap.add_argument("--per-user", type=int, default=18)
    ap.add_argument("--split", choices=("test", "validation"), default="test",
                    help="validation: other held-out users and layout, for choosing between trained models")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    loaded = {k: models.load(k, a.model_dir) for k in models.THREE_OBJECT_KINDS}
    mapping = LeapMapping.from_dict(loaded["mlp"][1].get("mapping"))
    users = dataset.TEST_USER_SEEDS[:1] if a.quick else dataset.TEST_USER_SEEDS
    per_user = 6 if a.quick else a.per_user
    kinds = ("normal",) if a.quick else ("normal", "noisy", "biased")
    res = {}
    for kind in kinds:
        eps = dataset.test_episodes(kind, per_user, seed=1000 + a.seed, mapping=mapping, user_seeds=users,
                                    split=a.split)
        seqs = [dataset.to_sequence(e, mapping) for e in eps]
        for m in models.THREE_OBJECT_KINDS:
            res[(kind, m)] = evaluate(loaded[m][0], seqs)
        if kind == "normal":
            ref_moving = heading_reference(eps, seqs, mapping)
    cols = ["object_acc", "object_ceiling", "direction_acc", "direction_ceiling", "object_acc_moving",
            "direction_acc_moving", "object_100_at", "direction_final", "object_at30", "goal_fired",
            "goal_object", "goal_direction"]
    head = f"{'row':<16}" + "".join(f"{c[:14]:>15}" for c in cols)
    print(head)
    print(f"{'paper (MLP)':<16}" + "".join(f"{PAPER.get(c, float('nan')):>15.1f}" for c in cols))
    for (kind, m), r in res.items():
        print(f"{kind + ' ' + m:<16}" + "".join(f"{r[c]:>15.1f}" for c in cols))
    n = res[("normal", "mlp")]
    layout = dataset.VALIDATION_LAYOUT_SEED if a.split == "validation" else dataset.TEST_LAYOUT_SEED
    print(f"held-out {a.split} episodes: {n['episodes']} per model and user kind ({len(users)} held-out users x "
          f"{per_user}, layout seed {layout}); mean rest {n['rest_fraction']:.1f} % of the episode")
    print(f"heading reference (told the onset; normal users), object accuracy over the moving part: "
          f"{ref_moving.mean():.1f} % (at 10 / 20 / 30 % of it: {ref_moving[10]:.0f} / {ref_moving[20]:.0f} / "
          f"{ref_moving[30]:.0f} %); GRU at the same points: "
          + " / ".join(f"{res[('normal', 'gru')]['curve_object_moving'][j]:.0f}" for j in (10, 20, 30)) + " %")
    n_scenes = 6 if a.quick else 30
    scenes = scene_check({m: loaded[m][0] for m in models.THREE_OBJECT_KINDS}, mapping, n_scenes)
    for m, r in scenes.items():
        print(f"teleop scenes ({n_scenes} x 3 objects x 2 directions), {m}: goal object "
              f"{r['goal_object']:.1f} %, goal direction {r['goal_direction']:.1f} %, last frame object "
              f"{r['final_object']:.1f} %")
    png = out / "intent_accuracy.png"
    plot({m: res[("normal", m)] for m in models.THREE_OBJECT_KINDS}, png)
    with open(out / "intent_curves.csv", "w") as f:
        f.write("fraction," + ",".join(f"{m}_{k}" for m in models.THREE_OBJECT_KINDS for k in ("object", "direction"))
                + ",ceiling_object,ceiling_direction\n")
        for j, fr in enumerate(FRACTIONS):
            vals = [res[("normal", m)][f"curve_{k}"][j] for m in models.THREE_OBJECT_KINDS for k in ("object", "direction")]
            vals += [n["curve_ceiling_object"][j], n["curve_ceiling_direction"][j]]
            f.write(f"{100 * fr:.0f}," + ",".join(f"{v:.2f}" for v in vals) + "\n")
    print(f"plot: {png}")
    best = res[("normal", "gru")]
    keys = ["object_acc", "direction_acc", "object_ceiling", "direction_ceiling", "object_acc_moving",
            "direction_acc_moving", "object_100_at", "direction_final"]
    parts = [f"{k}={best[k]:.1f}" for k in keys]
    for m in models.THREE_OBJECT_KINDS:
        r = res[("normal", m)]
        parts += [f"{m}_{k}={r[k]:.1f}" for k in keys + ["object_at30", "direction_at30", "goal_object",
                                                         "goal_direction", "goal_fired"]]
    for kind in kinds[1:]:
        for m in models.THREE_OBJECT_KINDS:
            r = res[(kind, m)]
            parts += [f"{kind}_{m}_{k}={r[k]:.1f}" for k in ("object_acc", "direction_acc", "goal_object",
                                                           "goal_direction")]
    parts.append(f"heading_reference_moving={ref_moving.mean():.1f}")
    for m, r in scenes.items():
        parts += [f"scenes_{m}_{k}={v:.1f}" for k, v in r.items()]
    parts.append(f"episodes={n['episodes']}")
    print("RESULT " + " ".join(parts))


if __name__ == "__main__":
    main()
