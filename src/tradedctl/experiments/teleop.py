"""The paper's Table III: traded control with Early and Late modes.

    python -m tradedctl.experiments.teleop [--episodes 12] [--seed 0] [--tracker particle]
        [--users normal noisy biased] [--modes early late] [--out results/teleop] [--quick] [--ros]

For each user type and mode, ``--episodes`` seeded episodes (the same seeds,
hence the same scenes, users and choices, for both modes): time until
execution (summed over the three picks), episode duration (planning and robot
motion included), object and direction prediction accuracy at the moment
the goal was decided; mean +- std and the MEAN column, the paper's table
first. Episodes run in one process through ``control.episode`` (the library
objects the nodes use); ``--ros`` runs them through ``teleop.launch``
instead. Saves ``teleop.csv`` (per episode), ``picks.csv`` (per pick: goal (object, direction and the true ones), end of
the demonstration, plan and motion times from the demonstration's start) and ``timeline_<mode>.png`` (one episode per
mode: hand speed, predicted probabilities, goal identified, planning, robot
motion).
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tradedctl.intent.hand import FRAME_RATE

PAPER = {  # Table III of the paper: (mean, std) per (criterion, mode, user)
    ("until_execution", "early"): [(9.6, 1.1), (10.3, 0.9), (10.1, 1.3)],
    ("until_execution", "late"): [(14.6, 1.4), (14.7, 1.2), (14.1, 1.5)],
    ("duration", "early"): [(33.1, 5.6), (32.5, 3.7), (33.9, 5.3)],
    ("duration", "late"): [(38.6, 5.1), (39.2, 3.1), (38.1, 5.4)],
    ("object_accuracy", "early"): [(0.86, 0.49), (0.89, 0.47), (0.89, 0.62)],
    ("object_accuracy", "late"): [(0.97, 0.28), (0.97, 0.28), (0.89, 0.62)],
    ("direction_accuracy", "early"): [(0.94, 0.37), (0.97, 0.28), (0.89, 0.62)],
    ("direction_accuracy", "late"): [(1.0, 0.0), (0.97, 0.28), (0.97, 0.28)],
}
CRITERIA = (("until_execution", "Time until execution (s)"), ("duration", "Episode duration (s)"),
            ("object_accuracy", "Object prediction"), ("direction_accuracy", "Direction prediction"))
USERS = ("normal", "noisy", "biased")
MODES = ("early", "late")


def table(rows: dict, users, modes, source: str) -> str:
    """rows[(criterion, mode, user)] = (mean, std)."""
    head = f"{'':26s}{'mode':6s}" + "".join(f"{u:>16s}" for u in users) + f"{'MEAN':>8s}"
    lines = [f"--- {source} ---", head]
    for key, label in CRITERIA:
        for m in modes:
            cells = [rows.get((key, m, u), (np.nan, np.nan)) for u in users]
            mean = np.nanmean([c[0] for c in cells])
            lines.append(f"{label:26s}{m:6s}" + "".join(f"{c[0]:9.2f} ±{c[1]:5.2f}" for c in cells)
                         + f"{mean:8.2f}")
    return "\n".join(lines)


def paper_rows():
    return {(k, m, u): PAPER[(k, m)][i] for (k, m) in PAPER for i, u in enumerate(USERS)}


def _field(pick, key):
    """A field of a ``Pick`` or of its dict (as ``traded_control``'s result file holds it)."""
    return pick[key] if isinstance(pick, dict) else getattr(pick, key)


def _opt(pick, key):
    """:func:`_field`, or None where the pick does not carry ``key``."""
    return pick.get(key) if isinstance(pick, dict) else getattr(pick, key, None)


def plot_timeline(timeline: dict, picks, title: str, path: Path):
    """Hand speed, predicted probabilities, and per pick (``Pick`` objects or their
    dicts): demonstration start, goal decided, planning, robot motion."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    tl = timeline
    t = np.asarray(tl["t"], dtype=float)
    fig, ax = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    ax[0].plot(t, np.asarray(tl["speed"], dtype=float), lw=0.8)
    ax[0].set_ylabel("hand speed (m/s)")
    rows = [np.atleast_1d(np.asarray(r if r is not None else [], dtype=float)) for r in tl["p_object"]]
    width = max([len(r) for r in rows] + [len(tl["names"] or [])])
    po = np.full((len(t), width), np.nan)      # the set model's object list shrinks as objects are picked
    for i, r in enumerate(rows):
        po[i, :len(r)] = r
    for i, n in enumerate(tl["names"] or []):
        ax[1].plot(t, po[:, i], lw=0.8, label=n)
    ax[1].set_ylabel("P(object)")
    ax[1].legend(loc="upper left", fontsize=8)
    pdir = np.asarray(tl["p_direction"], dtype=float).reshape(len(t), -1)
    ax[2].plot(t, pdir[:, 0], lw=0.8, label="top")
    ax[2].plot(t, pdir[:, 1], lw=0.8, label="right")
    ax[2].set_ylabel("P(direction)")
    ax[2].legend(loc="upper left", fontsize=8)
    for p in picks:
        for a in ax:
            a.axvline(_field(p, "demo_start"), color="k", lw=0.6, ls=":")
            if _field(p, "goal_time") is not None:
                a.axvline(_field(p, "goal_time"), color="r", lw=1.0)
            if _field(p, "plan_start") is not None and _field(p, "plan_end") is not None:
                a.axvspan(_field(p, "plan_start"), _field(p, "plan_end"), color="orange", alpha=0.4)
            if _field(p, "exec_start") is not None and _field(p, "exec_end") is not None:
                a.axvspan(_field(p, "exec_start"), _field(p, "exec_end"), color="green", alpha=0.15)
    ax[2].set_xlabel("episode time (s)  [dotted: demonstration start, red: goal decided, "
                     "orange: planning, green: robot motion]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def time_budget(picks) -> dict:
    """Per episode, summed over its picks (``Pick`` objects or their dicts): the
    number of picks, demonstration time, planning time and robot motion time, s."""
    def span(p, a, b):
        ta, tb = _field(p, a), _field(p, b)
        return tb - ta if ta is not None and tb is not None else 0.0
    return {"picks": len(picks), "demonstration": sum(span(p, "demo_start", "demo_end") for p in picks),
            "planning": sum(span(p, "plan_start", "plan_end") for p in picks),
            "motion": sum(span(p, "exec_start", "exec_end") for p in picks)}


def early_saving_bound(late_budgets, late_durations, earliest_goal_s: float) -> float:
    """The most Early could save against Late, in % of Late's duration: every goal
    decided at the goal rule's earliest frame (``earliest_goal_s`` into every
    demonstration) and the robot's planning and motion unchanged, Early gains at
    most the rest of each demonstration, ``demonstration - earliest_goal_s``."""
    gains = [max(b["demonstration"] - b["picks"] * earliest_goal_s, 0.0) for b in late_budgets]
    return 100.0 * float(np.mean(gains)) / float(np.mean(late_durations))


def from_json(path: Path, out: Path):
    """Print the Table III row of one recorded episode (``traded_control``'s
    ``~result_file``) under the paper's table, and plot its timeline."""
    import json
    d = json.loads(Path(path).read_text())
    s, user = d["summary"], d.get("user", "normal")
    print(table(paper_rows(), USERS, MODES, "paper (Oh et al., Table III; 12 episodes)"))
    num = lambda v: float("nan") if v is None else float(v)     # strict JSON: null for NaN
    rows = {(k, s["mode"], user): (num(s[k]), 0.0) for k, _ in CRITERIA}
    print(table(rows, [user], [s["mode"]], f"this episode (teleop.launch, {s['mode']} mode, {user} user, "
                                           f"seed {d.get('seed', '?')})"))
    ok = sum(bool(x) for x in s.get("picks_ok", []))
    print(f"picks: user chose {s.get('user_order')}, robot picked {s.get('order')}; {ok}/{s['picks']} succeeded")
    out.mkdir(parents=True, exist_ok=True)
    png = out / f"timeline_{s['mode']}.png"
    plot_timeline(d["timeline"], d["picks"], f"{s['mode']} mode, {user} user (teleop.launch)", png)
    print(f"plot: {png}")
    print("RESULT " + " ".join(f"{s['mode']}_{k}={num(s[k]):.3f}" for k in
                               ("duration", "until_execution", "object_accuracy", "direction_accuracy")))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--users", nargs="+", default=list(USERS), choices=USERS)
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    ap.add_argument("--tracker", default="particle", choices=("particle", "gaussian"))
    ap.add_argument("--intent-model", default="set", choices=("mlp", "gru", "set"))
    ap.add_argument("--goal-rule", default=None, choices=("calibrated", "paper"),
                    help="the intent side's goal rule (default: config/intent.yaml's, as the intent node)")
    ap.add_argument("--intent-model-dir", default="", help="the intent model's weights directory "
                                                            "('' = the package's models/)")
    ap.add_argument("--family", default="a", choices=("a", "b", "c"), help="the simulated users' family "
                                                                           "(tradedctl.intent.families; c: the "
                                                                           "held-out condition)")
    ap.add_argument("--out", type=Path, default=Path("results/teleop"))
    ap.add_argument("--quick", action="store_true", help="2 episodes, normal user")
    ap.add_argument("--ros", action="store_true", help="run the episodes through teleop.launch")
    ap.add_argument("--from-json", type=Path, help="only report one recorded episode (traded_control's result_file)")
    a = ap.parse_args(argv)
    if a.from_json:
        return from_json(a.from_json, a.out)
    if a.quick:
        a.episodes, a.users = 2, ["normal"]
    a.out.mkdir(parents=True, exist_ok=True)
    print(table(paper_rows(), USERS, MODES, "paper (Oh et al., Table III; 12 episodes)"))

    if a.ros:
        from functools import partial
        from tradedctl.control.ros_episode import run_ros_episode
        from tradedctl.intent.predictor import IntentPredictor, load_config
        runner = partial(run_ros_episode, model=a.intent_model, goal_rule=a.goal_rule, family=a.family,
                         model_dir=a.intent_model_dir)
        pipe = None
        cfg = dict(load_config(), **({"model_dir": a.intent_model_dir} if a.intent_model_dir else {}))
        rule = IntentPredictor.from_params(cfg, a.intent_model, a.goal_rule).rule   # the node's
    else:
        from functools import partial
        from tradedctl.control.episode import Pipeline, run_episode
        from tradedctl.sim.world import World
        pipe = Pipeline.load(a.tracker, a.intent_model, goal_rule=a.goal_rule, model_dir=a.intent_model_dir or None)
        rule = pipe.predictor.rule
        runner = partial(run_episode, world=World(seed=a.seed, noise=True), family=a.family)   # one world
    per, budgets = {}, {}
    records, pick_rows = [], []
    jobs = [(u, m, a.seed + i) for u in a.users for i in range(a.episodes) for m in a.modes]
    for u, m, s in tqdm(jobs, desc="episodes"):
        res = runner(pipe, mode=m, user=u, seed=s) if pipe is not None else runner(mode=m, user=u, seed=s,
                                                                                   tracker=a.tracker)
        summ = res.summary
        per.setdefault((m, u), []).append(summ)
        budgets.setdefault((m, u), []).append(time_budget(res.supervisor.picks))
        records.append(dict(user=u, mode=m, seed=s, objects=" ".join(res.objects), **summ,
                            messages=" | ".join(_field(p, "message") for p in res.supervisor.picks
                                                if _field(p, "message"))))
        for p in res.supervisor.picks:     # per pick, times from its demonstration's start
            t0 = _field(p, "demo_start")
            rel = lambda k: None if _field(p, k) is None else round(_field(p, k) - t0, 3)
            pick_rows.append(dict(user=u, mode=m, seed=s, pick=_field(p, "index"), object=_field(p, "object_name"),
                                  true_object=_field(p, "true_object"), direction=_opt(p, "direction"),
                                  true_direction=_opt(p, "true_direction"), success=_field(p, "success"),
                                  **{k: rel(k) for k in ("goal_time", "demo_end", "plan_end", "exec_start",
                                                         "exec_end")}, start=round(t0, 3)))
        if u == a.users[0] and s == a.seed:
            plot_timeline(res.timeline, res.supervisor.picks, f"{m} mode, {u} user, seed {s}: objects "
                          f"{', '.join(res.objects)}", a.out / f"timeline_{m}.png")
    rows = {}
    for (m, u), ss in per.items():
        for key, _ in CRITERIA:
            v = np.array([x[key] for x in ss], dtype=float)
            rows[(key, m, u)] = (float(np.nanmean(v)), float(np.nanstd(v)))
    with open(a.out / "teleop.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(records[0]))
        w.writeheader()
        w.writerows(records)
    with open(a.out / "picks.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(pick_rows[0]))
        w.writeheader()
        w.writerows(pick_rows)
    print(table(rows, a.users, a.modes, f"ours ({a.episodes} episodes per cell, seeds {a.seed}.."
                                        f"{a.seed + a.episodes - 1}, tracker {a.tracker}, intent {a.intent_model}, family {a.family}"))
    picks = sum(r["picks"] for r in records)
    lifted = sum(r["lifted"] for r in records)
    change = {}       # Early's episode duration against Late's, %
    for u in a.users:
        if ("early", u) in per and ("late", u) in per:
            e = np.mean([x["duration"] for x in per[("early", u)]])
            l_ = np.mean([x["duration"] for x in per[("late", u)]])
            change[u] = 100 * (e - l_) / l_
            print(f"{u:8s}: Early episode duration {change[u]:+.1f} % vs Late")
    print(f"picks physically successful (object lifted): {lifted}/{picks} = {100 * lifted / max(picks, 1):.1f} %")
    earliest = rule.earliest_frames / FRAME_RATE
    print(f"goal rule: {rule.name} {rule.to_dict()} (config/intent.yaml; intent model {a.intent_model})")
    print("time budget per episode (mean s): demonstration / planning / robot motion / duration")
    for (m, u), bs in budgets.items():
        print(f"  {u:8s}{m:6s}" + " / ".join(f"{np.mean([b[k] for b in bs]):5.2f}" for k in
                                            ("demonstration", "planning", "motion"))
              + f" / {np.mean([x['duration'] for x in per[(m, u)]]):5.2f}")
    bounds = {}
    for u in a.users:
        if ("late", u) in budgets:
            bounds[u] = early_saving_bound(budgets[("late", u)], [x["duration"] for x in per[("late", u)]],
                                           earliest)
            print(f"{u:8s}: Early can be at most {bounds[u]:.1f} % shorter than Late (every goal decided "
                  f"{earliest:.2f} s into its demonstration, the goal rule's earliest frame)")
    print(f"plots: {a.out}/timeline_*.png, table: {a.out}/teleop.csv")

    def mean_of(key, m):
        vals = [rows[(key, m, u)][0] for u in a.users if (key, m, u) in rows]
        return float(np.mean(vals)) if vals else float("nan")
    kv = {f"{m}_duration": mean_of("duration", m) for m in a.modes}
    kv.update({f"{m}_until_exec": mean_of("until_execution", m) for m in a.modes})
    kv.update({f"{m}_object": mean_of("object_accuracy", m) for m in a.modes})
    kv.update({f"{m}_direction": mean_of("direction_accuracy", m) for m in a.modes})
    kv["lifted_pct"] = 100.0 * lifted / max(picks, 1)
    kv.update({f"{u}_early_saving_bound_pct": b for u, b in bounds.items()})
    kv.update({f"{u}_early_vs_late_pct": c for u, c in change.items()})
    kv["episodes"] = a.episodes
    print("RESULT " + " ".join(f"{k}={v:.3f}" for k, v in kv.items()))


if __name__ == "__main__":
    main()
