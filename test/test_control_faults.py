"""Faults, fed timed events (issue 15): who is alive (health.Liveness), the
supervisor's ``recovering`` and lost demonstrations, and the pick machine
resuming a step interrupted by a dead dependency. No master, no sim."""
import threading

import pytest

from tradedctl.control.adapters import SimClock
from tradedctl.control.pick import TradedControl
from tradedctl.control.ports import Found, Gripper, Plan
from tradedctl.control.supervisor import RECOVERING, Phase, Supervisor
from tradedctl.health import Liveness

from test_control_pick import ON_TABLE, Ports, demo


# -- Liveness -------------------------------------------------------------------
def test_a_refused_ping_is_a_dead_node_at_once_and_a_new_pid_a_restart():
    lv = Liveness(miss_limit=2)
    lv.depend("planner")
    assert lv.down(0.0) == {"planner": "planner node not started yet"}
    lv.answered("planner", 0.5, pid=100)
    assert lv.down(0.6) == {} and lv.restarts() == set()
    lv.refused("planner", 1.0, "connection refused")
    assert lv.down(1.0) == {"planner": "planner node not running (connection refused)"}
    lv.answered("planner", 5.0, pid=200)
    assert lv.down(5.0) == {} and lv.restarts() == {"planner"} and lv.restarts() == set()
    # a restart the pings never saw down: the pid changed
    lv.answered("planner", 6.0, pid=300)
    assert lv.restarts() == {"planner"}


def test_one_unanswered_ping_is_not_yet_a_dead_node():
    lv = Liveness(miss_limit=2)
    lv.answered("intent", 0.0, 1)
    lv.no_answer("intent", 0.3)
    assert lv.down(0.3) == {}
    lv.no_answer("intent", 0.6)
    assert "intent node not answering" in lv.down(0.6)["intent"]       # alive perhaps, but not answering
    lv.answered("intent", 0.9, 1)                    # same pid: it was only slow, no restart
    assert lv.down(0.9) == {} and lv.restarts() == set()


def test_a_silent_topic_names_its_node_only_while_it_is_expected():
    lv = Liveness()
    lv.answered("intent", 0.0, 1)
    lv.watch("/intent", "intent", 1.0, needs="hand present")
    # no hand in view: no intent is expected, nothing is down however long it is silent
    assert lv.down(10.0) == {}
    for k in range(20):                              # the hand comes, intents follow
        lv.tick("hand present", 10.0 + 0.1 * k)
        lv.tick("/intent", 10.0 + 0.1 * k)
    assert lv.down(12.0) == {}
    for k in range(20, 40):                          # the hand keeps coming, intents stop at 11.9
        lv.tick("hand present", 10.0 + 0.1 * k)
        d = lv.down(10.0 + 0.1 * k)
        if 10.0 + 0.1 * k - 11.9 <= 1.0 + 1e-9:
            assert d == {}, k
    assert d["intent"].startswith("intent node not publishing /intent (silent")
    lv.enable("/intent", False)                      # the demonstration is over
    assert lv.down(14.0) == {}


def test_a_restarted_expectation_counts_from_then():
    lv = Liveness()
    lv.answered("particle_tracker", 0.0, 1)
    lv.watch("/particle_tracker/objects_state", "particle_tracker", 3.0)
    lv.tick("/particle_tracker/objects_state", 0.0)
    assert lv.down(2.0) == {}
    lv.enable("/particle_tracker/objects_state", True, restart=True)    # new objects given at 2.0
    assert lv.down(2.0) == {}
    assert lv.down(4.9) == {}                         # 2.9 s since it was given its objects
    assert "not publishing" in lv.down(5.1)["particle_tracker"]
    lv.enable("/particle_tracker/objects_state", False)                # nothing left to track
    assert lv.down(20.0) == {}


# -- Supervisor -------------------------------------------------------------------
def test_recovering_names_the_dead_node_and_does_not_blame_the_hand():
    sv = Supervisor(mode="early", n_picks=1, hand_timeout=1.0)
    sv.demo_started(0.0, "cup", "top")
    sv.intent(0.1, "cup", "top", False)
    sv.health(0.5, {"intent": "intent node not running (connection refused)"})
    assert sv.display_phase == RECOVERING and sv.phase == Phase.DEMONSTRATING
    assert "recovering: intent node not running" in sv.log[-1]
    for k in range(30):                              # 3 s without intent: not 'hand lost'
        sv.intent(0.5 + 0.1 * k, None, None, False, hand_present=False)
    assert sv.phase == Phase.DEMONSTRATING and not any("hand lost" in line for line in sv.log)
    # the demonstration ends while the node is still down: it is lost, asked for again, not failed
    assert sv.demo_ended(4.0) is None
    assert sv.phase == Phase.WAITING and sv.picks == [] and len(sv.interrupted) == 1
    assert "demonstration lost: intent node not running" in sv.interrupted[0].message
    assert sv.display_phase == RECOVERING
    sv.health(6.0, {})
    assert sv.display_phase == "waiting" and "intent back; resuming" in sv.log[-1]
    # the demonstration again, now healthy: planned as usual
    sv.demo_started(7.0, "cup", "top")
    cmd = sv.intent(7.1, "cup", "top", True)
    assert cmd is not None and cmd.pick_index == 0 and sv.summary()["interrupted_demonstrations"] == 1


def test_a_demonstration_with_estimates_after_recovery_is_planned_not_lost():
    sv = Supervisor(mode="late", n_picks=1)
    sv.demo_started(0.0, "cup", "top")
    sv.intent(0.1, "bowl", "right", False)
    sv.health(0.5, {"intent": "intent node not running (connection refused)"})
    sv.health(2.0, {})
    sv.intent(2.5, "cup", "top", False)              # the respawned node's estimate
    cmd = sv.demo_ended(3.0)
    assert (cmd.object_name, cmd.direction) == ("cup", "top") and not sv.interrupted


def test_lost_demonstrations_are_capped_so_that_an_episode_ends():
    sv = Supervisor(mode="late", n_picks=1, max_interruptions=2)
    sv.health(0.0, {"intent": "intent node not running (x)"})
    for k in range(3):
        sv.demo_started(10.0 * k, "cup", "top")
        sv.demo_ended(10.0 * k + 3)
    assert len(sv.interrupted) == 2 and sv.phase == Phase.DONE and sv.picks[0].success is False


def test_without_faults_the_hand_timeout_still_aborts():
    sv = Supervisor(mode="early", n_picks=1, hand_timeout=1.0)
    sv.demo_started(0.0, "cup", "top")
    sv.intent(0.2, None, None, False, hand_present=False)
    sv.intent(1.3, None, None, False, hand_present=False)
    assert "hand lost" in sv.picks[0].message and sv.display_phase == "done"


# -- the pick machine resuming ------------------------------------------------------
class Faults:
    """The Recovery port: a schedule of {node: why} over the clock, and time passing."""

    def __init__(self, clock, schedule):
        self.clock, self.schedule = clock, schedule      # [(t0, t1, node, why)]

    def down(self):
        return {n: w for t0, t1, n, w in self.schedule if t0 <= self.clock.t < t1}

    def wait(self, s):
        self.clock.t += s


class FaultyPorts(Ports):
    """The fake ports, with a planner that fails while it is 'down' and a tracker that
    comes back empty."""

    def __init__(self, *a, faults=None, **kw):
        super().__init__(*a, **kw)
        self.faults = faults

    def plan(self, obj, direction, motion):
        if "planner" in self.faults.down():
            self._enter(f"plan {motion} (dead)", 0.1)
            return Plan(False, "/planner/plan unavailable", 0.0)
        if "particle_tracker" in self.faults.down() or self.tracked == []:
            self._enter(f"plan {motion} (stale)", 0.1)
            return Plan(False, "object poses are stale", 0.0)
        return super().plan(obj, direction, motion)

    def find(self, names):
        if "object_initializer" in self.faults.down():
            self._enter("find (dead)", 0.1)
            return Found({}, "/object_initializer/find_objects unavailable")
        return super().find(names)


def faulty_machine(schedule, **kw):
    lock, clock = threading.Lock(), SimClock()
    ports = FaultyPorts(lock, clock, **kw)
    ports.faults = Faults(clock, schedule)
    tc = TradedControl(Supervisor(mode="early", n_picks=2), ports, ports, ports, clock,
                       lock=lock, recovery=ports.faults, resume_timeout=30.0, fault_grace=1.0)
    ports.sv = tc.sv
    return tc, ports, clock


def test_a_pick_whose_planner_dies_before_the_retrieve_is_finished_after_the_respawn():
    # the grasp plan at 0.4 s; the planner is down from 1.0 s (mid grasp execution) to 8.0 s
    tc, ports, clock = faulty_machine([(1.0, 8.0, "planner", "planner node not running (connection refused)")])
    cmd, t = demo(tc, ports, 0.0)
    clock.t = t
    rep = tc.run_pick(cmd)
    assert rep.picked and rep.faults and not rep.undone
    calls = ports.calls
    assert calls[:5] == ["plan grasp", "open", "execute grasp", "close", "plan retrieve (dead)"]
    assert calls[5:] == ["plan retrieve", "execute retrieve", "open", "find", "track"]
    assert clock.t >= 8.0
    notes = " ".join(tc.sv.picks[0].interruptions)
    assert "planner node not running" in notes and "retrying" in notes


def test_a_restarted_tracker_is_given_its_objects_before_the_plan_is_retried():
    tc, ports, clock = faulty_machine([(0.0, 3.0, "particle_tracker", "particle_tracker node not running (x)")])
    cmd, t = demo(tc, ports, 0.0)
    clock.t = t
    ports.tracked = []                                # it restarted empty
    tc.resync_needed = True
    rep = tc.run_pick(cmd)
    assert rep.picked
    i = ports.calls.index("find")
    assert ports.calls[:i] and all("(stale)" in c for c in ports.calls[:i])    # refused while it was down
    assert ports.calls[i:i + 3] == ["find", "track", "plan grasp"]             # given its objects, then planned
    assert not tc.resync_needed


def test_a_retrieve_that_cannot_be_planned_after_a_fault_is_undone():
    retracts = []
    tc, ports, clock = faulty_machine([(1.0, 100.0, "planner", "planner node not running (x)")])
    ports.retract = lambda: (retracts.append(clock.t), (True, "ok"))[1]
    cmd, t = demo(tc, ports, 0.0)
    clock.t = t
    rep = tc.run_pick(cmd)
    assert rep.undone and not rep.picked and retracts
    assert ports.calls[4] == "plan retrieve (dead)" and ports.calls[5] == "open"     # released, then retracted
    assert "undone" in " ".join(tc.sv.picks[0].interruptions)


def test_a_genuine_plan_failure_is_not_retried():
    tc, ports, clock = faulty_machine([], plan_ok=False)
    cmd, t = demo(tc, ports, 0.0)
    clock.t = t
    rep = tc.run_pick(cmd)
    assert not rep.planned and not rep.faults and ports.calls.count("plan grasp") == 1


def test_dead_lists_only_processes_gone_not_silent_topics():
    lv = Liveness()
    lv.answered("particle_tracker", 0.0, 1)
    lv.watch("/particle_tracker/objects_state", "particle_tracker", 1.0)
    assert lv.down(0.0) == {}                       # expected from now
    assert "not publishing" in lv.down(5.0)["particle_tracker"] and lv.dead() == {}
    lv.refused("particle_tracker", 5.0)
    assert "not running" in lv.dead()["particle_tracker"]


def test_a_plan_failing_while_only_the_initialiser_is_down_is_the_plans_own():
    tc, ports, clock = faulty_machine([(0.0, 100.0, "object_initializer", "object_initializer node not running (x)")],
                                      plan_ok=False)
    tc.needs = {"plan": {"planner", "particle_tracker"}, "find": {"object_initializer"}, "track": {"particle_tracker"}}
    cmd, t = demo(tc, ports, 0.0)
    clock.t = t
    rep = tc.run_pick(cmd)
    assert not rep.planned and ports.calls.count("plan grasp") == 1    # not retried for the initialiser
    assert any("find" in f for f in rep.faults)                        # ... but the find after it waits for it


def test_a_resync_that_sees_nothing_again_and_again_tracks_from_the_last_estimates():
    """The arm over the table hides every remaining object from a restarted tracker's find:
    after resync_patience finds that saw none, they are tracked from their last estimates
    (the fault benchmark's seed-4 episode re-found nothing for 200 s before this)."""
    tc, ports, clock = faulty_machine([])
    tc.remember(["cup", "cube"])
    tc.resync_needed, tc.resync_patience = True, 3
    ports.find = lambda names: (ports.calls.append("find (hidden)"), Found({}, "cup: not detected; cube: not detected"))[1]
    tracked = []
    ports.track = lambda names: (tracked.append(list(names)), "")[1]
    assert [tc.resync() for _ in range(3)] == [False, False, True]
    assert len(tracked) == 1 and {"cube", "cup"} <= set(tracked[0]) and not tc.resync_needed
