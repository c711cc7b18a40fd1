"""Overload of one tracker node for ``python -m tradedctl.experiments.overload``
(issue 15): depth frames at ``rate`` Hz for ``seconds`` s into a running
``<tracker>`` (its own master, wall time), tracking the three objects of a
seeded sim scene from their true poses.

The frame is one noisy render of the scene (``sim.world.World``), re-stamped
at each publication (the content does not matter for the load; the tracker
does the same work per frame). Recorded: the achieved input rate, the output
rate of ``objects_state``, the latency of each output (arrival wall time
minus the stamp of the depth frame it answers), and the node's RSS
(``/proc/<pid>/status``) at the start, half-way and the end, sampled every
5 s besides: the growth over the second half (MB/min, least squares) tells a
warm-up that levels off from a leak. Prints one JSON line.
"""
from __future__ import annotations

import json
import sys
import threading
import time

import numpy as np
import rospy
from sensor_msgs.msg import Image

from tradedctl.geometry import invert
from tradedctl.msg import ObjectsState
from tradedctl.ros.convert import camera_info_msg, pose_stamped
from tradedctl.ros.initializer import object_state
from tradedctl.ros.traded_control import ping
from tradedctl.srv import RunMultiObjectTracker


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def second_half_slope(t, v, span: float):
    """Least-squares RSS growth (MB/min) over the samples of the run's second half, or None."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    keep = t >= span / 2
    if keep.sum() < 3:
        return None
    return round(float(np.polyfit(t[keep], v[keep], 1)[0]) * 60.0, 2)


def main(tracker: str, rate: float, seconds: float, seed: int = 0):
    rospy.init_node("overload", disable_signals=True)
    from tradedctl.sim.world import World
    w = World(seed=seed, noise=True)
    w.set_scene(["cup", "cube", "bowl"], seed=seed)
    frame = w.render()
    cam = w.camera
    depth = np.ascontiguousarray(frame.depth, dtype=np.float32)
    img = Image(height=depth.shape[0], width=depth.shape[1], encoding="32FC1", is_bigendian=0,
                step=depth.shape[1] * 4, data=depth.tobytes())
    img.header.frame_id = cam.frame_id
    pub_d = rospy.Publisher("/camera/depth/image", Image, queue_size=1)
    pub_i = rospy.Publisher("/camera/depth/camera_info", type(camera_info_msg(cam)), queue_size=1, latch=True)
    lat, outs = [], []
    lock = threading.Lock()

    def on_out(m):
        t = time.time()
        if m.objects_state:
            with lock:
                outs.append(t)
                lat.append(t - m.objects_state[0].pose.header.stamp.to_sec())
    rospy.Subscriber(f"/{tracker}/objects_state", ObjectsState, on_out, queue_size=100)
    import rosgraph
    pid = None
    for _ in range(120):
        kind, v = ping(rosgraph.get_master_uri(), rospy.get_name(), f"/{tracker}", 2.0)
        if kind == "ok":
            pid = v
            break
        time.sleep(1.0)
    pub_i.publish(camera_info_msg(cam, rospy.Time.from_sec(time.time())))
    T_cb = invert(cam.T_base_camera)
    objs = [object_state(n, T_cb @ T, cam.frame_id, rospy.Time.from_sec(time.time()))
            for n, T in w.object_poses().items()]
    rospy.wait_for_service(f"/{tracker}/track_objects", timeout=120)
    time.sleep(1.0)
    r = rospy.ServiceProxy(f"/{tracker}/track_objects", RunMultiObjectTracker)(objs)
    # warm-up: a few frames at 2 Hz
    for _ in range(6):
        img.header.stamp = rospy.Time.from_sec(time.time())
        pub_d.publish(img)
        time.sleep(0.5)
    with lock:
        lat.clear()
        outs.clear()
    rss0 = rss_mb(pid)
    cpu0 = open(f"/proc/{pid}/stat").read().split()
    n_in, t0 = 0, time.time()
    period = 1.0 / rate
    nxt = t0
    rss_t, rss_v, next_rss = [], [], t0
    while time.time() - t0 < seconds:
        if time.time() >= next_rss:
            rss_t.append(time.time() - t0)
            rss_v.append(rss_mb(pid))
            next_rss += 5.0
        img.header.stamp = rospy.Time.from_sec(time.time())
        pub_d.publish(img)
        n_in += 1
        nxt += period
        dt = nxt - time.time()
        if dt > 0:
            time.sleep(dt)
    span = time.time() - t0
    time.sleep(2.0)
    rss1 = rss_mb(pid)
    rss_t.append(time.time() - t0)
    rss_v.append(rss1)
    cpu1 = open(f"/proc/{pid}/stat").read().split()
    tick = 100.0
    cpu_s = (int(cpu1[13]) + int(cpu1[14]) - int(cpu0[13]) - int(cpu0[14])) / tick
    with lock:
        L = np.array(lat)
        n_out = len(outs)
    print(json.dumps({"tracker": tracker, "rate_asked": rate, "seconds": round(span, 1), "track": r.message,
                      "rate_in": round(n_in / span, 1), "rate_out": round(n_out / span, 2),
                      "latency_p50": round(float(np.percentile(L, 50)), 3) if len(L) else None,
                      "latency_p95": round(float(np.percentile(L, 95)), 3) if len(L) else None,
                      "latency_max": round(float(L.max()), 3) if len(L) else None,
                      "rss_start_mb": round(rss0, 1), "rss_end_mb": round(rss1, 1),
                      "rss_half_mb": round(float(np.interp(span / 2, rss_t, rss_v)), 1),
                      "rss_growth_second_half_mb_per_min": second_half_slope(rss_t, rss_v, span),
                      "tracker_cpu_s": round(cpu_s, 1), "frame": f"{img.width}x{img.height}"}), flush=True)
    rospy.signal_shutdown("done")


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]) if len(sys.argv) > 4 else 0)
