"""The pick pipeline, in one place: decide -> plan the grasp -> execute ->
plan the retrieve -> execute -> release -> find the remaining objects again ->
track them on.

:class:`TradedControl` holds the Early / Late :class:`Supervisor` and runs
each decided pick through four ports (``control/ports.py``): perception,
intent (estimates pushed in with :meth:`TradedControl.intent`), planner and
robot. The goal rule is the intent side's (``intent.goal``, run by the
intent node or the in-process predictor, configured in config/intent.yaml):
the machine acts on an estimate's ``goal_identified``, restricted to the
objects it has not picked (:func:`restrict`).
The ``traded_control`` node (ROS adapters) and the in-process experiment
(library adapters) drive this same machine, so Table III measured either way
measures the same thing.

What is left on the table is decided from perception and the robot's own
word, never from ground truth: a pick succeeded when the grasp and the
retrieve were executed, the gripper closed on something (where the robot can
tell), and the object is not found on the table again after the release.

Threads: the events (``demo_started``, ``intent``, ``demo_ended``,
``hand_absent``) and :meth:`run_pick` take ``lock`` only around supervisor
updates; no port is called while it is held, so callbacks that need the lock
(intent, status) keep running while the robot moves or perception works.
Supervisor events of a pick are stamped with the clock when the step happened;
the pick's last event (plan failed, or execution finished) is delivered once
the objects are perceived again, so the supervisor waits for the next
demonstration only when the system is ready for it.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from tradedctl.control.ports import Clock, IntentEstimate, Perception, Plan, Planner, Robot
from tradedctl.control.supervisor import Phase, PlanCommand, Supervisor
from tradedctl.scene.workspace import TABLE_CENTER, TABLE_SIZE, TABLE_TOP_Z

#: A found object is on the table when its origin lies over the table top (this
#: margin around it) and no higher than ``ON_TABLE_HEIGHT`` above it.
ON_TABLE_MARGIN = 0.05
ON_TABLE_HEIGHT = 0.30


def on_table(T_base_obj) -> bool:
    """Is this perceived pose on the table top (not in the gripper, not on the floor)?"""
    p = np.asarray(T_base_obj, dtype=float)[:3, 3]
    half = TABLE_SIZE[:2] / 2 + ON_TABLE_MARGIN
    return bool(np.all(np.abs(p[:2] - TABLE_CENTER[:2]) <= half)
                and TABLE_TOP_Z - ON_TABLE_MARGIN <= p[2] <= TABLE_TOP_Z + ON_TABLE_HEIGHT)


def restrict(est: IntentEstimate, picked) -> tuple:
    """(object, direction, goal identified) of an estimate, over the objects not
    in ``picked``: a goal on a picked object is not identified, and the
    prediction is then the most probable object left. ValueError for
    mismatched lists, an unknown predicted name, or no object left."""
    names, po = list(est.object_names), np.asarray(est.object_probabilities, dtype=float)
    if len(names) != len(po) or len(est.directions) != len(est.direction_probabilities) or not len(po):
        raise ValueError("intent lists of names and probabilities differ in length")
    if est.object_name not in names or est.direction not in est.directions:
        raise ValueError(f"predicted goal {est.object_name}/{est.direction} is not among the intent's lists")
    if est.object_name not in picked:
        return est.object_name, est.direction, bool(est.goal_identified)
    left = [i for i, n in enumerate(names) if n not in picked]
    if not left:
        raise ValueError(f"every object of the intent ({names}) was already picked")
    return names[max(left, key=lambda i: po[i])], est.direction, False


@dataclass
class PickReport:
    """What one pick did, step by step (the supervisor's Pick has the times)."""
    object_name: str
    direction: str
    planned: bool = False          # the grasp plan succeeded
    executed: bool = False         # grasp and retrieve executed
    holding: Optional[bool] = None  # the gripper closed on something (None: cannot tell)
    refound_on_table: bool = False  # found on the table again after the release
    picked: bool = False
    message: str = ""


class TradedControl:
    """One episode's traded control: events in, picks out (module docstring)."""

    def __init__(self, supervisor: Supervisor, perception: Perception,
                 planner: Planner, robot: Robot, clock: Clock, lock=None,
                 log: Callable[[str], None] = lambda s: None,
                 score: Callable[[str], None] = None):
        self.sv = supervisor
        self.picked = set()         # objects this episode has picked (the robot's verdict)
        self.perception = perception
        self.planner = planner
        self.robot = robot
        self.clock = clock
        self.lock = lock if lock is not None else contextlib.nullcontext()
        self.log = log
        self.score = score          # called with the object after the retrieve, before release (scoring only)
        self.stage = ""             # the pick's current step, for the status
        self.reports = []

    # -- decide (events from the user and the intent port) --------------------
    def demo_started(self, t: float, true_object: str = None, true_direction: str = None):
        with self.lock:
            self.sv.demo_started(t, true_object, true_direction)

    def intent(self, t: float, est: Optional[IntentEstimate]) -> Optional[PlanCommand]:
        """One intent estimate (None: no hand in this frame). ValueError for a
        malformed estimate (the state is then unchanged)."""
        with self.lock:
            if self.sv.phase != Phase.DEMONSTRATING:
                return None
            if est is None:
                return self.sv.intent(t, None, None, False, hand_present=False)
            obj, d, ok = restrict(est, self.picked)
            return self.sv.intent(t, obj, d, ok)

    def hand_absent(self, since: float, t: float):
        """No intent from ``since`` to ``t`` (a driver's watchdog): the hand is gone."""
        with self.lock:
            if self.sv.phase == Phase.DEMONSTRATING:
                self.sv.intent(since, None, None, False, hand_present=False)
                self.sv.intent(t, None, None, False, hand_present=False)

    def demo_ended(self, t: float) -> Optional[PlanCommand]:
        with self.lock:
            return self.sv.demo_ended(t)

    # -- the pick ------------------------------------------------------------
    def run_pick(self, cmd: PlanCommand) -> PickReport:
        """Plan and execute grasp and retrieve, release, re-perceive; feeds the
        supervisor. Call without holding ``lock``."""
        rep = PickReport(cmd.object_name, cmd.direction)
        self.reports.append(rep)
        obj, d = cmd.object_name, cmd.direction
        self.stage = "planning the grasp"
        plan = self.planner.plan(obj, d, "grasp")
        t = self.clock.now()
        if not plan.success:
            rep.message = f"grasp plan failed: {plan.message}"
            self.log(f"pick {cmd.pick_index}: {rep.message}; finding the objects again")
            self._reperceive(rep)            # perhaps planned on a bad estimate
            with self.lock:
                self.sv.plan_finished(t, False, plan.message)
            self.stage = ""
            return rep
        rep.planned = True
        with self.lock:
            self.sv.plan_finished(t, True)
        ok, msg = self._execute_grasp(plan, rep)
        if ok and rep.holding is False:       # a retrieve needs a held object: do not carry nothing away
            ok, msg = False, "nothing grasped; retrieve not run"
        if ok:
            self.stage = "planning the retrieve"
            ret = self.planner.plan(obj, d, "retrieve")
            ok, msg = ret.success, f"retrieve plan failed: {ret.message}"
            if ok:
                self.stage = "retrieving"
                ok, msg = self.robot.execute(ret)
                msg = "" if ok else f"retrieve execution failed: {msg}"
        rep.executed = ok
        if self.score is not None:
            self.score(obj)
        self.stage = "releasing"
        g = self.robot.gripper(False)            # hand the object over at the drop-off
        if not g.ok:
            self.log(f"pick {cmd.pick_index}: opening the gripper failed: {g.message}")
        t_done = self.clock.now()
        self._reperceive(rep)
        rep.picked = rep.executed and rep.holding is not False and not rep.refound_on_table
        if rep.executed and not rep.picked:
            msg = ("nothing grasped" if rep.holding is False else "the object is still on the table")
        rep.message = msg
        if rep.picked:
            with self.lock:
                self.picked.add(obj)
        with self.lock:
            self.sv.execution_finished(t_done, rep.picked, msg)
        self.stage = ""
        return rep

    def _execute_grasp(self, plan: Plan, rep: PickReport):
        self.stage = "executing the grasp"
        g = self.robot.gripper(False)
        if not g.ok:
            return False, f"opening the gripper failed: {g.message}"
        ok, msg = self.robot.execute(plan)
        if not ok:
            return False, f"grasp execution failed: {msg}"
        g = self.robot.gripper(True)
        rep.holding = g.holding
        if not g.ok:
            return False, f"closing the gripper failed: {g.message}"
        return True, ""

    def _reperceive(self, rep: PickReport):
        """Find the objects still believed on the table (the arm has moved over
        them and may have pushed one; or the plan failed, perhaps on a bad
        estimate) and track them on. The pick's object is among them: found on
        the table again, it was not picked."""
        self.stage = "finding the objects again"
        names = sorted(n for n in self.perception.objects() if n not in self.picked)
        if not names:
            return
        found = self.perception.find(names)
        if found.message:
            self.log(f"find: {found.message}")
        rep.refound_on_table = rep.object_name in found.poses and on_table(found.poses[rep.object_name])
        gone = rep.executed and rep.holding is not False and not rep.refound_on_table
        rest = [n for n in names if not (gone and n == rep.object_name)]
        self.stage = "tracking"
        err = self.perception.track(rest)
        if err:
            self.log(f"re-tracking failed: {err}")
