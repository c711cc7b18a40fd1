"""The bad-call and bad-frame probe (issue 15).

    python -m tradedctl.experiments.probe [--seed 0] [--out results/probe]

Starts ``launch/probe.launch`` (the system without a user, a master of its
own), runs ``tradedctl.ros.probe`` against it (every case listed there: bad
trajectories and head moves for the sim, bad plan, find and track requests,
bad depth frames, camera_info, hand frames, intents, key presses and
object poses) and writes ``probe.json`` and ``probe.md``: each case with its
answer, and the totals: calls that hung, nodes that crashed (a pid that
changed), and refused calls that changed the state they were refused from.
Runs through subprocesses; no rospy here.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from tradedctl.control.ros_episode import free_port
from tradedctl.experiments.faults import stop


def table(results) -> str:
    lines = ["| # | category | case | answer | hang | crash | state changed |", "|---|---|---|---|---|---|---|"]
    for i, r in enumerate(results):
        ans = r["answer"].replace("|", "/").replace("\n", " ")[:140]
        lines.append(f"| {i + 1} | {r['category']} | {r['case']} | {ans} | {'HANG' if r['hang'] else ''} | "
                     f"{', '.join(r['crashed'])} | {'; '.join(r['state_changed'])} |")
    n = len(results)
    refused = [r for r in results if r["refused"] and r["kind"] != "valid"]
    lines += ["", f"**Totals:** {n} cases ({sum(r['kind'] == 'call' for r in results)} calls, "
                  f"{sum(r['kind'] == 'topic' for r in results)} bursts of bad messages); "
                  f"hangs {sum(r['hang'] for r in results)}, crashes {sum(bool(r['crashed']) for r in results)}, "
                  f"refused calls that changed state {sum(bool(r['state_changed']) for r in refused)}; "
                  f"calls answered success=true {sum(r['kind'] == 'call' and not r['refused'] for r in results)}."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("results/probe"))
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://localhost:{port}")
    log = open(a.out / "launch.log", "w")
    launch = subprocess.Popen(["roslaunch", "-p", str(port), "tradedctl", "probe.launch", f"seed:={a.seed}"],
                              stdout=log, stderr=subprocess.STDOUT, env=env)
    out = a.out / "probe.json"
    try:
        from tradedctl.experiments.faults import wait_for_master
        wait_for_master(env["ROS_MASTER_URI"], 120.0)
        subprocess.run([sys.executable, "-m", "tradedctl.ros.probe", str(out)], env=env, check=False, timeout=3000)
    finally:
        stop(launch)
    results = json.loads(out.read_text())
    (a.out / "probe.md").write_text(table(results) + "\n")
    print(table(results))


if __name__ == "__main__":
    main()
