"""One traded-control episode in one process: the pick machine of
``control/pick.py`` (the one the ``traded_control`` node drives) on the
in-process adapters of ``control/adapters.py``.

sim ``World`` (noise on) -> ``ObjectInitializer`` (Mask R-CNN + CPD
``mesh_pose``) -> ``MultiObjectTracker`` (particle or Gaussian) -> perceived
poses; ``SimulatedUser`` hand frames (180 Hz) -> ``IntentPredictor`` (the
intent node's, built from config/intent.yaml: the same goal rule, the
calibrated one unless ``goal_rule="paper"``, over the objects the tracker
still reports) -> ``TradedControl`` (``Supervisor``: Early / Late, acting on
``goal_identified``) ->
``GraspPlanner`` (grasp, then retrieve) -> ``World.execute_trajectory`` /
``set_gripper`` -> find and track the objects left on the table.

The clock is the episode's time: the user's demonstration runs in its own
time (frame stamps), planning and finding objects add their measured
seconds (as a real robot would wait for them; wall seconds bounded by the CPU
seconds, so that a loaded machine does not lengthen the episode:
``adapters.compute_seconds``) and robot motion
adds the sim seconds it took. The robot starts moving as soon as its plan is
ready; in Early mode that is while the user is still demonstrating. A pick is
over when both the robot is done and the demonstration has ended; the user
starts the next demonstration once the objects are perceived again, after
``USER_PAUSE`` (as hand_replay's teleop user waits for ``waiting``).

Ground truth is used for the simulated person (who sees the real table, as
hand_replay's teleop user does) and to score (prediction correct? object
lifted?), never for the robot's decisions: what is left on the table comes
from perception (``control/pick.py``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tradedctl.control.adapters import LibraryPerception, LibraryPlanner, SimClock, WorldRobot
from tradedctl.control.pick import TradedControl, on_table
from tradedctl.control.ports import IntentEstimate
from tradedctl.control.supervisor import Mode, Supervisor
from tradedctl.scene import catalogue
from tradedctl.scene.workspace import TABLE_TOP_Z

#: An object counts as lifted when its origin is this far above the table top.
LIFTED_HEIGHT = 0.08
#: Where a retrieved object is handed over (base frame, TCP): off the table, to
#: the robot's right; released there it drops to the floor (teleop.launch sets
#: the planner node's ``planner/dropoff_position`` to the same point).
DROPOFF_POSITION = (0.45, -0.95, 0.0)
#: Seconds the simulated user waits, once the robot is ready, before the next
#: demonstration (hand_replay's ``~pause``).
USER_PAUSE = 0.5


@dataclass
class Pipeline:
    """The perception, intent and planning objects, loaded once for many episodes."""
    initializer: object
    predictor: object
    planner: object
    tracker_kind: str = "particle"
    tracker_frames: int = 15          # frames tracked before each decision (30 Hz)

    @classmethod
    def load(cls, tracker: str = "particle", intent_model: str = "set", planner_config=None,
             detector_path=None, tracker_frames: int = 15, goal_rule: str = None, intent_config=None,
             model_dir=None):
        """``intent_config``: config/intent.yaml's keys (default: that file, as the
        intent node loads it); ``intent_model`` / ``goal_rule`` override its
        ``model`` / ``goal_rule`` (teleop.launch's ``model`` arg does the same)."""
        from tradedctl.intent.predictor import IntentPredictor, load_config
        from tradedctl.perception.detector import Detector
        from tradedctl.perception.initializer import ObjectInitializer
        from tradedctl.planning.planner import GraspPlanner
        cfg = dict(planner_config or {})
        cfg.setdefault("dropoff_position", DROPOFF_POSITION)
        params = dict(load_config() if intent_config is None else intent_config)
        if model_dir:
            params["model_dir"] = str(model_dir)
        pred = IntentPredictor.from_params(params, model=intent_model, goal_rule=goal_rule)
        return cls(ObjectInitializer(Detector.load(detector_path)), pred, GraspPlanner(cfg), tracker, tracker_frames)


@dataclass
class PickOutcome:
    target: str                 # what the user reached for
    direction: str
    decided: tuple = None       # (object, direction) the robot executed
    lifted: bool = False        # ground truth, for scoring: above the table after the retrieve
    picked: bool = False        # the robot's own verdict (perception + its gripper)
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


def episode_user(kind: str, seed: int, mapping=None, family: str = "a"):
    """The simulated person of episode ``seed`` (``kind``: normal / noisy / biased;
    ``family``: a | b, :mod:`tradedctl.intent.families`): the in-process
    experiment, hand_replay's teleop mode and the intent experiment's teleop
    scenes all use this one."""
    from tradedctl.intent.families import make_user
    return make_user(family, kind, 100003 + seed, mapping=mapping)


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


def _estimate(r):
    return None if r is None else IntentEstimate.of(r)


def run_episode(pipe: Pipeline, mode: str = "early", user: str = "normal", seed: int = 0,
                objects=None, n_picks: int = 3, world=None, family: str = "a") -> EpisodeResult:
    """Run one episode; see the module docstring."""
    from tradedctl.intent.layout import Layout
    from tradedctl.sim.world import World

    names = sorted(objects) if objects else episode_objects(seed)
    own_world = world is None
    world = world or World(seed=seed, noise=True)
    try:
        world.reset_robot("right")                          # a reused world: robot back to its start
        truth = world.set_scene(names, seed=seed)
        clock = SimClock()
        perception = LibraryPerception(world, pipe.initializer, pipe.tracker_kind, clock, seed,
                                       pipe.tracker_frames)
        lifted = {}

        def score(obj):             # ground truth, for the table only
            T = world.object_poses().get(obj)
            lifted[obj] = bool(T is not None and T[2, 3] > TABLE_TOP_Z + LIFTED_HEIGHT)

        tc = TradedControl(Supervisor(mode=Mode(mode), n_picks=n_picks), perception,
            LibraryPlanner(pipe.planner, world, perception, clock), WorldRobot(world, clock), clock,
            score=score)
        sv, outcomes, timeline = tc.sv, [], new_timeline()

        # -- perception: initialise the tracker automatically, then track -----------
        found = perception.find(names)
        init_msg = found.message
        perception.track(sorted(found.poses))
        last_pos = {n: T[:3, 3].copy() for n, T in perception.objects().items()}
        # as the intent node: a 3-object model keeps a picked object as input, where it
        # was first seen (keep_missing), the set model sees what the tracker reports
        keep_missing, first_pos = pipe.predictor.n_objects == 3, dict(last_pos)

        # -- the user picks the objects one after another (hand_replay's teleop user) --
        from tradedctl.intent.sources import TeleopUserSource
        person = TeleopUserSource(user, seed, Layout.from_dict({n: T[:3, 3] for n, T in truth.items()}), n_picks,
                                  family)
        t_next = 0.0
        for k in range(n_picks):
            real = world.object_poses()            # the person looks at the table
            demo = person.next(k, {n: real[n][:3, 3] for n in real if on_table(real[n])})
            if demo is None:
                break
            (target, direction), ep = demo.target, demo
            pipe.predictor.reset()
            T0 = t_next
            tc.demo_started(T0, target, direction)
            t_end = T0 + ep.frames[-1].t
            cmd = None
            positions = dict(last_pos)
            on_tab = set(perception.objects())      # the goal's candidates: what the tracker reports
            for fr in ep.frames:       # the whole demonstration (plotted); decisions until the goal
                t = T0 + fr.t
                r = pipe.predictor.update(fr, positions, on_tab)
                _record(timeline, t, fr, r)
                cmd = tc.intent(t, _estimate(r)) or cmd
            _record(timeline, None, None, None)
            cmd = cmd or tc.demo_ended(t_end)
            if cmd is None:                     # aborted (hand lost, no prediction)
                tc.demo_ended(t_end)
                outcomes.append(PickOutcome(target, direction, message=sv.picks[-1].message))
                t_next = t_end + USER_PAUSE
                continue
            clock.t = sv.picks[-1].goal_time
            rep = tc.run_pick(cmd)
            outcomes.append(PickOutcome(
                target, direction, decided=(cmd.object_name, cmd.direction),
                lifted=lifted.get(cmd.object_name, False) if rep.executed else False,
                picked=rep.picked, message=rep.message))
            lifted.pop(cmd.object_name, None)
            tc.demo_ended(t_end)
            t_next = max(t_end, clock.now()) + USER_PAUSE
            now = {n: T[:3, 3].copy() for n, T in perception.objects().items()}
            last_pos = dict(first_pos, **now) if keep_missing else now
        return EpisodeResult(mode, user, seed, names, sv, outcomes, init_msg, timeline)
    finally:
        if own_world:
            world.close()
