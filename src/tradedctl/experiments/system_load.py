"""What each node of ``teleop.launch`` costs during one episode, and what the trackers and
the planner get.

    python -m tradedctl.experiments.system_load [--seed 0] [--mode early] [--hosts one|split]
        [--out results/system_load] [--timeout 1800] [--arg rgb_rate:=0 ...]

Runs one episode of ``teleop.launch`` (the scene and user of ``run_main.sh``'s episode
``seed``: ``episode.episode_objects``) on a master of its own (a free port), and while it
runs samples once a wall second:

* every node's CPU time (utime + stime of ``/proc/<pid>/stat``; a node's child processes,
  e.g. the sim's render process, are their own rows), the sim clock (``/clock``) and the
  load average of the machine;
* the trackers' ``/diagnostics`` counters: depth frames that reached the tracker
  (``depth frames in``) and frames it tracked (``frames tracked``);
* the planner's log lines, which give the age of the object poses each plan starts from
  (now minus the stamp of the objects_state they came from, sim time).

It prints (and writes as CSV under ``--out``) the per-node table: CPU seconds, CPU share
(CPU s per wall s) and CPU seconds per sim second (which does not depend on how busy the
shared machine is, only on how much work a sim second asks for), the real-time factor,
the depth rate at the tracker and the tracker's output rate (per sim second, and per wall
second), the pose age at planning time (median, p95), and the episode's Table III row.
With ``--hosts split`` it also saves ``rosnode info`` of the split nodes and every node's
URI from the master (the addresses in use) to ``rosnode_info.txt``.

The rates and the RTF depend on the load of the machine (printed beside them); the CPU
seconds per sim second are the figure to compare between runs.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import subprocess
import time
from pathlib import Path

import numpy as np

from tradedctl.control.episode import episode_objects
from tradedctl.control.ros_episode import free_port
from tradedctl.experiments.faults import stop

CLK = os.sysconf("SC_CLK_TCK")
SPLIT_NODES = ("/object_initializer", "/particle_tracker", "/intent", "/planner", "/traded_control")


def _proc_table():
    """{pid: (ppid, cpu seconds, cmdline)} of every process we can read."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                st = f.read()
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        rest = st[st.rindex(")") + 2:].split()       # after "pid (comm) "
        out[int(d)] = (int(rest[1]), (int(rest[11]) + int(rest[12])) / CLK, cmd)
    return out


def _node_name(cmd: str) -> str | None:
    m = re.search(r"__name:=(\S+)", cmd)
    if m:
        return m.group(1)
    if "rosmaster" in cmd:
        return "rosmaster"
    return None


def sample_cpu(root_pid: int, known: dict | None = None) -> dict:
    """{row name: cpu seconds} of roslaunch ``root_pid``'s process tree: one row per node
    (its main process) and one per child process of a node with its subtree, named by the
    module it runs (``sim (tradedctl.sim.renderer)``: the sim's RGB render process;
    ``<node> (children)`` for one started otherwise).
    ``known``: {pid: row name} kept across samples, so that a node that is exiting (a
    zombie has no command line any more) keeps its row instead of becoming ``pid N``."""
    known = {} if known is None else known
    procs = _proc_table()
    kids = {}
    for pid, (ppid, _, _) in procs.items():
        kids.setdefault(ppid, []).append(pid)
    rows = {}
    if root_pid in procs:
        rows["roslaunch"] = procs[root_pid][1]

    def subtree(pid):
        s, stack = 0.0, [pid]
        while stack:
            p = stack.pop()
            s += procs[p][1]
            stack += kids.get(p, [])
        return s

    for pid in kids.get(root_pid, []):
        name = known.get(pid) or _node_name(procs[pid][2]) or f"pid {pid}"
        if not name.startswith("pid "):
            known[pid] = name
        rows[name] = rows.get(name, 0.0) + procs[pid][1]
        for child in kids.get(pid, []):
            what = known.get(child)
            if what is None:
                m = re.search(r"-m (\S+)", procs[child][2])
                what = known[child] = f"{name} ({m.group(1) if m else 'children'})"
            rows[what] = rows.get(what, 0.0) + subtree(child)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description="per-node CPU and the trackers' rates in one teleop.launch episode")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mode", default="early", choices=("early", "late"))
    ap.add_argument("--user", default="normal")
    ap.add_argument("--tracker", default="particle", choices=("particle", "gaussian"))
    ap.add_argument("--hosts", default="one", choices=("one", "split"))
    ap.add_argument("--picks", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("results/system_load"))
    ap.add_argument("--timeout", type=float, default=1800.0, help="wall seconds")
    ap.add_argument("--arg", action="append", default=[], metavar="NAME:=VALUE",
                    help="another teleop.launch argument (repeatable), e.g. rgb_rate:=0")
    a = ap.parse_args(argv)
    out = a.out
    out.mkdir(parents=True, exist_ok=True)
    objects = episode_objects(a.seed)
    port = free_port()
    os.environ["ROS_MASTER_URI"] = f"http://localhost:{port}"
    result = (out / "episode.json").resolve()
    if result.exists():
        result.unlink()
    cmd = ["roslaunch", "-p", str(port), "tradedctl", "teleop.launch", f"mode:={a.mode}", f"user:={a.user}",
           f"seed:={a.seed}", f"tracker:={a.tracker}", f"objects:=[{', '.join(objects)}]",
           f"n_picks:={a.picks}", f"result_file:={result}", "exit_when_done:=true", f"hosts:={a.hosts}",
           f"hosts_dir:={(out / 'hosts').resolve()}"] + list(a.arg)
    log_path = out / "launch.log"
    log = open(log_path, "w")
    launch = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))
    print("started:", " ".join(cmd), flush=True)

    from tradedctl.ros.system_monitor import GraphMonitor, save_addresses, wait_for_master
    t_start = time.monotonic()
    wait_for_master(120.0)
    graph = GraphMonitor()
    tracker = f"{a.tracker}_tracker"
    samples = []          # (wall, sim, loadavg, {row: cpu s}, depth in, tracked)
    known = {}            # pid -> row name
    info_done = a.hosts != "split"
    while launch.poll() is None and time.monotonic() - t_start < a.timeout:
        time.sleep(1.0)
        d = graph.diagnostics(tracker)
        cpu = sample_cpu(launch.pid, known)
        samples.append((time.monotonic(), graph.sim_time(), os.getloadavg()[0], cpu,
                        int(d.get("depth frames in", 0)), int(d.get("frames tracked", 0))))
        if not info_done and samples[-1][5] > 0:
            info_done = True
            save_addresses(out / "rosnode_info.txt", SPLIT_NODES)
        if len(samples) % 30 == 0:
            print(f"  wall {samples[-1][0] - t_start:.0f} s, sim {samples[-1][1]:.1f} s, load {samples[-1][2]:.1f}, "
                  f"depth in {samples[-1][4]}, tracked {samples[-1][5]}", flush=True)
    stop(launch)
    log.close()
    graph.close()
    return report(a, samples, log_path, result, out)


def report(a, samples, log_path: Path, result: Path, out: Path):
    (out / "samples.json").write_text(json.dumps(samples))
    text = log_path.read_text(errors="replace")
    ages = [float(x) for x in re.findall(r"planner: .*\(pose age ([0-9.eE+-]+) s\)", text)]
    row = json.loads(result.read_text()) if result.is_file() else None
    # the episode: from the first sample with sim time running to the last one
    run = [s for s in samples if s[1] > 0]
    if len(run) < 2:
        print("no sim time ran; see", log_path)
        return None
    w0, s0, _, c0, _, _ = run[0]
    last = max(range(len(run)), key=lambda i: run[i][1])       # the last sample sim time advanced to
    w1, s1 = run[last][0], run[last][1]
    wall, sim = w1 - w0, s1 - s0
    # a process's CPU time only grows: its largest sample up to the episode's end (nodes that
    # exit at the end drop out of the last samples)
    c1 = {}
    for smp in run[:last + 1]:
        for k, v in smp[3].items():
            c1[k] = max(c1.get(k, 0.0), v)
    names = sorted(set(c1), key=lambda n: -(c1[n] - c0.get(n, 0.0)))
    table = []
    for n in names:
        cs = c1[n] - c0.get(n, 0.0)
        table.append(dict(node=n, cpu_s=cs, cpu_share=cs / wall, cpu_s_per_sim_s=cs / sim if sim > 0 else float("nan")))
    total = sum(r["cpu_s"] for r in table)
    load = float(np.mean([s[2] for s in run]))
    # tracker rates: over the samples from its first tracked frame on
    tr = [s for s in run if s[5] > 0]
    rates = {}
    if len(tr) >= 2:
        dw, ds = tr[-1][0] - tr[0][0], tr[-1][1] - tr[0][1]
        din, dtr = tr[-1][4] - tr[0][4], tr[-1][5] - tr[0][5]
        rates = dict(depth_in_hz_sim=din / ds, tracked_hz_sim=dtr / ds, depth_in_hz_wall=din / dw,
                     tracked_hz_wall=dtr / dw, tracking_sim_s=ds, tracking_wall_s=dw)
    print(f"\nteleop.launch {a.mode} seed {a.seed} hosts:={a.hosts}: {sim:.1f} sim s in {wall:.1f} wall s, "
          f"RTF {sim / wall:.3f}, mean loadavg {load:.1f} (2 cores), launch CPU {total:.1f} s "
          f"= {total / wall:.2f} core = {total / sim:.2f} CPU s per sim s")
    print(f"{'node':32s} {'CPU s':>8s} {'share':>7s} {'CPU s/sim s':>12s}")
    for r in table:
        print(f"{r['node']:32s} {r['cpu_s']:8.1f} {r['cpu_share']:7.3f} {r['cpu_s_per_sim_s']:12.3f}")
    with open(out / "system_load_nodes.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(table[0]))
        wr.writeheader()
        wr.writerows(table)
    if rates:
        print(f"tracker ({a.tracker}): depth in {rates['depth_in_hz_sim']:.1f} Hz sim ({rates['depth_in_hz_wall']:.1f} "
              f"Hz wall), tracked {rates['tracked_hz_sim']:.1f} Hz sim ({rates['tracked_hz_wall']:.1f} Hz wall) "
              f"over {rates['tracking_sim_s']:.0f} sim s")
    if ages:
        print(f"pose age at planning: median {np.median(ages):.3f} s, p95 {np.percentile(ages, 95):.3f} s "
              f"({len(ages)} plans)")
    if row is not None:
        s = row["summary"]
        print("episode:", {k: s[k] for k in sorted(s) if k not in ("order", "user_order")})
    summary = dict(mode=a.mode, seed=a.seed, hosts=a.hosts, args=" ".join(a.arg) or "-", sim_s=sim, wall_s=wall, rtf=sim / wall, loadavg=load,
                   cpu_s=total, cpu_s_per_sim_s=total / sim, pose_age_median=float(np.median(ages)) if ages else None,
                   pose_age_p95=float(np.percentile(ages, 95)) if ages else None, n_plans=len(ages),
                   episode=row["summary"] if row else None, **rates)
    (out / "system_load.json").write_text(json.dumps(summary, indent=1, default=str))
    print("RESULT " + " ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in summary.items()
                               if k != "episode"))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 3.5))
        top = [r for r in table if r["cpu_s"] > 0.01 * total]
        ax.barh([r["node"] for r in top][::-1], [r["cpu_s_per_sim_s"] for r in top][::-1])
        ax.set_xlabel("CPU s per sim s")
        ax.set_title(f"teleop.launch {a.mode} (hosts:={a.hosts}): RTF {sim / wall:.2f}, load {load:.1f}")
        fig.tight_layout()
        fig.savefig(out / "system_load.png", dpi=100)
    except Exception as e:
        print("plot skipped:", e)
    return summary


if __name__ == "__main__":
    main()
