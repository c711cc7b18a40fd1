"""Cross-family goal benchmark of the per-object ``set`` intent model: train on one
family of simulated users, test on the other (and within the family), per user
kind and per number of objects, with the calibrated and the paper's goal rule;
calibration (ECE, reliability plot) on the held-out family.

    python -m tradedctl.experiments.intent_families --seed 0 \\
        --models a=datasets/intent_models/train_a b=datasets/intent_models/train_b [--quick]

Test family ``c`` is a held-out condition: family B's motion model with
persons drawn from wider ranges (:meth:`tradedctl.intent.users_b.PersonB.draw_wide`),
which no model is trained on and no choice sees, except a model trained on it (session 10,
``train_set --families b c``, named ``bc=DIR``: its rows on c are "within"). Test family
``d`` (session 10) is held out for every model: family A's motion model with persons drawn
from wider ranges (:meth:`tradedctl.intent.users.Person.draw_wide`).

``--models`` names each model directory by the family it was trained on
(``python -m tradedctl.intent.train_set --families a --out ...``); ``ab``
(or a directory trained on both, such as the committed ``models/``) gives
within-family rows only. Test episodes: the ``test`` persons of each family
(user seeds 2101-2106, their own layouts, seeds 70000+), never used in
training or in any choice (epochs, temperatures and the rule's thresholds
come from the ``validation`` persons of the training family).

Per row: goal decided before the end of the demonstration (%); the goal's
object, direction and both right (%; an undecided episode's goal is the last
frame's arg-max, as the supervisor's Late fallback); per-frame object and
direction accuracy over the moving part (movement onset to end); mean
decision time after movement onset (s) and in % of the demonstration. The
chance row is a predictor that guesses.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from tradedctl.intent import calibration, dataset, models
from tradedctl.intent.goal import CalibratedGoalRule, GoalRule
from tradedctl.intent.hand import FRAME_RATE, LeapMapping
from tradedctl.intent.predictor import predict_set
from tradedctl.intent.setmodel import goal_evidence, object_heights
from tradedctl.intent.users import USER_KINDS

COLS = ("decided", "object", "direction", "both", "frame_object", "frame_direction", "decision_s", "decision_pct")


def test_sequences(family, kind, n_objects=3, layouts_per_user=5, seed=0, n_users=None):
    from tradedctl.intent.train_set import sequences
    return sequences(family, "test", kind, 1000 + seed, n_objects=n_objects, layouts_per_user=layouts_per_user,
                     n_users=n_users)


def score(model, meta, seqs, rule_name="calibrated"):
    """The row's figures (and ``nll``: the mean -log P(true object) over the moving part), and the
    moving-part (confidence, correct) pairs of both heads."""
    To, Td = float(meta.get("temperature_object", 1.0)), float(meta.get("temperature_direction", 1.0))
    rule = GoalRule(80, 300) if rule_name == "paper" else CalibratedGoalRule(**meta["rule"])
    heading = rule_name != "calibrated_noheading"      # an ablation: the heading evidence left out
    dec, ro, rd, fo, fd, t_dec, f_dec, nl = [], [], [], [], [], [], [], []
    conf = {"object": ([], []), "direction": ([], [])}
    for s in seqs:
        po, pd, net_obj = predict_set(model, s, To, Td, meta.get("geometry"), net_obj=True)
        shown = goal_evidence(s.hand, s.objects, po.argmax(1), pd.argmax(1), heading=heading,
                              heights=object_heights(s.names), net_obj=net_obj)
        j, ok_o, ok_d = calibration.goal_outcome(rule, po, pd, s.travel, s.obj, s.direction, shown=shown)
        dec.append(j is not None)
        ro.append(ok_o)
        rd.append(ok_d)
        if j is not None:
            t_dec.append((s.index[j] - s.onset) / FRAME_RATE)
            f_dec.append(100 * s.index[j] / (s.n_frames - 1))
        m = s.index >= s.onset
        fo.append(po[m].argmax(1) == s.obj)
        fd.append(pd[m].argmax(1) == s.direction)
        nl.append(-np.log(np.maximum(po[m, s.obj], 1e-12)))
        conf["object"][0].append(po[m].max(1)); conf["object"][1].append(fo[-1])
        conf["direction"][0].append(pd[m].max(1)); conf["direction"][1].append(fd[-1])
    ro, rd = np.array(ro), np.array(rd)
    row = {"decided": 100 * np.mean(dec), "object": 100 * ro.mean(), "direction": 100 * rd.mean(),
           "both": 100 * (ro & rd).mean(), "frame_object": 100 * np.concatenate(fo).mean(),
           "frame_direction": 100 * np.concatenate(fd).mean(),
           "decision_s": float(np.mean(t_dec)) if t_dec else float("nan"),
           "decision_pct": float(np.mean(f_dec)) if f_dec else float("nan"), "episodes": len(seqs),
           "nll": float(np.concatenate(nl).mean())}
    return row, {k: (np.concatenate(a), np.concatenate(b)) for k, (a, b) in conf.items()}


def chance(seqs):
    n = np.mean([1.0 / s.objects.shape[1] for s in seqs])
    return {"decided": 0.0, "object": 100 * n, "direction": 50.0, "both": 50 * n, "frame_object": 100 * n,
            "frame_direction": 50.0, "decision_s": float("nan"), "decision_pct": float("nan"), "episodes": len(seqs)}


def fmt(label, r):
    return f"{label:<44}" + "".join(f"{r[c]:>10.1f}" for c in COLS) + f"{r['episodes']:>6d}"


def header():
    return f"{'row':<44}" + "".join(f"{c[:10]:>10}" for c in COLS) + f"{'n':>6}"


def plot_reliability(curves: dict, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, head in zip(axes, ("object", "direction")):
        ax.plot([0, 1], [0, 1], "k--", lw=0.8, label="perfect")
        for label, c in curves.items():
            conf, ok = c[head]
            pts = calibration.reliability(conf, ok)
            ax.plot([p[1] for p in pts], [p[2] for p in pts], "o-", ms=3,
                    label=f"{label} (ECE {calibration.ece(conf, ok):.1f} %)")
        ax.set_title(f"{head}: reliability over the moving part")
        ax.set_xlabel("calibrated confidence (arg-max probability)")
        ax.set_ylabel("accuracy")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description="cross-family intent goal benchmark")
    ap.add_argument("--seed", type=int, default=0, help="episode seed of the test split (+1000)")
    ap.add_argument("--models", nargs="+", default=["ab=models"],
                    help="TRAINED_ON=DIR, e.g. a=datasets/intent_models/train_a")
    ap.add_argument("--out", default="results/intent_families")
    ap.add_argument("--layouts", type=int, default=5, help="test layouts per person (6 persons, 4 reaches each)")
    ap.add_argument("--counts", nargs="+", type=int, default=[2, 3, 5, 7])
    ap.add_argument("--test-families", nargs="+", default=["a", "b", "c", "d"], choices=("a", "b", "c", "d"),
                    help="c: a held-out condition (family B's model, wider person ranges), unless a model was "
                         "trained on it (--models bc=DIR: then 'within'); d (session 10): family A's model, "
                         "wider person ranges, never trained on")
    ap.add_argument("--rules", nargs="+", default=["calibrated", "paper"],
                    choices=("calibrated", "paper", "calibrated_noheading"),
                    help="goal rules of the per-kind rows (calibrated_noheading: without the heading evidence)")
    ap.add_argument("--quick", action="store_true", help="2 persons, 2 layouts, normal users, 3 and 5 objects")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    n_users = 2 if a.quick else None
    layouts = 2 if a.quick else a.layouts
    kinds = ("normal",) if a.quick else USER_KINDS
    counts = [3, 5] if a.quick else a.counts
    loaded = {}
    for spec in a.models:
        trained, d = spec.split("=", 1)
        loaded[trained] = models.load("set", d)
    rows, curves, csv = {}, {}, []
    print("== goal per user kind (3 objects) ==")
    print(header())
    for test_fam in a.test_families:
        for kind in kinds:
            seqs = test_sequences(test_fam, kind, 3, layouts, a.seed, n_users)
            print(fmt(f"chance   test {test_fam} {kind}", chance(seqs)))
            for trained, (m, meta) in loaded.items():
                where = "within" if test_fam in trained else "CROSS"
                for rule in a.rules:
                    r, conf = score(m, meta, seqs, rule)
                    label = f"train {trained} -> test {test_fam} {kind:<6} {rule:<10} {where}"
                    rows[(trained, test_fam, kind, 3, rule)] = r
                    csv.append((trained, test_fam, kind, 3, rule, where, r))
                    print(fmt(label, r), flush=True)
                    if rule == "calibrated" and kind == "normal":
                        curves[f"train {trained} -> test {test_fam} ({where.lower()})"] = conf
    print("== goal per number of objects (normal users) ==")
    print(header())
    for n in counts:
        for test_fam in a.test_families:
            seqs = test_sequences(test_fam, "normal", n, layouts, a.seed, n_users)
            print(fmt(f"chance   test {test_fam} {n} objects", chance(seqs)))
            for trained, (m, meta) in loaded.items():
                where = "within" if test_fam in trained else "CROSS"
                r, _ = score(m, meta, seqs, "calibrated")
                rows[(trained, test_fam, "normal", n, "calibrated")] = r
                csv.append((trained, test_fam, "normal", n, "calibrated", where, r))
                print(fmt(f"train {trained} -> test {test_fam} {n} objects calibrated {where}", r), flush=True)
    print("== calibration on the test family (moving part, calibrated probabilities) ==")
    ece_kv = {}
    for label, c in curves.items():
        e_o, e_d = calibration.ece(*c["object"]), calibration.ece(*c["direction"])
        ece_kv[label] = (e_o, e_d)
        print(f"{label:<40} ECE object {e_o:.2f} %, direction {e_d:.2f} %")
    for trained, (m, meta) in loaded.items():
        print(f"model trained on {trained}: T_object {meta.get('temperature_object', 1):.3f}, T_direction "
              f"{meta.get('temperature_direction', 1):.3f}, rule {meta.get('rule')}, geometry {meta.get('geometry')}")
    png = out / "reliability.png"
    plot_reliability(curves, png)
    with open(out / "intent_families.csv", "w") as f:
        f.write("trained_on,test_family,kind,objects,rule,where," + ",".join(COLS) + ",episodes\n")
        for t, tf, k, n, rule, where, r in csv:
            f.write(f"{t},{tf},{k},{n},{rule},{where}," + ",".join(f"{r[c]:.2f}" for c in COLS)
                    + f",{r['episodes']}\n")
    print(f"plot: {png}, table: {out / 'intent_families.csv'}")
    kv = []
    for (t, tf, k, n, rule), r in rows.items():
        if rule == "calibrated":
            kv += [f"{t}_to_{tf}_{k}_{n}_{c}={r[c]:.1f}" for c in ("decided", "both", "frame_object",
                                                                    "frame_direction")]
    for label, (eo, ed) in ece_kv.items():
        key = label.split(" (")[0].replace("train ", "").replace(" -> test ", "_to_")
        kv += [f"ece_object_{key}={eo:.2f}", f"ece_direction_{key}={ed:.2f}"]
    print("RESULT " + " ".join(kv))


if __name__ == "__main__":
    main()
