"""Table I's tracker columns, the tracking rate, and a moving-object scenario.

    python -m tradedctl.experiments.tracking --seed 0            # full run
    python -m tradedctl.experiments.tracking --seed 0 --quick    # a small run
    python -m tradedctl.experiments.tracking --robustness [--quick] [--tune]   # see tracking_robustness
    python -m tradedctl.experiments.tracking --recovery --trials 40            # kidnap / occlusion
    python -m tradedctl.experiments.tracking --teleop-rotation --episodes 6    # asymmetric objects in teleop

**Static (the paper's protocol).** Seeded scenes of all seven objects on the
table (``World.set_scene(OBJECT_NAMES, seed)``, scene seeds ``seed ..
seed+scenes-1``), depth noise on (the camera's Kinect model, a fresh draw
every frame at 30 Hz). Each tracker is initialised with ``mesh_pose`` (the
initialisation module's CPD on the masked cloud; masks from the sim's
segmentation so that the tracker is measured, not the detector), or with
``--init perturbed`` from ground truth moved 2 cm in a random direction in
the table plane (+-5 mm in height) and turned 20 deg about a random axis.
After 1 s (30 frames) and 3 s (90 frames) the estimate is scored against
ground truth with :mod:`perception.metrics`: ADD-S AUC and <2 cm, and the
paper's t and R accuracies (AUC of the translation error and of the
rotation-only ADD-S). The translation is measured at the mesh's centroid
(the centred frame both filters use), not at the bottom-face origin, where a
rotation of the sphere about its centre — invisible — would count as a
translation.

**Rate.** Frames per second of ``MultiObjectTracker.update`` (downsampling
included, rendering of the sim excluded) with 1, 3 and 7 objects, one
thread. Reported twice: wall clock on this shared machine as it is (other
jobs compete for its 2 cores; the load average is printed), and from the
process's CPU time (what one free core would give).

**Moving (beyond the paper).** Baxter's right gripper grasps the cube (a top
grasp of the planner's grasp set, IK, the sim's real grasp) and carries it 3 s across the table
(a joint-space motion in sim time, ``start_trajectory`` + ``step``), passing
between the camera and a second object (the teapot) so that the arm
occludes it. Both trackers are initialised from ground truth; ADD-S over
time is plotted and the share of frames within 2 cm reported.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tradedctl.geometry import invert
from tradedctl.perception import metrics
from tradedctl.perception.object_transition import exp_so3
from tradedctl.perception.tracking import TRACKER_KINDS, MultiObjectTracker, SimFrames, TrackRequest
from tradedctl.scene.catalogue import OBJECT_NAMES, spec

#: Table I of the paper (MEAN rows): t / R accuracy and ADD-S AUC / <2 cm.
PAPER = {
    "particle_1s": dict(t=91.5, R=93.7, auc=92.9, lt2cm=96.7),
    "gaussian_1s": dict(t=87.0, R=93.2, auc=91.5, lt2cm=92.0),
    "particle_3s": dict(t=92.1, R=94.6, auc=93.6, lt2cm=96.6),
    "gaussian_3s": dict(t=87.2, R=94.1, auc=91.6, lt2cm=91.2),
    "hz_7": 10.0,
}
CHECKPOINTS = {"1s": 30, "3s": 90}


def _points(name):
    from tradedctl.perception.registration import model_points
    return model_points(name)


def _centroid(name):
    from tradedctl.perception.tracking import load_model
    return load_model(spec(name).mesh_path).T_obj_center()


def scores(name, T_est, T_gt) -> dict:
    P = _points(name)
    C = _centroid(name)
    return {"add_s": metrics.add_s(P, T_est, T_gt),
            "t": metrics.t_error(T_est @ C, T_gt @ C),
            "R": metrics.r_error(P, T_est, T_gt)}


def perturb(T, rng, T_base_camera, dist=0.02, angle_deg=20.0):
    """Ground truth moved ``dist`` in the table plane (+-5 mm up/down) and
    turned ``angle_deg`` about a random axis through the object's centroid."""
    d = rng.standard_normal(3)
    d[2] = 0.0
    d *= dist / np.linalg.norm(d)
    d[2] = rng.uniform(-0.005, 0.005)
    a = rng.standard_normal(3)
    a *= np.deg2rad(angle_deg) / np.linalg.norm(a)
    out = np.array(T, dtype=float)
    out[:3, 3] += T_base_camera[:3, :3].T @ d
    out[:3, :3] = T[:3, :3] @ exp_so3(a[None])[0]
    return out


def initial_poses(world, names, init: str, rng) -> dict:
    """{name: T_cam_obj} from ``mesh_pose`` on the sim's masks, or perturbed ground truth."""
    cam = world.camera
    T_cb = invert(cam.T_base_camera)
    gt = {n: T_cb @ T for n, T in world.object_poses().items()}
    if init == "perturbed":
        return {n: perturb(gt[n], rng, cam.T_base_camera) for n in names}
    from tradedctl.perception.registration import mesh_pose
    f = world.render()
    up = T_cb[:3, :3] @ np.array([0.0, 0.0, 1.0])
    out = {}
    for n in names:
        pts = cam.backproject(f.depth, f.seg == spec(n).class_id)
        try:
            out[n] = mesh_pose(pts, n, up_cam=up, depth=f.depth, camera=cam).T
        except ValueError:            # too few points: fall back to a perturbed pose
            out[n] = perturb(gt[n], rng, cam.T_base_camera)
    return out


#: {kind: params dict} overriding config/<kind>_tracker.yaml (``--config kind=file.yaml``)
CONFIGS = {}


def run_static(world, kind, init_poses, names, n_frames, seed):
    """Track a static scene; {checkpoint: {name: scores}}, seconds per update (wall, cpu)."""
    src = SimFrames(world, static=True, seed=seed)
    gt = src.ground_truth()
    tr = MultiObjectTracker(kind, params=CONFIGS.get(kind), camera=world.camera, seed=seed)
    tr.track([TrackRequest(n, spec(n).mesh_path, init_poses[n]) for n in names])
    out, wall, cpu = {}, [], []
    for k, t, depth in src.frames(n_frames):
        w0, c0 = time.perf_counter(), time.process_time()
        states = tr.update(depth, t)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
        for cp, kk in CHECKPOINTS.items():
            if k + 1 == kk:
                out[cp] = {s.name: scores(s.name, s.T_cam_obj, gt[s.name]) for s in states}
    return out, np.array(wall), np.array(cpu)


def summarize(rows, kind, cp):
    """{object or MEAN: dict(t, R, auc, lt2cm)} from the per-scene scores."""
    table = {}
    for n in OBJECT_NAMES:
        e = [r[kind][cp][n] for r in rows if n in r[kind].get(cp, {})]
        if not e:
            continue
        table[n] = dict(t=metrics.auc([x["t"] for x in e]), R=metrics.auc([x["R"] for x in e]),
                        auc=metrics.auc([x["add_s"] for x in e]), lt2cm=metrics.lt2cm([x["add_s"] for x in e]))
    objs = [n for n in OBJECT_NAMES if n in table]
    table["MEAN"] = {k: float(np.mean([table[n][k] for n in objs])) for k in ("t", "R", "auc", "lt2cm")}
    return table


# ---------------------------------------------------------------- moving scenario
def moving_scenario(kind, seed, seconds=3.0, rate=30.0, carried="cube", occluded="teapot"):
    """The carried cube and the teapot occluded by the arm; per frame ADD-S of both."""
    from tradedctl.geometry import make_pose
    from tradedctl.planning.grasps import grasp_candidates
    from tradedctl.planning.kinematics import ArmKinematics, solve_ik
    from tradedctl.scene import baxter, workspace
    from tradedctl.sim.world import World

    w = World(seed=seed, noise=True)
    z = workspace.TABLE_TOP_Z
    w.set_object_poses({carried: make_pose(t=(0.60, -0.42, z)), occluded: make_pose(t=(0.74, -0.16, z))})
    kin = ArmKinematics("right")
    names = baxter.arm_joint_names("right")
    seed_q = np.array(baxter.named_pose("neutral"))
    T_obj = w.object_poses()[carried]
    sol = None
    for g in grasp_candidates(carried, T_obj, "top"):
        q_pre, ok1 = solve_ik(kin, g.T_pre, seed_q)
        q_grasp, ok2 = solve_ik(kin, g.T_grasp, q_pre)
        goal = g.T_grasp.copy()
        goal[:3, 3] = (0.58, -0.04, z + 0.15)
        q_goal, ok3 = solve_ik(kin, goal, q_pre)
        if ok1 and ok2 and ok3:
            sol = (q_pre, q_grasp, q_goal)
            break
    if sol is None:
        w.close()
        raise RuntimeError("moving scenario: IK failed")
    q_above, q_grasp, q_goal = sol
    w.set_joint_positions(dict(zip(names, q_grasp)))
    ok, msg = w.set_gripper("right", closed=True)
    held = w.held_object("right")
    # lift then carry in sim time
    T = seconds
    times = [0.0, 0.6, T]
    path = [q_grasp, q_above, q_goal]
    w.step(0.05)
    src = SimFrames(w, rate=rate, noise=True)
    gt0 = src.ground_truth()
    tr = MultiObjectTracker(kind, params=CONFIGS.get(kind), camera=w.camera, seed=seed)
    tr.track([TrackRequest(n, spec(n).mesh_path, gt0[n]) for n in (carried, occluded)])
    started = [False]

    def before(world, k):
        if not started[0]:
            world.start_trajectory(names, times, path)
            started[0] = True
        else:
            world.step(1.0 / rate)

    src.before_frame = before
    series = {"carried": [], "occluded": [], "visible": []}
    full = None
    for k, t, depth in src.frames(int(seconds * rate) + 15):
        gt = src.ground_truth()
        states = {s.name: s for s in tr.update(depth, t)}
        for key, n in (("carried", carried), ("occluded", occluded)):
            series[key].append(metrics.add_s(_points(n), states[n].T_cam_obj, gt[n]))
        seg = src.last.seg
        vis = np.count_nonzero(seg == spec(occluded).class_id)
        if full is None:
            full = max(1, int(vis))
        series["visible"].append(vis / full)
    w.close()
    series["held"] = held
    return series


# ---------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description="Table I tracker columns, tracking rate, moving scenario")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/tracking")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--init", choices=("mesh", "perturbed"), default="mesh")
    ap.add_argument("--trackers", default="particle,gaussian")
    ap.add_argument("--no-moving", action="store_true")
    ap.add_argument("--config", action="append", default=[], metavar="KIND=YAML",
                    help="use this yaml instead of config/<kind>_tracker.yaml")
    ap.add_argument("--robustness", action="store_true",
                    help="only the robustness benchmark (experiments/tracking_robustness.py)")
    ap.add_argument("--robust-scenes", type=int, default=30)
    ap.add_argument("--tune", action="store_true", help="robustness on the tuning scenes instead")
    ap.add_argument("--recovery", action="store_true", help="only the kidnap / occlusion trials")
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--starts", default="0,1,2", help="robustness: start errors by index (0: 2 cm/10 deg, "
                    "1: 4 cm/20 deg, 2: 6 cm/30 deg)")
    ap.add_argument("--noises", default="kinect,other", help="robustness: noise models")
    ap.add_argument("--modes", default="kidnap,occlusion", help="recovery: trial kinds")
    ap.add_argument("--teleop-rotation", action="store_true",
                    help="only the asymmetric objects' rotation error over in-process teleop episodes")
    ap.add_argument("--episodes", type=int, default=6, help="teleop-rotation: episodes per tracker")
    ap.add_argument("--no-continuous", dest="continuous", action="store_false",
                    help="teleop-rotation: track only the static frames after each (re)start, not the whole episode")
    ap.add_argument("--no-reinit", dest="reinit", action="store_false",
                    help="teleop-rotation: do not emulate object_initializer's ~reinit_lost (re-finding lost objects)")
    a = ap.parse_args(argv)
    import yaml
    for c in a.config:
        k, path = c.split("=", 1)
        CONFIGS[k] = yaml.safe_load(open(path))
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    # pybullet's EGL plugin crashed here when a World was created after open3d
    # was loaded with another World alive; TinyRenderer is slower but safe
    os.environ.setdefault("TRADEDCTL_RENDERER", "tiny")
    from tradedctl.sim.world import World
    if a.recovery:
        from tradedctl.experiments.tracking_robustness import recovery_trials
        res = recovery_trials(a, CONFIGS)
        print("RESULT " + " ".join(f"{k}={v:.2f}" for k, v in res.items()))
        return
    if a.teleop_rotation:
        from tradedctl.experiments.tracking_robustness import teleop_rotation
        res = teleop_rotation(a, CONFIGS)
        print("RESULT " + " ".join(f"{k}={v:.2f}" for k, v in res.items()))
        return
    if a.robustness:
        from tradedctl.experiments.tracking_robustness import robustness
        res = robustness(a, CONFIGS)
        print("RESULT " + " ".join(f"{k}={v:.2f}" for k, v in res.items()))
        return
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    kinds = [k for k in a.trackers.split(",") if k in TRACKER_KINDS]
    n_scenes = 1 if a.quick else a.scenes
    n_frames = CHECKPOINTS["3s"]
    rng = np.random.default_rng(a.seed)
    rows, speed = [], {k: {"wall": [], "cpu": []} for k in kinds}
    init_scores = []
    bar = tqdm(total=n_scenes * len(kinds), desc="static scenes")
    for s in range(a.seed, a.seed + n_scenes):
        w = World(seed=s, noise=True)
        w.set_scene(list(OBJECT_NAMES), seed=s)
        init = initial_poses(w, OBJECT_NAMES, a.init, rng)
        T_cb = invert(w.camera.T_base_camera)
        gt = {n: T_cb @ T for n, T in w.object_poses().items()}
        init_scores.append({n: scores(n, init[n], gt[n]) for n in OBJECT_NAMES})
        row = {"scene": s}
        for kind in kinds:
            row[kind], wall, cpu = run_static(w, kind, init, OBJECT_NAMES, n_frames, s)
            speed[kind]["wall"].extend(wall[5:])
            speed[kind]["cpu"].extend(cpu[5:])
            bar.update(1)
        rows.append(row)
        w.close()
    bar.close()

    # rate with 1, 3, 7 objects (first scene, its init)
    rate = {}
    w = World(seed=a.seed, noise=True)
    w.set_scene(list(OBJECT_NAMES), seed=a.seed)
    init = initial_poses(w, OBJECT_NAMES, "perturbed", np.random.default_rng(a.seed))
    n_rate = 20 if a.quick else 60
    for kind in kinds:
        for m in (1, 3, 7):
            names = list(OBJECT_NAMES[:m]) if m < 7 else list(OBJECT_NAMES)
            _, wall, cpu = run_static(w, kind, init, names, n_rate, a.seed)
            rate[(kind, m)] = (1.0 / np.mean(wall[5:]), 1.0 / np.mean(cpu[5:]))
    w.close()
    load = os.getloadavg()[0]

    # tables
    tables = {(k, cp): summarize(rows, k, cp) for k in kinds for cp in CHECKPOINTS}
    init_table = {n: dict(auc=metrics.auc([r[n]["add_s"] for r in init_scores]),
                          lt2cm=metrics.lt2cm([r[n]["add_s"] for r in init_scores])) for n in OBJECT_NAMES}
    cols = [(k, cp) for cp in CHECKPOINTS for k in kinds]
    head = f"{'':10s} " + " ".join(f"{k[:8] + ' ' + cp:>23s}" for k, cp in cols)
    sub = f"{'':10s} " + " ".join(f"{'t':>5s} {'R':>5s} {'AUC':>5s} {'<2cm':>5s}" for _ in cols)
    print(f"\nTable I, tracker columns ({n_scenes} scenes x 7 objects, init={a.init}, seed {a.seed})")
    print(head)
    print(sub)

    def line(label, vals):
        return f"{label:10s} " + " ".join(f"{v['t']:5.1f} {v['R']:5.1f} {v['auc']:5.1f} {v['lt2cm']:5.1f}" for v in vals)
    print(line("paper MEAN", [PAPER[f"{k}_{cp}"] for k, cp in cols]))
    for n in list(OBJECT_NAMES) + ["MEAN"]:
        print(line(n, [tables[c][n] for c in cols]))
    print(f"initial pose ({a.init}): ADD-S AUC {np.mean([v['auc'] for v in init_table.values()]):.1f}, "
          f"<2cm {np.mean([v['lt2cm'] for v in init_table.values()]):.1f}")
    print(f"\nTracking rate (Hz, 1 thread; wall clock under load average {load:.1f} on 2 cores / CPU time)")
    print(f"{'':10s} {'1 obj':>13s} {'3 obj':>13s} {'7 obj':>13s}")
    print(f"{'paper':10s} {'':>13s} {'':>13s} {'10 (CPU)':>13s}")
    for k in kinds:
        print(f"{k:10s} " + " ".join(f"{rate[(k, m)][0]:6.1f}/{rate[(k, m)][1]:6.1f}" for m in (1, 3, 7)))

    # accuracy-threshold curve
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    thr = np.linspace(0, 0.1, 201)
    fig, ax = plt.subplots(figsize=(6, 4))
    e0 = np.array([r[n]["add_s"] for r in init_scores for n in OBJECT_NAMES])
    ax.plot(thr * 100, [(e0 < x).mean() * 100 for x in thr], "k--", label=f"{a.init} init")
    for (k, cp) in cols:
        e = np.array([r[k][cp][n]["add_s"] for r in rows for n in OBJECT_NAMES])
        ax.plot(thr * 100, [(e < x).mean() * 100 for x in thr], label=f"{k} {cp} (AUC {tables[(k, cp)]['MEAN']['auc']:.1f})")
    ax.set_xlabel("ADD-S threshold (cm)")
    ax.set_ylabel("accuracy (%)")
    ax.set_title("Accuracy-threshold curve, seven objects")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "accuracy_threshold.png", dpi=120)
    plt.close(fig)

    # moving scenario
    moving = {}
    if not a.no_moving:
        fig, ax = plt.subplots(figsize=(7, 4))
        for k in kinds:
            try:
                ser = moving_scenario(k, a.seed, seconds=1.5 if a.quick else 3.0)
            except RuntimeError as e:
                print(f"moving scenario ({k}): {e}")
                continue
            tt = np.arange(len(ser["carried"])) / 30.0
            moving[k] = {"carried_lt2cm": float(np.mean(np.array(ser["carried"]) < 0.02) * 100),
                         "occluded_lt2cm": float(np.mean(np.array(ser["occluded"]) < 0.02) * 100),
                         "held": ser["held"], "min_visible": float(np.min(ser["visible"]))}
            ax.plot(tt, np.array(ser["carried"]) * 100, label=f"{k}: carried cube")
            ax.plot(tt, np.array(ser["occluded"]) * 100, "--", label=f"{k}: teapot behind the arm")
            if k == kinds[0]:
                ax.fill_between(tt, 0, (1 - np.array(ser["visible"])) * 2, color="grey", alpha=0.3,
                                label="teapot occluded share (x2 cm)")
        ax.axhline(2.0, color="r", lw=0.8)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("ADD-S (cm)")
        ax.set_title("Carried and occluded objects")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / "moving_adds.png", dpi=120)
        plt.close(fig)
        print("\nMoving scenario (share of frames with ADD-S < 2 cm)")
        print(f"{'':10s} {'carried':>8s} {'occluded':>9s} {'grasped':>8s} {'min vis':>8s}")
        for k, v in moving.items():
            print(f"{k:10s} {v['carried_lt2cm']:8.1f} {v['occluded_lt2cm']:9.1f} {str(v['held']):>8s} {v['min_visible']:8.2f}")

    with open(out / "table.csv", "w", newline="") as f:
        wcsv = csv.writer(f)
        wcsv.writerow(["tracker", "checkpoint", "object", "t", "R", "auc", "lt2cm"])
        for (k, cp), tab in tables.items():
            for n, v in tab.items():
                wcsv.writerow([k, cp, n, f"{v['t']:.2f}", f"{v['R']:.2f}", f"{v['auc']:.2f}", f"{v['lt2cm']:.2f}"])
    (out / "summary.json").write_text(json.dumps({
        "rate": {f"{k}_{m}": v for (k, m), v in rate.items()}, "moving": moving, "load": load,
        "init": init_table}, indent=1))

    res = {}
    for k in kinds:
        for cp in CHECKPOINTS:
            res[f"{k}_auc_{cp}"] = tables[(k, cp)]["MEAN"]["auc"]
            res[f"{k}_lt2cm_{cp}"] = tables[(k, cp)]["MEAN"]["lt2cm"]
            res[f"{k}_t_{cp}"] = tables[(k, cp)]["MEAN"]["t"]
            res[f"{k}_R_{cp}"] = tables[(k, cp)]["MEAN"]["R"]
        for m in (1, 3, 7):
            res[f"{k}_hz_{m}"] = rate[(k, m)][0]
            res[f"{k}_cpuhz_{m}"] = rate[(k, m)][1]
        if k in moving:
            res[f"{k}_carried_lt2cm"] = moving[k]["carried_lt2cm"]
            res[f"{k}_occluded_lt2cm"] = moving[k]["occluded_lt2cm"]
    res["scenes"] = n_scenes
    res["load"] = load
    print("RESULT " + " ".join(f"{k}={v:.2f}" if isinstance(v, float) else f"{k}={v}" for k, v in res.items()))


if __name__ == "__main__":
    main()
