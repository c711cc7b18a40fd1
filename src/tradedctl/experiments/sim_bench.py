"""Render rate and real-time factor of the simulated world.

    python -m tradedctl.experiments.sim_bench [--seed 0] [--out results/sim_bench] [--quick]

With the seven objects on the table and both arms at the start pose:

* render rate: head-camera frames (640x480 RGB + depth + segmentation,
  in-process) per wall second with the default renderer (EGL on mesa
  llvmpipe when it loads) and with TinyRenderer, with and without noise;
* physics real-time factor: sim seconds per wall second of ``World.step``
  alone (240 Hz, Baxter + seven objects), idle and while the right arm
  follows a trajectory;
* the sim node's loop without ROS: physics plus a camera frame every
  1/camera_rate sim seconds, rendered inline (the whole cost on one core)
  and through the render process (``AsyncRenderer``; physics never waits,
  frames are dropped when the renderer is busy) paced at real time as the
  node runs by default: its RTF shows whether real time holds, its camera
  rate what the node delivers then.

* ray-cast depth (``sim.raycast``, the sim node's default depth source):
  the node's loop without ROS, physics plus a 640x480 depth frame (Kinect
  noise on) every 1/depth_rate sim seconds cast inline, paced at real time,
  with the arms at rest and with the right arm moving through the camera's
  view; the depth rate reached (frames per sim second), the real-time factor,
  and the CPU time per depth frame (``time.process_time``), and the process's CPU
  seconds per sim second (physics + depth; below 1 means one free core holds real
  time, whatever the load of the shared machine). ``--raycast-only`` runs just this
  part.

The paper ran a real Baxter, so it has no figures for this (its first table
row says so). Figures depend on how busy the shared CPU is.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tradedctl.scene import baxter
from tradedctl.scene.catalogue import OBJECT_NAMES
from tradedctl.sim.world import World


def _rtf(w: World, seconds: float) -> float:
    t0, s0 = time.perf_counter(), w.time
    w.step(seconds)
    return (w.time - s0) / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(description="render rate and real-time factor of the sim")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("results/sim_bench"))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--camera-rate", type=float, default=5.0, help="sim Hz of the node-loop runs")
    ap.add_argument("--depth-rate", type=float, default=30.0, help="sim Hz of the ray-cast depth")
    ap.add_argument("--raycast-only", action="store_true", help="only the ray-cast depth benchmark")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.raycast_only:
        return raycast_bench(a)
    n_frames = 3 if a.quick else 20
    sim_s = 1.0 if a.quick else 5.0

    w = World(seed=a.seed)
    w.set_scene(list(OBJECT_NAMES), seed=a.seed)
    w.render()  # warm-up (shapes, caches)
    times = []
    for _ in tqdm(range(n_frames), desc="render"):
        t0 = time.perf_counter()
        w.render()
        times.append(time.perf_counter() - t0)
    times_noise = []
    for _ in tqdm(range(max(2, n_frames // 4)), desc="render+noise"):
        t0 = time.perf_counter()
        w.render(noise=True)
        times_noise.append(time.perf_counter() - t0)
    render_s = float(np.median(times))
    render_hz = 1.0 / render_s
    # the other renderer for comparison (a second World in a process never gets EGL)
    w_tiny = World(seed=a.seed, renderer="tiny")
    w_tiny.set_scene(list(OBJECT_NAMES), seed=a.seed)
    w_tiny.render()
    times_tiny = []
    for _ in tqdm(range(max(2, n_frames // 4)), desc="render tiny"):
        t0 = time.perf_counter()
        w_tiny.render()
        times_tiny.append(time.perf_counter() - t0)
    w_tiny.close()
    render_hz_tiny = 1.0 / float(np.median(times_tiny))

    rtf_idle = _rtf(w, sim_s)
    names = baxter.arm_joint_names("right")
    q = w.joint_positions()
    q0 = np.array([q[n] for n in names])
    q1 = q0 + np.array([0.4, 0.3, 0.0, -0.3, 0.0, 0.3, 0.5])
    ts = np.linspace(0.1, sim_s, 30)
    w.start_trajectory(names, ts, q0 + (q1 - q0) * (ts / sim_s)[:, None])
    rtf_moving = _rtf(w, sim_s)

    def node_loop(render_fn, poll_fn=None, pace=0.0):
        """The sim node's loop: physics, a camera frame every 1/camera_rate sim s; ``pace`` > 0
        sleeps to hold that real-time factor (as the node's ~real_time_factor)."""
        period = 1.0 / a.camera_rate
        t0, s0, nxt, frames = time.perf_counter(), w.time, w.time, 0
        while w.time - s0 < sim_s:
            w.step(w.time_step)
            if w.time >= nxt:
                nxt += period
                frames += bool(render_fn())
            elif poll_fn is not None:
                frames += bool(poll_fn())
            if pace > 0:
                ahead = (w.time - s0) / pace - (time.perf_counter() - t0)
                if ahead > 0:
                    time.sleep(ahead)
        return (w.time - s0) / (time.perf_counter() - t0), frames / (w.time - s0)

    rtf_inline, cam_inline = node_loop(lambda: w.render() is not None)
    from tradedctl.sim.renderer import AsyncRenderer
    r = AsyncRenderer(seed=a.seed, camera=w.camera)

    due = {"cam": False}

    def async_step():
        got = r.poll() is not None
        due["cam"] = not r.request(w.state())
        return got

    def async_poll():
        got = r.poll() is not None
        if due["cam"] and r.request(w.state()):
            due["cam"] = False
        return got

    r.render(w.state())  # warm-up: the mirror builds its objects
    rtf_async, cam_async = node_loop(async_step, async_poll, pace=1.0)
    r.close()
    w.close()

    rows = [("paper (real Baxter)", "-", "-", "-", "-", "-"),
            (f"tradedctl sim ({w.renderer})", f"{render_hz:.2f} (tiny {render_hz_tiny:.2f})", f"{rtf_idle:.1f}", f"{rtf_moving:.1f}",
             f"{rtf_inline:.2f} @ {cam_inline:.1f} Hz", f"{rtf_async:.2f} @ {cam_async:.1f} Hz")]
    head = ("", "render Hz (640x480, 7 obj)", "RTF physics idle", "RTF physics arm moving",
            f"RTF node loop inline cam {a.camera_rate:g} Hz", "RTF node (paced 1.0) async cam")
    widths = [max(len(str(r_[i])) for r_ in [head] + rows) for i in range(len(head))]
    for r_ in [head] + rows:
        print("  ".join(str(c).ljust(wd) for c, wd in zip(r_, widths)))
    print(f"render median {render_s * 1000:.0f} ms (noise on: {np.median(times_noise) * 1000:.0f} ms), "
          f"{n_frames} frames")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.bar(["physics idle", "arm moving", "inline cam", "async cam"], [rtf_idle, rtf_moving, rtf_inline, rtf_async])
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_ylabel("real-time factor")
    ax.set_title(f"sim real-time factor (render {render_hz:.1f} Hz)")
    fig.tight_layout()
    fig.savefig(a.out / "sim_bench.png", dpi=100)
    with open(a.out / "sim_bench.csv", "w") as f:
        f.write("render_hz,render_s,rtf_physics,rtf_moving,rtf_inline,camera_hz_inline,rtf_async,camera_hz_async\n")
        f.write(f"{render_hz},{render_s},{rtf_idle},{rtf_moving},{rtf_inline},{cam_inline},{rtf_async},{cam_async}\n")
    print(f"RESULT render_hz={render_hz:.3f} render_s={render_s:.4f} render_hz_tiny={render_hz_tiny:.3f} "
          f"rtf_physics={rtf_idle:.2f} "
          f"rtf_moving={rtf_moving:.2f} rtf_inline={rtf_inline:.3f} camera_hz_inline={cam_inline:.2f} "
          f"rtf_async={rtf_async:.3f} camera_hz_async={cam_async:.2f}")


def raycast_bench(a):
    """Physics + ray-cast depth at ``a.depth_rate`` inline, paced at real time (see the docstring)."""
    import os
    from tradedctl import geometry as G
    from tradedctl.sim.raycast import RaycastCamera
    sim_s = 5.0 if a.quick else 10.0     # out and back in 5 s: right_s0 at 1.0 of its 1.5 rad/s (3 s: 1.68)
    w = World(seed=a.seed, noise=True, renderer="tiny")
    w.set_scene(list(OBJECT_NAMES), seed=a.seed)
    rc = RaycastCamera(w)
    rc.render_world(w)
    # the right arm from its start pose to a grasp-like pose over the table and back
    names = baxter.arm_joint_names("right")
    q = w.joint_positions()
    q_start = np.array([q[n] for n in names])
    T = np.eye(4)
    T[:3, :3] = G.rpy_matrix(np.pi, 0, 0)
    T[:3, 3] = [0.65, -0.35, 0.15]
    ik = w.inverse_kinematics("right", T)
    q_goal = np.array([ik[n] for n in names])
    rows = []
    for label in ("arms at rest", "right arm moving in view"):
        if label != "arms at rest":
            ts = np.linspace(0.1, sim_s, 60)
            ph = np.sin(np.pi * ts / sim_s)[:, None]          # out and back
            w.start_trajectory(names, ts, q_start + (q_goal - q_start) * ph)
        period = 1.0 / a.depth_rate
        t0, s0, nxt, frames = time.perf_counter(), w.time, w.time, 0
        cpu_depth, rays = [], []
        c0 = time.process_time()
        th0 = os.times()
        while w.time - s0 < sim_s:
            w.step(w.time_step)
            if w.time + 1e-9 >= nxt:
                nxt += period
                c = time.process_time()
                rc.render_world(w)
                cpu_depth.append(time.process_time() - c)
                rays.append(rc.last_rays)
                frames += 1
            ahead = (w.time - s0) - (time.perf_counter() - t0)
            if ahead > 0:
                time.sleep(ahead)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        th1 = os.times()
        rows.append(dict(case=label, depth_hz=frames / (w.time - s0), rtf=(w.time - s0) / wall,
                         cpu_ms_per_frame=1000 * float(np.median(cpu_depth)),
                         cpu_ms_per_frame_p95=1000 * float(np.percentile(cpu_depth, 95)),
                         rays_per_frame=float(np.mean(rays)), cpu_share=cpu / wall,
                         cpu_per_sim_s=cpu / (w.time - s0), load=os.getloadavg()[0]))
    w.close()
    head = list(rows[0])
    print("  ".join(head))
    for r in rows:
        print("  ".join(f"{r[k]:.3f}" if isinstance(r[k], float) else str(r[k]) for k in head))
    with open(a.out / "sim_bench_raycast.csv", "w") as f:
        f.write(",".join(head) + "\n")
        for r in rows:
            f.write(",".join(str(r[k]) for k in head) + "\n")
    for r in rows:
        print(f"RESULT raycast case='{r['case']}' depth_hz={r['depth_hz']:.2f} rtf={r['rtf']:.3f} "
              f"cpu_ms_per_frame={r['cpu_ms_per_frame']:.1f} (p95 {r['cpu_ms_per_frame_p95']:.1f}) "
              f"process_cpu_share={r['cpu_share']:.2f} cpu_s_per_sim_s={r['cpu_per_sim_s']:.3f} "
              f"loadavg={r['load']:.1f}")
    # the summary last, numbers only (the per-case lines above carry the case names)
    print("RESULT " + " ".join(f"{k}_{m}={r[m]:.3f}" for k, r in zip(("rest", "moving"), rows)
                               for m in ("depth_hz", "rtf", "cpu_ms_per_frame", "cpu_per_sim_s")))
    return rows


if __name__ == "__main__":
    main()
