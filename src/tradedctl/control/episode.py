"""One traded-control episode in one process: the library objects the nodes
use, wired as ``teleop.launch`` wires the nodes.

sim ``World`` (noise on) -> ``ObjectInitializer`` (Mask R-CNN + CPD
``mesh_pose``) -> ``MultiObjectTracker`` (particle or Gaussian) -> perceived
poses; ``SimulatedUser`` hand frames (180 Hz) -> ``IntentPredictor`` ->
``RemainingGoal`` -> ``Supervisor`` (Early / Late) -> ``GraspPlanner``
(grasp, then retrieve) -> ``World.execute_trajectory`` / ``set_gripper``.

The clock is the episode's time: the user's demonstration runs in its own
time (frame stamps), planning adds its measured wall-clock seconds (as a
real robot would wait for it) and robot motion adds the sim seconds it took.
The robot starts moving as soon as its plan is ready; in Early mode that is
while the user is still demonstrating. A pick is over when both the robot is
done and the demonstration has ended; the user starts the next demonstration
then. Ground truth is used only to score (prediction correct? object lifted?),
never to decide.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.control.remaining import RemainingGoal
from tradedctl.control.supervisor import Mode, PlanCommand, Supervisor
from tradedctl.scene import baxter, catalogue
from tradedctl.scene.workspace import TABLE_TOP_Z

#: An object counts as lifted when its origin is this far above the table top.
LIFTED_HEIGHT = 0.08
#: Where a retrieved object is handed over (base frame, TCP): off the table, to
#: the robot's right; released there it drops to the floor (teleop.launch sets
#: the planner node's ``planner/dropoff_position`` to the same point).
DROPOFF_POSITION = (0.45, -0.95, 0.0)


@dataclass
class Pipeline:
    """The perception, intent and planning objects, loaded once for many episodes."""
    initializer: object
    predictor: object
    planner: object
    tracker_kind: str = "particle"
    tracker_frames: int = 15          # frames tracked before each decision (30 Hz)

    @classmethod
    def load(cls, tracker: str = "particle", intent_model: str = "gru", planner_config=None,
             detector_path=None, tracker_frames: int = 15):
        from tradedctl.intent.predictor import IntentPredictor
        from tradedctl.perception.detector import Detector
        from tradedctl.perception.initializer import ObjectInitializer
        from tradedctl.planning.planner import GraspPlanner
        cfg = dict(planner_config or {})
        cfg.setdefault("dropoff_position", DROPOFF_POSITION)
        return cls(ObjectInitializer(Detector.load(detector_path)), IntentPredictor(intent_model),
                   GraspPlanner(cfg), tracker, tracker_frames)


@dataclass
class PickOutcome:
    target: str                 # what the user reached for
    direction: str
    decided: tuple = None       # (object, direction) the robot executed
    lifted: bool = False
    message: str = ""


@dataclass
class EpisodeResult:
    mode: str
    user: str
    seed: int
    objects: list
    supervisor: Supervisor
    outcomes: list
    init_message: str = ""
    timeline: dict = field(default_factory=dict)

    @property
    def summary(self) -> dict:
        s = self.supervisor.summary()
        s["lifted"] = sum(o.lifted for o in self.outcomes)
        return s


def episode_objects(seed: int) -> list:
    """The three catalogue objects of episode ``seed`` (sorted)."""
    rng = np.random.default_rng([seed, 17])
    return sorted(str(n) for n in rng.choice(catalogue.OBJECT_NAMES, 3, replace=False))


def user_choices(names, seed: int, n_picks: int = 3):
    """The simulated user's plan for episode ``seed``: the order in which it
    reaches for ``names`` and the direction of each reach. One rule for the
    in-process experiment and hand_replay's teleop mode."""
    from tradedctl.intent.layout import DIRECTIONS
    rng = np.random.default_rng([seed, 23])
    return [str(n) for n in rng.permutation(sorted(names))], [str(d) for d in rng.choice(DIRECTIONS, n_picks)]


def episode_user(kind: str, seed: int, mapping=None):
    """The simulated person of episode ``seed`` (``kind``: normal / noisy / biased):
    the in-process experiment, hand_replay's teleop mode and the intent
    experiment's teleop scenes all use this one."""
    from tradedctl.intent.users import SimulatedUser
    return SimulatedUser(kind, seed=100003 + seed, mapping=mapping)


def new_timeline() -> dict:
    """What an episode's timeline plot shows, frame by frame (events come from the picks)."""
    return {"t": [], "speed": [], "p_object": [], "p_direction": [], "names": None}


def record(timeline, t, speed, object_names=None, object_probabilities=None, direction_probabilities=None):
    """One hand frame of the timeline (``t`` None: a gap between demonstrations)."""
    timeline["t"].append(np.nan if t is None else float(t))
    timeline["speed"].append(np.nan if speed is None else float(speed))
    if object_names is None:
        timeline["p_object"].append([np.nan] * 3)
        timeline["p_direction"].append([np.nan] * 2)
        return
    timeline["names"] = timeline["names"] or list(object_names)
    po = dict(zip(object_names, object_probabilities))
    timeline["p_object"].append([float(po.get(n, np.nan)) for n in timeline["names"]])
    timeline["p_direction"].append([float(v) for v in direction_probabilities])


def _record(timeline, t, frame, r):
    speed = float(np.linalg.norm(frame.palm_velocity)) if frame is not None and frame.is_present else None
    if r is None:
        record(timeline, t, speed)
    else:
        record(timeline, t, speed, r.object_names, r.object_probabilities, r.direction_probabilities)


def _perceived(tracker, world) -> dict:
    """{name: T_base_obj} from the tracker's current estimates."""
    T_bc = world.camera.T_base_camera
    return {s.name: T_bc @ s.T_cam_obj for s in tracker.states()}


def _track(tracker, world, n: int, seed: int):
    from tradedctl.perception.tracking import SimFrames
    frames = SimFrames(world, noise=True, static=True, seed=seed)
    for _, t, depth in frames.frames(n):
        tracker.update(depth, world.time + t)


def run_episode(pipe: Pipeline, mode: str = "early", user: str = "normal", seed: int = 0,
                objects=None, n_picks: int = 3, world=None) -> EpisodeResult:
    """Run one episode; see the module docstring."""
    from tradedctl.intent.layout import Layout
    from tradedctl.perception.tracking import MultiObjectTracker
    from tradedctl.sim.world import World

    names = sorted(objects) if objects else episode_objects(seed)
    own_world = world is None
    world = world or World(seed=seed, noise=True)
    try:
        world.reset_robot("right")                          # a reused world: robot back to its start
        truth = world.set_scene(names, seed=seed)
        sv = Supervisor(mode=Mode(mode), n_picks=n_picks)
        outcomes, timeline = [], new_timeline()

        # -- perception: initialise the trackers automatically, then track -----------
        frame = world.render()
        init = pipe.initializer.find(frame.rgb, frame.depth, names, camera=world.camera)
        tracker = MultiObjectTracker(pipe.tracker_kind, camera=world.camera, seed=seed)
        reqs = [_track_request(f.name, f.T_mesh) for f in init.found]
        init_msg = "; ".join(f"{n}: {why}" for n, why in init.missing.items())
        if reqs:
            tracker.track(reqs)
            _track(tracker, world, pipe.tracker_frames, seed)
        last_pos = {n: T[:3, 3].copy() for n, T in _perceived(tracker, world).items()}

        # -- the user picks the objects one after another ------------------------------
        person = episode_user(user, seed)
        layout = Layout.from_dict({n: T[:3, 3] for n, T in truth.items()})
        order, dirs = user_choices(names, seed, n_picks)
        goal = RemainingGoal(pipe.predictor.rule.t, pipe.predictor.rule.k)
        clock = 0.0
        for k in range(n_picks):
            remaining = [n for n in order if n not in goal.picked]
            if not remaining:
                break
            target, direction = remaining[0], str(dirs[k])
            ep = person.episode(layout, target, direction)
            pipe.predictor.reset()
            goal.reset()
            T0 = clock
            sv.demo_started(T0, target, direction)
            t_end = T0 + ep.frames[-1].t
            cmd = None
            positions = dict(last_pos)
            for fr in ep.frames:       # the whole demonstration (plotted); decisions until the goal
                t = T0 + fr.t
                r = pipe.predictor.update(fr, positions) if len(positions) == 3 else None
                _record(timeline, t, fr, r)
                if sv.phase.value != "demonstrating":
                    continue
                if r is None:
                    cmd = sv.intent(t, None, None, False, hand_present=False)
                else:
                    obj, d, ok = goal.update(r.object_names, r.object_probabilities, r.directions,
                                             r.direction_probabilities)
                    cmd = sv.intent(t, obj, d, ok)
            _record(timeline, None, None, None)
            if cmd is None and sv.phase.value == "demonstrating":
                cmd = sv.demo_ended(t_end)
            if cmd is None:                     # aborted (hand lost, no prediction)
                sv.demo_ended(t_end)
                outcomes.append(PickOutcome(target, direction, None, False, sv.picks[-1].message))
                clock = t_end
                continue
            out = _execute_pick(pipe, world, tracker, sv, cmd, sv.picks[-1].goal_time)
            out.target, out.direction = target, direction
            outcomes.append(out)
            if out.decided is not None and out.lifted:
                goal.picked.add(cmd.object_name)
            sv.demo_ended(t_end)
            p = sv.picks[-1]
            clock = max(t_end, p.end or t_end)
            if reqs and tracker.names:
                _track(tracker, world, pipe.tracker_frames, seed + 1000 * (k + 1))
            last_pos.update({n: T[:3, 3].copy() for n, T in _perceived(tracker, world).items()})
        return EpisodeResult(mode, user, seed, names, sv, outcomes, init_msg, timeline)
    finally:
        if own_world:
            world.close()


def _execute_pick(pipe, world, tracker, sv: Supervisor, cmd: PlanCommand, t_dec: float) -> PickOutcome:
    """Plan and run grasp + retrieve for a decided goal; feeds the supervisor."""
    arm = "right"
    jn = baxter.arm_joint_names(arm)
    out = PickOutcome("", "", (cmd.object_name, cmd.direction))
    poses = _perceived(tracker, world)
    q = world.joint_positions()
    plan = pipe.planner.plan(np.array([q[n] for n in jn]), poses, cmd.object_name, cmd.direction, "grasp")
    t = t_dec + plan.planning_time
    sv.plan_finished(t, plan.success, plan.message)
    if not plan.success:
        out.message = f"grasp plan failed: {plan.message}"
        # perhaps planned on a bad estimate: find the objects again for the next try
        _reinitialise(pipe, world, tracker, [s.name for s in tracker.states()])
        return out
    w0 = world.time
    ok, msg = world.execute_trajectory(plan.joint_names, plan.times, plan.positions)
    if ok:
        ok, msg = world.set_gripper(arm, closed=True)
    if ok:
        q = world.joint_positions()
        t += world.time - w0
        ret = pipe.planner.plan(np.array([q[n] for n in jn]), poses, cmd.object_name, cmd.direction, "retrieve")
        t += ret.planning_time
        w0 = world.time
        ok, msg = (ret.success, ret.message)
        if ok:
            ok, msg = world.execute_trajectory(ret.joint_names, ret.times, ret.positions)
        T = world.object_poses().get(cmd.object_name)
        out.lifted = bool(ok and T is not None and T[2, 3] > TABLE_TOP_Z + LIFTED_HEIGHT)
        world.set_gripper(arm, closed=False)      # hand over: it drops beside the table
    t += world.time - w0
    out.message = msg if not ok else ("" if out.lifted else "object not lifted")
    sv.execution_finished(t, ok and out.lifted, out.message)
    # the arm moved over the table (and may have pushed something): find what is left
    _reinitialise(pipe, world, tracker, [s.name for s in tracker.states()
                                         if not (out.lifted and s.name == cmd.object_name)])
    return out


def _reinitialise(pipe, world, tracker, names):
    """After a pick: find the objects left on the table again (the arm has moved
    over them) and restart the tracker on them; an object not found keeps its
    current estimate. As ``traded_control`` does with ``find_objects``."""
    if not names:
        tracker.stop()
        return
    current = {s.name: s for s in tracker.states()}
    frame = world.render()
    found = pipe.initializer.find(frame.rgb, frame.depth, names, camera=world.camera).by_name()
    tracker.track([_track_request(n, found[n].T_mesh if n in found else current[n].T_cam_obj) for n in names])


def _track_request(name: str, T_cam_obj):
    """A tracker request for a catalogue object, its mesh named as ObjectOri."""
    from tradedctl.perception.tracking import TrackRequest
    spec = catalogue.spec(name)
    return TrackRequest(name, spec.mesh_path, T_cam_obj,
                        (catalogue.MESH_PACKAGE, catalogue.MESH_DIRECTORY, spec.mesh_file))
