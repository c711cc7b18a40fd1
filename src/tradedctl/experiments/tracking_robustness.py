"""The trackers' robustness benchmark (``python -m tradedctl.experiments.tracking --robustness``).

Scenes it does not share with the tuning of the trackers: scene seeds
``REPORT_SEEDS`` (20000 + i) by default, the tuning scenes are
``TUNE_SEEDS`` (10000 + i, ``--tune``); nothing else of these scenes is
shared with ``experiments.tracking`` (scene seeds 0..7) or the detector's
data. Per scene, drawn from its seed:

* a camera that is not Baxter's head camera: pitch 10-60 deg down, 0.8-1.6 m
  from the objects, from the far side of the table (azimuth +-45 deg), so
  that the robot is in the background;
* 1-7 objects; in 30 % of the scenes touching (placement gap 0);
* in 40 % of the scenes Baxter's right arm held between the camera and one
  object (partial occlusion by the arm; pybullet IK, kept only when it
  reaches within 3 cm);
* two noise models on the same scenes: ``kinect`` (the camera's axial model,
  Nguyen et al. 2012) and ``other``: depth-proportional Gaussian noise
  (sigma = 0.5 % of z), edge drop-outs (pixels at depth discontinuities
  > 2 cm lost with p = 0.5), 4-10 random holes (discs of 3-15 px) and 0.5 %
  spurious returns;
* start errors 2 cm / 10 deg, 4 cm / 20 deg, 6 cm / 30 deg (ground truth
  moved in the table plane, +-5 mm up, turned about a random axis:
  ``experiments.tracking.perturb``).

Each tracker runs 3 s (90 frames at 30 Hz) on a static scene. Scores at
3 s: ADD-S AUC and < 2 cm (YCB-Video rule, ``perception.metrics``), the
median rotation error modulo symmetry (``metrics.rotation_error``), the
share of objects that ended farther from the truth than they started while
not flagged lost, and how often ``lost`` is right (lost and > 2 cm off, or
not lost and within 2 cm). The do-nothing row scores the initial poses.
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tradedctl.geometry import invert, look_at, make_pose, rot_x
from tradedctl.perception import metrics
from tradedctl.perception.tracking import MultiObjectTracker, TrackRequest
from tradedctl.scene.camera import CameraModel
from tradedctl.scene.catalogue import ASYMMETRIC, OBJECT_NAMES, spec

TUNE_SEEDS = 10000
REPORT_SEEDS = 20000
START_ERRORS = [(0.02, 10.0), (0.04, 20.0), (0.06, 30.0)]
NOISES = ("kinect", "other")
FRAMES = 90


def scene_setup(seed):
    """(names, camera, touching, arm) drawn from the scene seed."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 8))
    names = list(rng.choice(OBJECT_NAMES, n, replace=False))
    touching = bool(rng.random() < 0.3)
    arm = bool(rng.random() < 0.4)
    pitch = np.deg2rad(rng.uniform(10, 60))
    dist = rng.uniform(0.8, 1.6)
    az = np.deg2rad(rng.uniform(-45, 45))
    return names, pitch, dist, az, touching, arm, rng


def camera_for(target, pitch, dist, az):
    eye = np.asarray(target, float) + dist * np.array([np.cos(pitch) * np.cos(az), np.cos(pitch) * np.sin(az),
                                                         np.sin(pitch)])
    return CameraModel(T_base_camera=look_at(eye, target))


def other_noise(depth, rng):
    """Depth-proportional noise, edge drop-outs, holes and spurious returns."""
    d = np.array(depth, dtype=np.float32)
    H, W = d.shape
    d = d + rng.standard_normal(d.shape).astype(np.float32) * 0.005 * d
    gy = np.abs(np.diff(depth, axis=0, prepend=depth[:1]))
    gx = np.abs(np.diff(depth, axis=1, prepend=depth[:, :1]))
    edge = (np.nan_to_num(gx, nan=1.0) > 0.02) | (np.nan_to_num(gy, nan=1.0) > 0.02)
    d[edge & (rng.random(d.shape) < 0.5)] = np.nan
    vv, uu = np.mgrid[0:H, 0:W]
    for _ in range(int(rng.integers(4, 11))):
        cu, cv, r = rng.uniform(0, W), rng.uniform(0, H), rng.uniform(3, 15)
        d[(uu - cu) ** 2 + (vv - cv) ** 2 < r * r] = np.nan
    spur = rng.random(d.shape) < 0.005
    d[spur] = rng.uniform(0.4, 4.0, int(spur.sum())).astype(np.float32)
    return d


def place_arm(w, target_base, eye_base):
    """Right arm between the camera and one object; True when IK got there."""
    p = np.asarray(target_base, float) + 0.3 * (np.asarray(eye_base) - target_base)
    p[2] = max(p[2], target_base[2] + 0.08)
    T = make_pose(rot_x(np.pi), p)
    q = w.inverse_kinematics("right", T)
    w.set_joint_positions(q)
    if np.linalg.norm(w.tcp_pose("right")[:3, 3] - p) > 0.03:
        w.reset_robot("right")
        return False
    return True


def build_scene(seed):
    from tradedctl.sim.world import World
    names, pitch, dist, az, touching, arm, rng = scene_setup(seed)
    w = World(seed=seed, noise=False, camera=CameraModel())
    try:
        poses = w.set_scene(names, seed=seed, **({"gap": 0.0} if touching else {}))
    except ValueError:
        poses = w.set_scene(names, seed=seed)
        touching = False
    target = np.mean([T[:3, 3] for T in poses.values()], axis=0)
    w.camera = camera_for(target, pitch, dist, az)
    arm_ok = False
    if arm:
        obj = poses[names[int(rng.integers(len(names)))]][:3, 3]
        arm_ok = place_arm(w, obj, w.camera.T_base_camera[:3, 3])
        w.step(0.05)
    f = w.render(noise=False)
    T_cb = invert(w.camera.T_base_camera)
    gt = {n: T_cb @ T for n, T in w.object_poses().items()}
    # objects the camera sees at all (an object hidden behind the arm or another is left out)
    vis = {n: int(np.count_nonzero(f.seg == spec(n).class_id)) for n in names}
    info = dict(seed=seed, names=names, pitch=float(np.rad2deg(pitch)), dist=float(dist), touching=touching,
                arm=arm_ok, visible=vis)
    cam = w.camera
    w.close()
    return cam, f.depth, gt, info


def run_one(kind, cam, clean, gt, names, init, noise, seed, params=None):
    rng = np.random.default_rng(seed)
    tr = MultiObjectTracker(kind, params=params, camera=cam, seed=seed)
    tr.track([TrackRequest(n, spec(n).mesh_path, init[n]) for n in names])
    wall = []
    for k in range(FRAMES):
        if noise == "kinect":
            d = cam.add_noise(clean, rng)
            d[~((d >= cam.near) & (d <= cam.far))] = np.nan
        else:
            d = other_noise(clean, rng)
        t0 = time.perf_counter()
        try:
            states = tr.update(d, k / 30.0)
        except ValueError:
            continue
        wall.append(time.perf_counter() - t0)
    return {s.name: s for s in states}, wall


def score(name, T, T_gt):
    from tradedctl.experiments.tracking import _points
    return metrics.add_s(_points(name), T, T_gt), metrics.rotation_error(name, T, T_gt)


def robustness(a, configs):
    from tradedctl.experiments.tracking import perturb
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    kinds = [k for k in a.trackers.split(",") if k]
    base = TUNE_SEEDS if a.tune else REPORT_SEEDS
    n_scenes = 3 if a.quick else a.robust_scenes
    seeds = list(range(base + a.seed, base + a.seed + n_scenes))
    starts = [int(x) for x in str(getattr(a, "starts", "0,1,2")).split(",") if x != ""]
    noises = [x for x in str(getattr(a, "noises", ",".join(NOISES))).split(",") if x]
    rows = []
    bar = tqdm(total=n_scenes * len(noises) * len(starts) * len(kinds), desc="robustness")
    for s in seeds:
        cam, clean, gt, info = build_scene(s)
        names = [n for n in info["names"] if info["visible"][n] >= 20]
        if not names:
            bar.update(len(noises) * len(starts) * len(kinds))
            continue
        for noise in noises:
            for ei in starts:
                dist, ang = START_ERRORS[ei]
                prng = np.random.default_rng(s * 10 + ei)
                init = {n: perturb(gt[n], prng, cam.T_base_camera, dist, ang) for n in names}
                for n in names:
                    e0, r0 = score(n, init[n], gt[n])
                    rows.append(dict(scene=s, noise=noise, start=ei, tracker="none", name=n, adds=e0, rot=r0,
                                     adds0=e0, lost=False, **{k: info[k] for k in ("pitch", "dist", "touching", "arm")}))
                for kind in kinds:
                    st, wall = run_one(kind, cam, clean, gt, names, init, noise, s, configs.get(kind))
                    for n in names:
                        e, r = score(n, st[n].T_cam_obj, gt[n])
                        rows.append(dict(scene=s, noise=noise, start=ei, tracker=kind, name=n, adds=e, rot=r,
                                         adds0=score(n, init[n], gt[n])[0], lost=bool(st[n].lost),
                                         conf=float(st[n].confidence),
                                         **{k: info[k] for k in ("pitch", "dist", "touching", "arm")}))
                    bar.update(1)
    bar.close()
    with open(out / "robustness.csv", "w", newline="") as f:
        keys = sorted({k for r in rows for k in r})
        wcsv = csv.DictWriter(f, fieldnames=keys)
        wcsv.writeheader()
        wcsv.writerows(rows)
    table = summarize(rows, kinds)
    print(f"\nRobustness ({'tuning' if a.tune else 'reported'} scenes, seeds {seeds[0]}..{seeds[-1]}, "
          f"{len({r['scene'] for r in rows})} scenes, "
          f"{sum(1 for r in rows if r['tracker'] == 'none' and r['start'] == starts[0] and r['noise'] == noises[0])} "
          f"objects per row; ADD-S at 3 s)")
    print(f"{'start':>10s} {'noise':>7s} {'tracker':>9s} {'AUC':>6s} {'<2cm':>6s} {'rot med':>8s} "
          f"{'farther!':>8s} {'lost':>6s} {'lost ok':>7s}")
    res = {}
    for (ei, noise, kind), v in table.items():
        d, g = START_ERRORS[ei]
        print(f"{f'{d * 100:.0f}cm/{g:.0f}deg':>10s} {noise:>7s} {kind:>9s} {v['auc']:6.1f} {v['lt2cm']:6.1f} "
              f"{v['rot_med']:8.1f} {v['farther']:8.1f} {v['lost']:6.1f} {v['lost_ok']:7.1f}")
        key = f"{kind}_{int(d * 100)}cm_{noise}"
        res[f"{key}_auc"], res[f"{key}_lt2cm"], res[f"{key}_farther"] = v["auc"], v["lt2cm"], v["farther"]
    print("\nRotation error of the asymmetric objects (teapot, jug, cup, lego_toy), degrees, both noise models")
    print(f"{'start':>10s} {'tracker':>9s} {'median':>7s} {'p95':>7s} {'n':>4s}")
    for ei, (d, g) in enumerate(START_ERRORS):
        for kind in ["none"] + kinds:
            r = [x["rot"] for x in rows if x["start"] == ei and x["tracker"] == kind and x["name"] in ASYMMETRIC]
            if r:
                print(f"{f'{d * 100:.0f}cm/{g:.0f}deg':>10s} {kind:>9s} {np.median(r):7.1f} "
                      f"{np.percentile(r, 95):7.1f} {len(r):4d}")
                res[f"{kind}_{int(d * 100)}cm_rot_asym_median"] = float(np.median(r))
                res[f"{kind}_{int(d * 100)}cm_rot_asym_p95"] = float(np.percentile(r, 95))
    (out / "robustness.json").write_text(json.dumps({f"{k[0]}_{k[1]}_{k[2]}": v for k, v in table.items()},
                                                    indent=1))
    return res


def summarize(rows, kinds):
    table = {}
    for ei in range(len(START_ERRORS)):
        for noise in NOISES:
            for kind in ["none"] + kinds:
                sel = [r for r in rows if r["start"] == ei and r["noise"] == noise and r["tracker"] == kind]
                if not sel:
                    continue
                e = [r["adds"] for r in sel]
                far = [r["adds"] > r["adds0"] and not r["lost"] for r in sel]
                lost = [r["lost"] for r in sel]
                lost_ok = [(r["lost"] and r["adds"] > 0.02) or (not r["lost"] and r["adds"] <= 0.02) for r in sel]
                table[(ei, noise, kind)] = dict(auc=metrics.auc(e), lt2cm=metrics.lt2cm(e),
                                                rot_med=float(np.median([r["rot"] for r in sel])),
                                                farther=100.0 * float(np.mean(far)) if kind != "none" else 0.0,
                                                lost=100.0 * float(np.mean(lost)),
                                                lost_ok=100.0 * float(np.mean(lost_ok)), n=len(sel))
    return table


# ---------------------------------------------------------------- kidnap and occlusion
def recovery_trials(a, configs):
    """Kidnap (moved 10-20 cm while tracked) and full occlusion (2 s) trials, in process.

    Scenes of 3 objects on the head camera (scene seeds 30000 + i, none used in
    tuning), Kinect noise, 30 Hz. Each trial tracks 1 s from ground truth, then
    either moves one object 10-20 cm across the table (``World.move_object``)
    or hides it fully for 2 s behind a flat occluder 15 cm in front of it
    (its image region, dilated, replaced by the occluder's depth). While an
    object is flagged lost, the initialiser's re-finding is emulated as
    ``object_initializer`` does it with ``~reinit_lost``: ``mesh_pose`` (CPD)
    on the object's mask (the sim's segmentation: the detector is not
    measured here), at most once a second, through ``MultiObjectTracker.add``.
    Reported: lost within 1 s of the event, and back within 2 cm (ADD-S, and
    not lost) within 3 s of the object being visible again."""
    from scipy.ndimage import binary_dilation
    from tradedctl.experiments.tracking import initial_poses
    from tradedctl.sim.world import World
    kinds = [k for k in a.trackers.split(",") if k]
    n = 6 if a.quick else a.trials
    res, rows = {}, []
    bar = tqdm(total=2 * n * len(kinds), desc="kidnap/occlusion")  # (fewer with --modes)
    modes = [m for m in str(getattr(a, "modes", "kidnap,occlusion")).split(",") if m]
    for mode in modes:
        for kind in kinds:
            ok_lost, ok_back = [], []
            for i in range(n):
                seed = 30000 + a.seed + i
                rng = np.random.default_rng(seed)
                w = World(seed=seed, noise=False)
                names = list(rng.choice(OBJECT_NAMES, 3, replace=False))
                w.set_scene(names, seed=seed)
                cam = w.camera
                T_cb = invert(cam.T_base_camera)
                target = names[int(rng.integers(3))]
                f0 = w.render(noise=False)
                gt0 = {m: T_cb @ T for m, T in w.object_poses().items()}
                tr = MultiObjectTracker(kind, params=configs.get(kind), camera=cam, seed=seed)
                tr.track([TrackRequest(m, spec(m).mesh_path, gt0[m]) for m in names])
                clean, gt = f0.depth, gt0
                k_event = 30
                visible_again = None
                if mode == "kidnap":
                    visible_again = k_event
                else:
                    visible_again = k_event + 60
                lost_at, back_at, last_try = None, None, -1e9
                for k in range(k_event + 60 + 90 + (0 if mode == "kidnap" else 0)):
                    t = k / 30.0
                    if k == k_event and mode == "kidnap":
                        poses = w.object_poses()
                        d = rng.standard_normal(2)
                        d *= rng.uniform(0.10, 0.20) / np.linalg.norm(d)
                        T = poses[target].copy()
                        T[:2, 3] += d
                        w.move_object(target, T)
                        w.step(0.3)
                        f = w.render(noise=False)
                        clean, gt = f.depth, {m: T_cb @ T for m, T in w.object_poses().items()}
                        f0 = f
                    d = clean
                    if mode == "occlusion" and k_event <= k < visible_again:
                        mask = binary_dilation(f0.seg == spec(target).class_id, iterations=6)
                        d = clean.copy()
                        d[mask] = np.nanmin(np.where(mask, clean, np.nan)) - 0.15
                    d = cam.add_noise(d, rng)
                    d[~((d >= cam.near) & (d <= cam.far))] = np.nan
                    st = {s.name: s for s in tr.update(d, t)}
                    s = st[target]
                    if k >= k_event and s.lost and lost_at is None:
                        lost_at = t - k_event / 30.0
                    if s.lost and k >= visible_again and t - last_try >= 1.0:
                        last_try = t
                        try:
                            T_new = initial_poses(w, [target], "mesh", rng)[target]
                            tr.add(TrackRequest(target, spec(target).mesh_path, T_new))
                        except ValueError:
                            pass
                    e = metrics.add_s(_pts(target), s.T_cam_obj, gt[target])
                    if k >= visible_again and back_at is None and lost_at is not None and not s.lost and e < 0.02:
                        back_at = t - visible_again / 30.0
                    if back_at is not None or (k > k_event + 30 and lost_at is None):
                        break          # decided: back, or not lost within 1 s
                w.close()
                ok_lost.append(lost_at is not None and lost_at <= 1.0)
                ok_back.append(back_at is not None and back_at <= 3.0)
                rows.append(dict(mode=mode, tracker=kind, seed=seed, target=target, lost_at=lost_at, back_at=back_at))
                bar.update(1)
            res[f"{kind}_{mode}_lost_1s"] = 100.0 * np.mean(ok_lost)
            res[f"{kind}_{mode}_back_3s"] = 100.0 * np.mean(ok_back)
    bar.close()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "recovery.json").write_text(json.dumps(rows, indent=1))
    print(f"\nKidnap (10-20 cm) and full occlusion (2 s), {n} trials each (scene seeds {30000 + a.seed}..)")
    print(f"{'':22s} {'lost <= 1 s':>12s} {'back <= 3 s':>12s}")
    for mode in modes:
        for kind in kinds:
            print(f"{kind + ' ' + mode:22s} {res[f'{kind}_{mode}_lost_1s']:11.1f}% {res[f'{kind}_{mode}_back_3s']:11.1f}%")
    return res


def _pts(name):
    from tradedctl.experiments.tracking import _points
    return _points(name)


# ---------------------------------------------------------------- orientation over teleop episodes


def _track_while_stepping(world, adapters, kind):
    """Feed the episode's tracker a noisy frame every 1/30 s of sim time
    while ``world`` steps (see :func:`teleop_rotation`). The current
    ``LibraryPerception`` is found through its ``__init__`` (wrapped again
    here, on top of the observing wrapper)."""
    current = {}
    wrapped_init = adapters.LibraryPerception.__init__

    def init(self, w, *args, **kw):
        wrapped_init(self, w, *args, **kw)
        current["p"] = self

    adapters.LibraryPerception.__init__ = init
    from tradedctl.sim.raycast import RaycastCamera
    cam = RaycastCamera(world)                 # the sim node's depth camera (ray-cast, Kinect noise)
    step = world.step
    state = {"last": -1.0}
    period = 1.0 / 30.0

    def stepping(seconds=None):
        n = 1 if seconds is None else max(1, int(round(seconds / world.time_step)))
        for _ in range(n):
            step(world.time_step)
            perc = current.get("p")
            if perc is None or not perc.tracker.names:
                continue
            if world.time < state["last"]:
                state["last"] = -1.0           # a new episode reset the clock
            if world.time - state["last"] >= period - 1e-9:
                state["last"] = world.time
                try:
                    perc.tracker.update(cam.render_world(world)[0], world.time)
                except ValueError:
                    pass                       # a rejected frame: the tracker is unchanged
    world.step = stepping


def teleop_rotation(a, configs=None):
    """Rotation error of the asymmetric objects (teapot, jug, cup, lego_toy)
    over whole in-process teleop episodes (``control.episode.run_episode``,
    the library objects the nodes use; normal user, early mode, episode seeds
    ``seed ..``): after every tracker frame of the episode, each tracked
    asymmetric object still on the table (not held in the gripper) is scored
    against the sim's truth with ``metrics.rotation_error`` (modulo the
    catalogue symmetry). The tracker is wrapped only to observe: its
    ``update`` is called unchanged and the states it returns are read.

    ``--continuous`` (the default; ``--no-continuous`` for the old run): the
    tracker also gets a noisy frame every 1/30 s of sim time while the world
    moves (``World.step``: the arm's approach, grasp, lift, the settling),
    ray-cast as the sim node casts ``/camera/depth`` (``sim.raycast``), as
    the tracker node gets them in the ROS system, so
    that the whole episode is tracked and scored, not only the 15 static
    frames after each (re)start. (The user's demonstrations do not step the
    in-process world: the scene is static then, and those frames are not
    added, which leaves only the harder, moving part of the episode.)

    ``--reinit`` (the default; ``--no-reinit`` for without): while an object
    is flagged lost, ``object_initializer``'s ``~reinit_lost`` (on in
    ``teleop.launch``) is emulated as it runs there: the episode's own
    initializer (detector + ``mesh_pose``) looks for that object on a fresh
    noisy RGB-D frame of the world, at most once a second per object, the wait
    doubling up to 8 s while it is not found (``ReinitPolicy``), and a found
    pose replaces the track (``MultiObjectTracker.add``, what
    ``run_object_tracker`` does). The search takes no sim time here (in the
    ROS system the world moves on for the ~1 s it takes).

    Counted: every tracker frame x every asymmetric object the tracker
    reports that is in the world and not in the gripper ("all"); "claimed"
    are those of them not flagged ``lost`` in that frame's state (a lost
    object is held and published with ``lost`` set: a client is told not to
    trust it). ``configs``: {kind: params dict} replacing the package's
    ``config/<kind>_tracker.yaml`` (``--config kind=file.yaml``), as for the
    other parts of the benchmark."""
    from tradedctl.control import adapters
    from tradedctl.control.episode import Pipeline, run_episode
    from tradedctl.sim.world import World
    kinds = [k for k in a.trackers.split(",") if k]
    n = 2 if a.quick else a.episodes
    res, rows = {}, []
    orig_init = adapters.LibraryPerception.__init__

    from tradedctl.perception.initializer import ReinitPolicy
    reinit = getattr(a, "reinit", True)
    for kind in kinds:
        errs, errs_ok = [], []
        episode = {"i": 0}
        refinds = {"tried": 0, "found": 0}

        def init(self, world, *args, **kw):
            orig_init(self, world, *args, **kw)
            if (configs or {}).get(kind) is not None:
                from tradedctl.perception.tracking import MultiObjectTracker
                self.tracker = MultiObjectTracker(kind, params=configs[kind], camera=world.camera, seed=self.seed)
            upd = self.tracker.update
            perc, policy = self, ReinitPolicy(1.0, 8.0)

            def refind(out, time):
                """~reinit_lost: find the lost objects that are due again and replace them."""
                for s in out:
                    if not s.lost:
                        policy.recovered(s.name)
                        continue
                    if not policy.due(s.name, time):
                        continue
                    refinds["tried"] += 1
                    frame = world.render()
                    try:
                        res = perc.init.find(frame.rgb, frame.depth, [s.name], camera=world.camera)
                        got = {f.name: f.T_mesh for f in res.found}
                    except ValueError:
                        got = {}
                    ok = False
                    if s.name in got:
                        try:
                            perc.tracker.add(adapters.track_request(s.name, got[s.name]))
                            ok = True
                        except ValueError:
                            pass
                    refinds["found"] += int(ok)
                    policy.tried(s.name, time, ok)

            def update(depth, time):
                out = upd(depth, time)
                T_cb = invert(world.camera.T_base_camera)
                truth = world.object_poses()
                held = world.held_object("right")
                for s in out:
                    if s.name in ASYMMETRIC and s.name in truth and s.name != held:
                        e = metrics.rotation_error(s.name, s.T_cam_obj, T_cb @ truth[s.name])
                        errs.append(e)
                        if not s.lost:
                            errs_ok.append(e)
                        rows.append(dict(tracker=kind, episode=episode["i"], name=s.name, time=float(time), rot=e,
                                         lost=bool(s.lost), confidence=float(s.confidence),
                                         pos=float(np.linalg.norm(s.T_cam_obj[:3, 3] - (T_cb @ truth[s.name])[:3, 3])),
                                         truth=[float(x) for x in truth[s.name][:3, 3]]))
                if reinit:
                    refind(out, time)
                return out
            self.tracker.update = update

        adapters.LibraryPerception.__init__ = init
        try:
            pipe = Pipeline.load(kind, "gru")
            world = World(seed=a.seed, noise=True)
            if getattr(a, "continuous", True):
                _track_while_stepping(world, adapters, kind)
            for i in tqdm(range(n), desc=f"teleop episodes ({kind})"):
                episode["i"] = i
                run_episode(pipe, mode="early", user="normal", seed=a.seed + i, world=world)
            world.close()
            res[f"{kind}_teleop_refind_tried"] = float(refinds["tried"])
            res[f"{kind}_teleop_refind_found"] = float(refinds["found"])
        finally:
            adapters.LibraryPerception.__init__ = orig_init
        for key, v in (("all", errs), ("not_lost", errs_ok)):
            if v:
                res[f"{kind}_teleop_rot_{key}_median"] = float(np.median(v))
                res[f"{kind}_teleop_rot_{key}_p95"] = float(np.percentile(v, 95))
                res[f"{kind}_teleop_rot_{key}_n"] = float(len(v))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "teleop_rotation.json").write_text(json.dumps(rows, indent=1))
    print(f"\nRotation error of the asymmetric objects over {n} teleop episodes (seeds {a.seed}..), degrees, "
          f"{'whole episodes (every 1/30 s of sim time)' if getattr(a, 'continuous', True) else 'static frames after each (re)start only'}")
    print(f"(re-finding lost objects as ~reinit_lost does: {'on' if reinit else 'off'})")
    print(f"{'tracker':>9s} {'frames':>7s} {'median':>7s} {'p95':>7s}   (not lost: median / p95)")
    for kind in kinds:
        if f"{kind}_teleop_rot_all_n" in res:
            print(f"{kind:>9s} {int(res[f'{kind}_teleop_rot_all_n']):7d} {res[f'{kind}_teleop_rot_all_median']:7.1f} "
                  f"{res[f'{kind}_teleop_rot_all_p95']:7.1f}   "
                  f"{res.get(f'{kind}_teleop_rot_not_lost_median', float('nan')):.1f} / "
                  f"{res.get(f'{kind}_teleop_rot_not_lost_p95', float('nan')):.1f}   "
                  f"re-finds {int(res.get(f'{kind}_teleop_refind_found', 0))} of "
                  f"{int(res.get(f'{kind}_teleop_refind_tried', 0))} tries")
    return res
