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

A grasp that carries nothing away (the gripper closed on nothing, or no
retrieve could be planned) releases and backs out along its own trajectory,
reversed (``Robot.back_out``, where the port has one), before the objects are
found again: an arm left over the table hides them from the camera.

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

Faults (issue 15), with a ``recovery`` port (``control/ports.Recovery``: which
dependencies are down now, and a way to let time pass): a step (plan, find,
track) that fails while a dependency it needs is down, or with one going
down within ``fault_grace`` s of the failure, is not a failed pick. The
machine notes it, waits up to ``resume_timeout`` s for the dependency to come
back, gives a restarted tracker its objects again (:meth:`resync`: find the
objects still on the table, track them; after ``resync_patience`` finds that
saw none of them, from their last estimates) and retries the step, up to
``max_resumes`` times a step; so a pick interrupted while planning or
executing is finished. Where it cannot be finished (the retrieve cannot be
planned once the planner is back), it is undone safely: the gripper is
opened, the arm retracted to a known pose (``Robot.retract``, where the
robot port has one), and the objects perceived again. Without the port
(the in-process experiment) a failed step fails the pick, as before.
"""
from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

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
    faults: List[str] = field(default_factory=list)   # steps interrupted by a dead dependency
    undone: bool = False           # could not be finished: gripper opened, arm retracted


class TradedControl:
    """One episode's traded control: events in, picks out (module docstring)."""

    def __init__(self, supervisor: Supervisor, perception: Perception,
                 planner: Planner, robot: Robot, clock: Clock, lock=None,
                 log: Callable[[str], None] = lambda s: None,
                 score: Callable[[str], None] = None, recovery=None, resume_timeout: float = 120.0,
                 fault_grace: float = 2.0, max_resumes: int = 3, not_needed=("intent", "hand_replay"),
                 needs: Optional[Dict[str, set]] = None, resync_patience: int = 5):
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
        self.recovery = recovery
        self.resume_timeout, self.fault_grace, self.max_resumes = float(resume_timeout), float(fault_grace), \
            int(max_resumes)
        self.not_needed = set(not_needed)      # dependencies a pick does not need (intent: the goal is decided)
        #: the dependencies each kind of step needs ({"plan": {...}, "find": {...}, "track": {...}});
        #: a failure while only others are down is the step's own (None: every dependency counts)
        self.needs = needs
        self.known = set()          # every object perceived in this episode (what a restarted tracker is given)
        self.resync_needed = False  # the tracker restarted (empty): find and track the remaining objects
        #: finds in a row that saw none of the objects before a resync tracks them all from
        #: their last estimates
        self.resync_patience = int(resync_patience)
        self._resync_misses = 0
        self.busy = False           # a pick is running (its worker resyncs; else the driver calls resync)
        self._perceiving = threading.RLock()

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
        self.busy = True
        try:
            return self._run_pick(cmd)
        finally:
            self.busy = False

    def _run_pick(self, cmd: PlanCommand) -> PickReport:
        rep = PickReport(cmd.object_name, cmd.direction)
        self.reports.append(rep)
        obj, d = cmd.object_name, cmd.direction
        self.remember(self.perception.objects())
        self.stage = "planning the grasp"
        plan = self._step(rep, "grasp plan", lambda: self.planner.plan(obj, d, "grasp"),
                          lambda r: (r.success, r.message))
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
        at_grasp = ok                         # the arm stands at the grasp pose, over the table
        if ok and rep.holding is False:       # a retrieve needs a held object: do not carry nothing away
            ok, msg = False, "nothing grasped; retrieve not run"
        if ok:
            self.stage = "planning the retrieve"
            ret = self._step(rep, "retrieve plan", lambda: self.planner.plan(obj, d, "retrieve"),
                             lambda r: (r.success, r.message))
            ok, msg = ret.success, f"retrieve plan failed: {ret.message}"
            if not ok and rep.faults:
                self._undo(cmd, rep)
            if ok:
                self.stage = "retrieving"
                ok, msg = self.robot.execute(ret)
                msg = "" if ok else f"retrieve execution failed: {msg}"
                at_grasp = False
        rep.executed = ok
        if self.score is not None:
            self.score(obj)
        self.stage = "releasing"
        g = self.robot.gripper(False)            # hand the object over at the drop-off
        if not g.ok:
            self.log(f"pick {cmd.pick_index}: opening the gripper failed: {g.message}")
        if at_grasp and not rep.undone:
            self._back_out(cmd, plan)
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

    # -- faults ----------------------------------------------------------------
    def remember(self, names):
        """Objects perceived (names): a restarted tracker is given those not picked."""
        self.known.update(names)

    def _note(self, text: str):
        self.log(text)
        with self.lock:
            self.sv.note(self.clock.now(), text)

    def _needed_down(self) -> Dict[str, str]:
        if self.recovery is None:
            return {}
        return {n: why for n, why in self.recovery.down().items() if n not in self.not_needed}

    def _needed_dead(self) -> Dict[str, str]:
        """Needed dependencies whose process is gone (a silent but living tracker is not: a
        resync is what makes it publish again)."""
        if self.recovery is None:
            return {}
        dead = getattr(self.recovery, "dead", self.recovery.down)
        return {n: why for n, why in dead().items() if n not in self.not_needed}

    def _fault(self, kind: str = "") -> Optional[str]:
        """Why the step that just failed failed for a dead dependency it needs (None: it did not)."""
        if self.recovery is None:
            return None
        deadline = self.clock.now() + self.fault_grace
        need = self.needs.get(kind) if self.needs and kind else None
        while True:
            down = {n: w for n, w in self._needed_down().items() if need is None or n in need}
            if down:
                return "; ".join(down[n] for n in sorted(down))
            if self.resync_needed:
                return "the tracker restarted (empty)"
            if self.clock.now() >= deadline:
                return None
            self.recovery.wait(0.2)

    def _await_recovery(self) -> bool:
        """Until every dependency a pick needs is up again (and a restarted tracker is given
        its objects), at most ``resume_timeout`` s."""
        deadline = self.clock.now() + self.resume_timeout
        while True:
            if self.resync_needed:
                if not self._needed_dead() and self.resync():
                    continue
            elif not self._needed_down():
                return True
            if self.clock.now() >= deadline:
                return False
            self.recovery.wait(0.2)

    def _step(self, rep: PickReport, label: str, fn, judge):
        """``fn()``, retried after a dead dependency came back (module docstring).
        ``judge(result) -> (ok, message)``."""
        stage = self.stage
        r = None
        for attempt in range(self.max_resumes + 1):
            if self.resync_needed and self.recovery is not None and not self._needed_dead():
                rep.faults.append(f"{label}: the tracker restarted; given its objects first")
                self.resync()
            self.stage = stage
            r = fn()
            ok, msg = judge(r)
            if ok or attempt == self.max_resumes:
                return r
            why = self._fault(label.split()[-1])
            if why is None:
                return r
            rep.faults.append(f"{label}: {why}")
            self.stage = f"recovering ({label} interrupted)"
            self._note(f"{label} failed ({msg}) while {why}: waiting for it to come back")
            if not self._await_recovery():
                self._note(f"{label}: not back within {self.resume_timeout:.0f} s; giving up")
                return r
            self._note(f"{label}: dependencies back, retrying")
        return r

    def resync(self) -> bool:
        """Give a restarted (empty) tracker the objects still on the table: find them, track
        them (those it does not find from their last estimates: the held object is hard to
        detect in the gripper). True when tracking was restarted."""
        with self._perceiving:
            if not self.resync_needed:          # done meanwhile (by the pick or the driver)
                return True
            names = sorted((self.known | set(self.perception.objects())) - self.picked)
            if not names:
                self.resync_needed = False
                return True
            stage, self.stage = self.stage, "re-finding the objects for the restarted tracker"
            found = self.perception.find(names)
            got = [n for n in names if n in found.poses]
            if not got:
                self._resync_misses += 1
                if self._resync_misses < self.resync_patience:
                    self.log(f"resync: nothing found ({found.message}); will retry")
                    self.stage = stage
                    return False
                # nothing seen again and again (the arm over the table hides them, or the camera
                # is blocked): track them all from their last estimates; the tracker flags the
                # ones the depth does not support, and the initializer re-finds those once visible
                self.log(f"resync: nothing found {self._resync_misses} times ({found.message}); "
                         f"tracking {', '.join(names)} from their last estimates")
            # the ones not found (e.g. the object in the gripper, hard to detect there) from
            # their last estimates, where there are any
            tracked = names
            err = self.perception.track(names) if len(got) < len(names) else "not tried"
            if err and not got:
                self.log(f"resync: tracking from the last estimates failed: {err}; will retry")
                self.stage = stage
                return False
            if err:
                tracked = got
                err = self.perception.track(got)
            self.stage = stage
            if err:
                self.log(f"resync: re-tracking failed: {err}; will retry")
                return False
            self.resync_needed = False
            self._resync_misses = 0
            wait = getattr(self.perception, "wait_ready", None)
            if wait is not None:
                wait(10.0)
            self._note(f"tracker given its objects again: {', '.join(tracked)}"
                       + (f" ({', '.join(n for n in tracked if n not in got)} from the last estimate: "
                          f"{found.message})" if len(got) < len(tracked) else ""))
            return True

    def _back_out(self, cmd: PlanCommand, plan: Plan):
        """The grasp ended with nothing to carry away (nothing grasped, or no retrieve): the
        arm would stay over the table, hiding the objects from the camera for the finds that
        follow. Back out the way it came (the grasp trajectory reversed: collision-free as it
        came in), the gripper already open."""
        back = getattr(self.robot, "back_out", None)
        if back is None:
            return
        self.stage = "backing out"
        ok, m = back(plan)
        self.log(f"pick {cmd.pick_index}: backed out along the grasp path" if ok
                 else f"pick {cmd.pick_index}: backing out failed: {m}")

    def _undo(self, cmd: PlanCommand, rep: PickReport):
        """A pick that cannot be finished after a fault: open the gripper, retract to a known pose."""
        rep.undone = True
        self.stage = "undoing the pick"
        g = self.robot.gripper(False)
        retract = getattr(self.robot, "retract", None)
        ok, m = retract() if retract is not None else (False, "the robot port has no retract")
        self._note(f"pick {cmd.pick_index} undone: gripper {'opened' if g.ok else 'not opened: ' + g.message}, "
                   f"arm {'retracted' if ok else 'not retracted: ' + m}")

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
        with self._perceiving:
            self._reperceive_locked(rep)

    def _reperceive_locked(self, rep: PickReport):
        objs = self.perception.objects()
        self.remember(objs)
        names = sorted(n for n in (set(objs) | (self.known if self.recovery is not None else set()))
                       if n not in self.picked)
        if not names:
            return
        found = self._step(rep, "find", lambda: self.perception.find(names),
                           lambda f: (bool(f.poses) or not f.message, f.message))
        if found.message:
            self.log(f"find: {found.message}")
        rep.refound_on_table = rep.object_name in found.poses and on_table(found.poses[rep.object_name])
        gone = rep.executed and rep.holding is not False and not rep.refound_on_table
        rest = [n for n in names if not (gone and n == rep.object_name)]
        self.stage = "tracking"
        err = self._step(rep, "track", lambda: self.perception.track(rest), lambda e: (not e, e))
        if not err:
            self.resync_needed = False      # the tracker has its objects
        if err:
            self.log(f"re-tracking failed: {err}")
