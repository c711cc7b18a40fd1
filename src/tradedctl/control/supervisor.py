"""The traded-control supervisor: the Early / Late state machine (paper,
"Traded Control" and "Evaluation of Control Modes").

Pure logic, no ROS and no clock of its own: a driver (the ``traded_control``
node, or the in-process experiment) feeds it events stamped with its time
and carries out the commands it returns. An episode is ``n_picks``
demonstrations; each demonstration is one pick attempt:

``WAITING`` --demo_started--> ``DEMONSTRATING``
  Early: the first intent with ``goal_identified`` -> command ``plan``
  Late:  ``demo_ended`` -> command ``plan`` with the last prediction
  (Early falls back to the Late rule when the goal was never identified).
``PLANNING`` --plan_finished(ok)--> ``EXECUTING`` (grasp, then retrieve, run by
the driver) --execution_finished--> the pick is over once the robot is done
and the demonstration has ended; then ``WAITING`` for the next one, or
``DONE`` after the last pick.

A wrong prediction is executed as predicted and counted. A failed plan moves
nothing; the pick is counted as failed and the supervisor goes back to
waiting. A hand that disappears for ``hand_timeout`` seconds before a goal
was decided aborts the pick (counted as failed).

Faults (issue 15): the driver reports which dependencies are down
(``health(t, {node: why})``, from ``tradedctl.health.Liveness``). While any
is, ``display_phase`` is ``recovering`` and the log names them truthfully;
the hand-lost timer is suspended (no intent is then no evidence about the
hand). A demonstration during which a dependency went down, and that ended
with no prediction made since, is *lost*, not failed: the pick is set aside
in ``interrupted`` (with why) and the supervisor waits for the demonstration
again, up to ``max_interruptions`` times an episode (then it counts as a
failed pick, so that an episode always ends). Picks interrupted after the
goal was decided are resumed by the pick machine (``control/pick.py``),
which notes what it did with ``note``.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field, asdict
from typing import Dict, List, Optional


class Mode(str, enum.Enum):
    EARLY = "early"
    LATE = "late"


class Phase(str, enum.Enum):
    WAITING = "waiting"
    DEMONSTRATING = "demonstrating"
    PLANNING = "planning"
    EXECUTING = "executing"
    DONE = "done"


#: The phase shown while a dependency is down (never a state of the machine itself).
RECOVERING = "recovering"


@dataclass
class PlanCommand:
    """Plan (and execute) a grasp of ``object_name`` from ``direction``."""
    object_name: str
    direction: str
    pick_index: int


@dataclass
class Pick:
    index: int
    demo_start: float
    true_object: Optional[str] = None
    true_direction: Optional[str] = None
    demo_end: Optional[float] = None
    goal_time: Optional[float] = None       # when the goal was decided
    goal_identified: bool = False           # decided by the goal rule (else: last prediction)
    object_name: Optional[str] = None       # decided goal
    direction: Optional[str] = None
    plan_start: Optional[float] = None
    plan_end: Optional[float] = None
    exec_start: Optional[float] = None
    exec_end: Optional[float] = None
    success: Optional[bool] = None
    message: str = ""
    interruptions: List[str] = field(default_factory=list)   # faults during this pick and what was done

    @property
    def end(self) -> Optional[float]:
        """When the pick is over: robot done and demonstration ended."""
        ends = [t for t in (self.demo_end, self.exec_end if self.exec_end is not None else self.plan_end)
                if t is not None]
        return max(ends) if ends else None

    @property
    def until_execution(self) -> Optional[float]:
        """Demonstration start -> robot execution start (paper: time until execution)."""
        return None if self.exec_start is None else self.exec_start - self.demo_start

    @property
    def object_correct(self) -> Optional[bool]:
        return None if self.true_object is None or self.object_name is None else \
            self.object_name == self.true_object

    @property
    def direction_correct(self) -> Optional[bool]:
        return None if self.true_direction is None or self.direction is None else \
            self.direction == self.true_direction


@dataclass
class Supervisor:
    mode: Mode = Mode.EARLY
    n_picks: int = 3
    hand_timeout: float = 1.0
    phase: Phase = Phase.WAITING
    picks: List[Pick] = field(default_factory=list)
    log: List[str] = field(default_factory=list)
    max_interruptions: int = 5
    down: Dict[str, str] = field(default_factory=dict)
    interrupted: List[Pick] = field(default_factory=list)
    _last_pred: Optional[tuple] = None
    _hand_lost_since: Optional[float] = None
    _demo_faulted: bool = False

    def __post_init__(self):
        self.mode = Mode(self.mode)

    # -- helpers -------------------------------------------------------------
    @property
    def current(self) -> Optional[Pick]:
        return self.picks[-1] if self.picks and self.phase not in (Phase.WAITING, Phase.DONE) else None

    def _say(self, t: float, text: str):
        self.log.append(f"[{t:8.3f}] {text}")

    def note(self, t: float, text: str):
        """A line for the log (and the status message), e.g. what a resumed pick did."""
        if self.picks and self.phase not in (Phase.WAITING, Phase.DONE):
            self.picks[-1].interruptions.append(f"[{t:.3f}] {text}")
        self._say(t, text)

    @property
    def display_phase(self) -> str:
        """The phase to show: ``recovering`` while a dependency is down (until the episode is done)."""
        return RECOVERING if self.down and self.phase != Phase.DONE else self.phase.value

    def _decide(self, t: float, identified: bool) -> Optional[PlanCommand]:
        p = self.picks[-1]
        if self._last_pred is None:
            self._fail(t, "demonstration ended with no prediction")
            return None
        p.object_name, p.direction = self._last_pred
        p.goal_time, p.goal_identified = t, identified
        p.plan_start = t
        self.phase = Phase.PLANNING
        self._say(t, f"pick {p.index}: goal {p.object_name}/{p.direction} "
                     f"({'identified' if identified else 'last prediction'}), planning")
        return PlanCommand(p.object_name, p.direction, p.index)

    def _fail(self, t: float, why: str):
        p = self.picks[-1]
        p.success, p.message = False, why
        if p.demo_end is None:
            p.demo_end = t
        self._say(t, f"pick {p.index} failed: {why}")
        self._maybe_finish_pick(t, force=True)

    def _maybe_finish_pick(self, t: float, force: bool = False):
        p = self.picks[-1]
        robot_done = force or p.exec_end is not None
        if robot_done and p.demo_end is not None:
            if p.success is None:
                p.success = True
            self.phase = Phase.DONE if len(self.picks) >= self.n_picks else Phase.WAITING
            self._say(t, f"pick {p.index} over ({'ok' if p.success else 'failed'}); "
                         f"{'episode done' if self.phase == Phase.DONE else 'waiting for the user'}")

    # -- events --------------------------------------------------------------
    def health(self, t: float, down: Dict[str, str]):
        """The dependencies down now ({node: why}; empty: all up)."""
        down = dict(down)
        gone = sorted(set(down) - set(self.down))
        back = sorted(set(self.down) - set(down))
        for n in gone:
            self._say(t, f"recovering: {down[n]}")
        if gone and self.phase == Phase.DEMONSTRATING:
            self._demo_faulted, self._last_pred = True, None    # estimates from before the fault are not used
        if back:
            self._say(t, f"{', '.join(back)} back" + (f"; still down: {', '.join(sorted(down))}" if down
                                                     else "; resuming"))
        self.down = down
        if not down:
            self._hand_lost_since = None

    def demo_started(self, t: float, true_object: str = None, true_direction: str = None):
        if self.phase != Phase.WAITING:
            self._say(t, f"demonstration start ignored in phase {self.phase.value}")
            return
        self.picks.append(Pick(len(self.picks), t, true_object, true_direction))
        self.phase, self._last_pred, self._hand_lost_since = Phase.DEMONSTRATING, None, None
        self._demo_faulted = bool(self.down)
        self._say(t, f"pick {len(self.picks) - 1}: demonstration started")

    def intent(self, t: float, object_name: str, direction: str, goal_identified: bool,
               hand_present: bool = True) -> Optional[PlanCommand]:
        if self.phase != Phase.DEMONSTRATING:
            return None
        if not hand_present:
            if self.down:           # no intent while a dependency is down says nothing about the hand
                self._hand_lost_since = None
                return None
            self._hand_lost_since = self._hand_lost_since if self._hand_lost_since is not None else t
            if t - self._hand_lost_since >= self.hand_timeout:
                self._fail(t, f"hand lost for {self.hand_timeout:.1f} s before a goal was decided")
            return None
        self._hand_lost_since = None
        self._last_pred = (object_name, direction)
        if self.mode == Mode.EARLY and goal_identified:
            return self._decide(t, True)
        return None

    def demo_ended(self, t: float) -> Optional[PlanCommand]:
        if not self.picks or self.phase in (Phase.WAITING, Phase.DONE):
            return None
        p = self.picks[-1]
        if p.demo_end is None:
            p.demo_end = t
            self._say(t, f"pick {p.index}: demonstration ended")
        if self.phase == Phase.DEMONSTRATING:
            if self._demo_faulted and self._last_pred is None and len(self.interrupted) < self.max_interruptions:
                why = "; ".join(self.down.values()) or "a dependency was down during it"
                p.success, p.message = False, f"demonstration lost: {why}"
                self.interrupted.append(self.picks.pop())
                self.phase = Phase.WAITING
                self._say(t, f"pick {p.index}: demonstration ended, but lost ({why}); waiting for it again")
                return None
            return self._decide(t, False)
        self._maybe_finish_pick(t)
        return None

    def plan_finished(self, t: float, success: bool, message: str = ""):
        if self.phase != Phase.PLANNING:
            return
        p = self.picks[-1]
        p.plan_end = t
        if not success:
            self._fail(t, f"planning failed: {message}; robot not moved")
            return
        p.exec_start = t
        self.phase = Phase.EXECUTING
        self._say(t, f"pick {p.index}: plan ok, executing")

    def execution_finished(self, t: float, success: bool, message: str = ""):
        if self.phase != Phase.EXECUTING:
            return
        p = self.picks[-1]
        p.exec_end = t
        if not success:
            p.success, p.message = False, f"execution failed: {message}"
            self._say(t, f"pick {p.index}: {p.message}")
        else:
            self._say(t, f"pick {p.index}: executed")
        self._maybe_finish_pick(t)

    # -- reporting -----------------------------------------------------------
    def status(self) -> dict:
        p = self.picks[-1] if self.picks else None
        return {"mode": self.mode.value, "phase": self.phase.value, "picks": len(self.picks),
                "n_picks": self.n_picks, "current": asdict(p) if p else None,
                "last": self.log[-1] if self.log else ""}

    def summary(self) -> dict:
        """Per-episode figures of the paper's Table III."""
        done = [p for p in self.picks if p.end is not None]
        start = self.picks[0].demo_start if self.picks else 0.0
        objs = [p.object_correct for p in self.picks if p.object_correct is not None]
        dirs = [p.direction_correct for p in self.picks if p.direction_correct is not None]
        return {
            "until_execution": sum(p.until_execution or 0.0 for p in self.picks),
            "duration": (max(p.end for p in done) - start) if done else 0.0,
            "object_accuracy": sum(objs) / len(objs) if objs else float("nan"),
            "direction_accuracy": sum(dirs) / len(dirs) if dirs else float("nan"),
            "picks": len(self.picks), "failed": sum(1 for p in self.picks if p.success is False),
            "interrupted_demonstrations": len(self.interrupted),
            "resumed_picks": sum(1 for p in self.picks if p.interruptions),
        }
