"""Overload of the trackers (issue 15): 60 and 200 Hz depth into each tracker.

    python -m tradedctl.experiments.overload [--seconds 120] [--rates 60 200]
        [--trackers particle gaussian] [--seed 0] [--out results/overload]

Each (tracker, rate) runs ``<tracker>_tracker.launch`` on a master of its own
(wall time) and ``tradedctl.ros.overload`` beside it: achieved input rate,
output rate, output latency p50 / p95 / max (output arrival minus the depth
stamp), the tracker's RSS at start, half-way and end, its growth over the
second half (MB/min), and its CPU seconds. The
trivial baseline row is 2 Hz (below the tracker's capacity: no frame
dropped). Writes ``overload.json`` and ``overload.md``. Subprocesses only;
no rospy here.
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


def run(tracker: str, rate: float, seconds: float, seed: int, log) -> dict:
    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://localhost:{port}")
    launch = subprocess.Popen(["roslaunch", "-p", str(port), "tradedctl", f"{tracker}_tracker.launch"],
                              stdout=log, stderr=subprocess.STDOUT, env=env)
    try:
        from tradedctl.experiments.faults import wait_for_master
        wait_for_master(env["ROS_MASTER_URI"], 120.0)
        p = subprocess.run([sys.executable, "-m", "tradedctl.ros.overload", f"{tracker}_tracker", str(rate),
                            str(seconds), str(seed)], env=env, capture_output=True, text=True,
                           timeout=seconds + 400)
        log.write(p.stderr[-3000:])
        line = [x for x in p.stdout.splitlines() if x.startswith("{")]
        return json.loads(line[-1]) if line else {"tracker": tracker, "rate_asked": rate, "error": p.stderr[-500:]}
    finally:
        stop(launch)


def table(rows) -> str:
    lines = ["| tracker | asked Hz | achieved in Hz | out Hz | latency p50 / p95 / max (s) | RSS start -> half -> end (MB) | "
             "2nd-half growth (MB/min) | tracker CPU s | s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['tracker']} | {r['rate_asked']} | error | | | | | | |")
            continue
        lines.append(f"| {r['tracker']} | {r['rate_asked']:g} | {r['rate_in']} | {r['rate_out']} | "
                     f"{r['latency_p50']} / {r['latency_p95']} / {r['latency_max']} | "
                     f"{r['rss_start_mb']} -> {r.get('rss_half_mb')} -> {r['rss_end_mb']} | "
                     f"{r.get('rss_growth_second_half_mb_per_min')} | {r['tracker_cpu_s']} | {r['seconds']} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[2.0, 60.0, 200.0])
    ap.add_argument("--trackers", nargs="+", default=["particle", "gaussian"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("results/overload"))
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    with open(a.out / "launch.log", "w") as log:
        for t in a.trackers:
            for r in a.rates:
                rows.append(run(t, r, a.seconds if r > 2.0 else min(a.seconds, 30.0), a.seed, log))
                print(json.dumps(rows[-1]), flush=True)
                (a.out / "overload.json").write_text(json.dumps(rows))
                (a.out / "overload.md").write_text(table(rows) + "\n")
    print(table(rows))


if __name__ == "__main__":
    main()
