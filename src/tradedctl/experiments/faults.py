"""Fault injection over whole teleop episodes (issue 15).

    python -m tradedctl.experiments.faults [--episodes 5] [--seed 0]
        [--cases particle_tracker object_initializer intent planner two] [--out results/faults]
        [--timeout 900]

Each episode is ``teleop.launch`` (Early, Normal user, the episode's seeded
scene and objects, a master of its own) with ``fault_injector``
(``tradedctl.ros.fault_injector``) beside it, which SIGKILLs the case's node
(``two``: two at once, particle_tracker + object_initializer on even
episodes, intent + planner on odd ones) at a seeded random moment of a pick:
pick 0-2, phase demonstrating / planning / executing, then 0-1.5 s (planning:
0-0.8 s). The launch file respawns the node; traded_control must say so and
go on. Per case:

- **complete**: share of episodes whose result file lists 3 successful picks;
- **result / strict JSON**: the result file exists and parses with NaN and
  Infinity refused;
- **named <= 2 s**: share of kills after which a status said ``recovering``
  and named every killed node (in ``unavailable`` or the message) within 2 s
  (wall clock);
- **kill -> recovering** and **recovering -> back** (wall s, medians):
  until the first status naming the node, and from there until the first
  status no longer ``recovering``.

The "do nothing" baseline row: the same episodes with no kill (case
``none``), run with ``--cases none``. Rows in ``faults.csv``, the table in
``faults.md``. Runs through subprocesses (roslaunch, rosrun); no rospy here.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tradedctl.control.episode import episode_objects
from tradedctl.control.ros_episode import free_port

CASES = ("particle_tracker", "object_initializer", "intent", "planner", "two")
PHASES = ("demonstrating", "planning", "executing")
PAIRS = (("particle_tracker", "object_initializer"), ("intent", "planner"))


def fault_plan(case: str, seed: int, k: int) -> dict:
    """The seeded kill of episode ``k`` of ``case``: nodes, pick, phase, delay."""
    rng = np.random.default_rng([seed, CASES.index(case) if case in CASES else 99, k])
    nodes = list(PAIRS[k % 2]) if case == "two" else ([] if case == "none" else [case])
    phase = str(PHASES[rng.integers(3)])
    return {"nodes": nodes, "pick": int(rng.integers(3)), "phase": phase,
            "delay": float(rng.uniform(0.0, 0.8 if phase == "planning" else 1.5))}


def strict_load(text: str):
    def bad(c):
        raise ValueError(f"not strict JSON: {c}")
    return json.loads(text, parse_constant=bad)


def names_node(status: dict, node: str) -> bool:
    return any(node in u for u in status["unavailable"]) or node in status["message"]


def analyse(inj: dict, result_text) -> dict:
    """One episode's figures from the injector's record and the result file's text (None: none)."""
    out = {"result": result_text is not None, "strict_json": False, "picks_ok": 0, "complete": False,
           "killed": False, "kill_phase": "", "named_s": None, "back_s": None, "named_2s": False}
    if result_text is not None:
        try:
            d = strict_load(result_text)
            out["strict_json"] = True
            out["picks_ok"] = int(sum(bool(x) for x in d["summary"].get("picks_ok", [])))
            out["complete"] = out["picks_ok"] >= 3
            out["interrupted"] = int(d["summary"].get("interrupted_demonstrations", 0))
            out["resumed"] = int(d["summary"].get("resumed_picks", 0))
        except (ValueError, KeyError, TypeError) as e:
            out["json_error"] = str(e)
    kill = (inj or {}).get("kill")
    if not kill:
        return out
    out["killed"], out["kill_phase"] = True, f"{kill['phase']} (pick {kill['pick']})"
    after = [s for s in inj["statuses"] if s["wall"] >= kill["wall"]]
    named = next((s for s in after if s["phase"] == "recovering"
                  and all(names_node(s, n) for n in kill["nodes"])), None)
    if named is None:      # named one by one (two nodes): the moment the last was first named
        firsts = [next((s["wall"] for s in after if s["phase"] == "recovering" and names_node(s, n)), None)
                  for n in kill["nodes"]]
        t_named = max(firsts) if firsts and None not in firsts else None
    else:
        t_named = named["wall"]
    if t_named is not None:
        out["named_s"] = t_named - kill["wall"]
        out["named_2s"] = out["named_s"] <= 2.0
        back = next((s for s in after if s["wall"] > t_named and s["phase"] != "recovering"), None)
        if back is not None:
            out["back_s"] = back["wall"] - t_named
    return out


def stop(proc, timeout: float = 30.0) -> None:
    """Terminate a child (a roslaunch, a node), kill it if it has not ended within ``timeout`` s."""
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()


def wait_for_master(uri: str, timeout: float) -> bool:
    import xmlrpc.client
    end = time.time() + timeout
    while time.time() < end:
        try:
            xmlrpc.client.ServerProxy(uri).getPid("/faults")
            time.sleep(2.0)       # roslaunch sets the parameters next
            return True
        except OSError:
            time.sleep(0.5)
    return False


def run_episode(case: str, seed: int, k: int, timeout: float, keep: Path) -> dict:
    plan = fault_plan(case, seed, k)
    ep_seed = seed + k
    objects = episode_objects(ep_seed)
    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://localhost:{port}")
    with tempfile.TemporaryDirectory() as d:
        result, injf, log = Path(d) / "episode.json", Path(d) / "injector.json", keep / f"{case}_{k}.log"
        t0 = time.time()
        with open(log, "w") as f:
            launch = subprocess.Popen(
                ["roslaunch", "-p", str(port), "tradedctl", "teleop.launch", "mode:=early", "user:=normal",
                 f"seed:={ep_seed}", f"objects:=[{', '.join(objects)}]", f"result_file:={result}",
                 "exit_when_done:=true"], stdout=f, stderr=subprocess.STDOUT, env=env)
            inj = None
            if plan["nodes"]:
                wait_for_master(env["ROS_MASTER_URI"], 120.0)
                inj = subprocess.Popen(
                    ["rosrun", "tradedctl", "fault_injector", f"_nodes:={','.join(plan['nodes'])}",
                     f"_pick:={plan['pick']}", f"_phase:={plan['phase']}", f"_delay:={plan['delay']}",
                     f"_out:={injf}"], stdout=f, stderr=subprocess.STDOUT, env=env)
            try:
                launch.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                stop(launch)
            if inj is not None:
                inj.terminate()
                try:
                    inj.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    inj.kill()
        wall = time.time() - t0
        text = result.read_text() if result.is_file() else None
        injd = json.loads(injf.read_text()) if injf.is_file() else None
        if text is not None:
            (keep / f"{case}_{k}.result.json").write_text(text)
        if injd is not None:
            (keep / f"{case}_{k}.injector.json").write_text(json.dumps(injd))
    row = {"case": case, "episode": k, "seed": ep_seed, "objects": " ".join(objects),
           "target": f"{'+'.join(plan['nodes']) or '-'} in {plan['phase']} of pick {plan['pick']} "
                     f"+{plan['delay']:.2f} s", "wall_s": round(wall, 1)}
    row.update(analyse(injd, text))
    return row


def table(rows) -> str:
    lines = ["| case | episodes | with a result | strict JSON | complete (3 picks) | killed | "
             "named <= 2 s | kill -> named, median (max) s | named -> back, median (max) s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for case in dict.fromkeys(r["case"] for r in rows):
        rs = [r for r in rows if r["case"] == case]
        n = len(rs)
        k = [r for r in rs if r["killed"]]
        nm = [r["named_s"] for r in k if r["named_s"] is not None]
        bk = [r["back_s"] for r in k if r["back_s"] is not None]
        med = lambda v: f"{statistics.median(v):.2f} ({max(v):.2f})" if v else "-"
        lines.append(f"| {case} | {n} | {sum(r['result'] for r in rs)}/{n} | {sum(r['strict_json'] for r in rs)}/{n} | "
                     f"{sum(r['complete'] for r in rs)}/{n} ({100 * sum(r['complete'] for r in rs) / n:.0f} %) | "
                     f"{len(k)}/{n} | {sum(r['named_2s'] for r in k)}/{len(k) or 1} | {med(nm)} | {med(bk)} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES) + ["none"])
    ap.add_argument("--out", type=Path, default=Path("results/faults"))
    ap.add_argument("--timeout", type=float, default=900.0, help="wall s per episode")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    csv_path = a.out / "faults.csv"
    # episode-major: a run cut short still has every case
    jobs = [(c, k) for k in range(a.episodes) for c in a.cases]
    for case, k in tqdm(jobs, desc="fault episodes"):
        row = run_episode(case, a.seed, k, a.timeout, a.out)
        rows.append(row)
        tqdm.write(json.dumps(row))
        keys = list(dict.fromkeys(key for r in rows for key in r))
        with open(csv_path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
        (a.out / "faults.md").write_text(table(rows) + "\n")
    print(table(rows))


if __name__ == "__main__":
    main()
