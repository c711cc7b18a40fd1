"""The pick machine (control/pick.py) on fake ports, fed timed events: no
master, no sim. Each fake port checks that the machine's lock is free when it
is called and advances the clock by what the step costs."""
import threading

import numpy as np
import pytest

from tradedctl.control.adapters import SimClock
from tradedctl.control.pick import TradedControl, on_table, restrict
from tradedctl.control.ports import Found, Gripper, IntentEstimate, Plan
from tradedctl.control.supervisor import Phase, Supervisor
from tradedctl.geometry import make_pose
from tradedctl.intent.goal import GoalRule

ON_TABLE = {"cup": make_pose(t=(0.6, -0.3, -0.14)), "cube": make_pose(t=(0.65, -0.1, -0.13)),
            "bowl": make_pose(t=(0.6, -0.5, -0.14))}


class Ports:
    """Perception, planner and robot in one fake; ``calls`` is the order of port calls."""

    def __init__(self, lock, clock, plan_ok=True, holding=True, stays_on_table=False):
        self.lock, self.clock = lock, clock
        self.poses = dict(ON_TABLE)
        self.plan_ok, self.holding, self.stays = plan_ok, holding, stays_on_table
        self.calls, self.phases, self.tracked = [], [], None
        self.sv = None
        self.held = None

    def _enter(self, what, cost=0.0):
        assert self.lock.acquire(blocking=False), f"{what} called with the lock held"
        self.lock.release()
        self.calls.append(what)
        self.phases.append(self.sv.phase if self.sv else None)
        self.clock.t += cost

    # perception
    def objects(self):
        return dict(self.poses)

    def find(self, names):
        self._enter("find", 1.0)
        return Found({n: T for n, T in self.poses.items() if n in names}, "")

    def track(self, names):
        self._enter("track")
        self.tracked = list(names)
        self.poses = {n: self.poses[n] for n in names}
        return ""

    # planner
    def plan(self, obj, direction, motion):
        self._enter(f"plan {motion}", 0.25)
        if not self.plan_ok:
            return Plan(False, "no collision-free IK solution", 0.25)
        return Plan(True, "", 0.25, trajectory=motion, duration=3.0)

    # robot
    def execute(self, plan):
        self._enter(f"execute {plan.trajectory}", plan.duration)
        if plan.trajectory == "retrieve" and self.held and not self.stays:
            self.poses.pop(self.held, None)       # carried away: the next find will not see it
        return True, "done"

    def back_out(self, plan):
        self._enter(f"back out {plan.trajectory}", plan.duration)
        return True, "done"

    def gripper(self, closed):
        self._enter("close" if closed else "open", 0.5)
        if closed and self.holding:
            self.held = self.target
        return Gripper(True, "ok", self.holding if closed else None)


def machine(mode="early", **kw):
    lock, clock = threading.Lock(), SimClock()
    ports = Ports(lock, clock, **kw)
    tc = TradedControl(Supervisor(mode=mode, n_picks=2), ports, ports, ports, clock, lock=lock)
    ports.sv = tc.sv
    return tc, ports, clock


def est(obj="cup", direction="top", identified=False):
    names = ("cup", "cube", "bowl")
    return IntentEstimate(names, tuple(0.8 if n == obj else 0.1 for n in names), ("top", "right"),
                          (0.9, 0.1) if direction == "top" else (0.1, 0.9), obj, direction, identified)


def demo(tc, ports, t0, obj="cup", direction="top", frames=10, dt=0.1):
    """Start, then intents at 1/dt Hz, their goal_identified from the intent side's
    goal rule (the paper's, t = 3 after k = 2, as the intent node runs it);
    returns (command, time) of the first decision."""
    ports.target = obj
    rule = GoalRule(3, 2)
    tc.demo_started(t0, obj, direction)
    for i in range(frames):
        cmd = tc.intent(t0 + i * dt, est(obj, direction, rule.update((obj, direction))))
        if cmd is not None:
            return cmd, t0 + i * dt
    return None, None


def test_a_pick_runs_the_ports_in_order_and_removes_what_perception_no_longer_sees():
    tc, ports, clock = machine()
    cmd, t_dec = demo(tc, ports, 0.0)
    assert cmd.object_name == "cup" and t_dec == pytest.approx(0.4)   # k = 2 ignored, then t = 3
    clock.t = t_dec
    rep = tc.run_pick(cmd)
    assert ports.calls == ["plan grasp", "open", "execute grasp", "close", "plan retrieve", "execute retrieve",
                           "open", "find", "track"]
    assert rep.picked and rep.executed and rep.holding and not rep.refound_on_table
    assert tc.picked == {"cup"} and ports.tracked == ["bowl", "cube"]
    p = tc.sv.picks[0]
    assert p.plan_end == pytest.approx(0.4 + 0.25) and p.exec_start == p.plan_end
    # grasp 0.5 + 3 + 0.5, retrieve plan 0.25 + 3, release 0.5; the find after the robot is done
    assert p.exec_end == pytest.approx(0.65 + 7.75)
    # the supervisor is told the pick's end only once the objects are perceived again
    assert ports.phases[-2:] == [Phase.EXECUTING, Phase.EXECUTING]
    assert tc.sv.phase == Phase.EXECUTING            # the demonstration has not ended yet
    tc.demo_ended(2.0)
    assert tc.sv.phase == Phase.WAITING and p.success
    # the next goal is among the objects left: a goal on the picked cup is not acted on,
    # and the demonstration's end plans the most probable object left (Late's rule)
    cmd, _ = demo(tc, ports, 10.0, obj="cup")
    assert cmd is None and tc.sv.phase == Phase.DEMONSTRATING
    cmd = tc.demo_ended(11.0)
    assert cmd.object_name == "cube" and not tc.sv.picks[-1].goal_identified


def test_an_object_found_on_the_table_again_was_not_picked():
    tc, ports, clock = machine(stays_on_table=True)
    cmd, t = demo(tc, ports, 0.0)
    clock.t = t
    rep = tc.run_pick(cmd)
    assert rep.executed and rep.refound_on_table and not rep.picked
    assert "still on the table" in rep.message
    assert "cup" in ports.tracked and tc.picked == set()
    tc.demo_ended(2.0)
    assert tc.sv.picks[0].success is False and tc.sv.summary()["failed"] == 1


def test_a_gripper_that_closed_on_nothing_did_not_pick():
    tc, ports, clock = machine(holding=False)
    cmd, t = demo(tc, ports, 0.0)
    clock.t = t
    rep = tc.run_pick(cmd)
    assert not rep.picked and rep.holding is False and "nothing grasped" in rep.message
    assert "cup" in ports.tracked
    # a retrieve needs a held object: the arm does not carry nothing to the drop-off
    assert "plan retrieve" not in ports.calls and "execute retrieve" not in ports.calls
    # the gripper opened, the arm backs out the way it came before the objects are found again
    # (it would hide them from the camera otherwise)
    assert ports.calls[-4:] == ["open", "back out grasp", "find", "track"] and not rep.executed


def test_a_failed_plan_moves_nothing_and_reperceives_before_waiting():
    tc, ports, clock = machine(mode="late", plan_ok=False)
    cmd, _ = demo(tc, ports, 0.0)
    assert cmd is None                                # Late: no decision during the demonstration
    cmd = tc.demo_ended(3.0)
    clock.t = 3.0
    rep = tc.run_pick(cmd)
    assert ports.calls == ["plan grasp", "find", "track"]
    assert ports.phases == [Phase.PLANNING] * 3       # not 'waiting' while perception restarts
    assert tc.sv.phase == Phase.WAITING and not rep.planned
    p = tc.sv.picks[0]
    assert p.exec_start is None and p.plan_end == pytest.approx(3.25) and "IK" in p.message


def test_the_late_plan_starts_at_the_end_of_the_demonstration():
    tc, ports, clock = machine(mode="late")
    demo(tc, ports, 0.0)
    cmd = tc.demo_ended(2.5)
    assert (cmd.object_name, cmd.direction) == ("cup", "top") and tc.sv.picks[0].plan_start == 2.5


def test_hand_absent_aborts_and_a_malformed_estimate_changes_nothing():
    tc, ports, _ = machine()
    tc.demo_started(0.0, "cup", "top")
    log = list(tc.sv.log)
    with pytest.raises(ValueError):
        tc.intent(0.1, IntentEstimate(("cup", "cube"), (1.0,), ("top",), (1.0,), "cup", "top", True))
    with pytest.raises(ValueError):      # a goal that is not among the lists
        tc.intent(0.1, IntentEstimate(("cup",), (1.0,), ("top",), (1.0,), "mug", "top", True))
    assert tc.sv.phase == Phase.DEMONSTRATING and tc.sv.log == log and tc.sv.picks[0].goal_time is None
    tc.hand_absent(0.1, 1.2)
    assert tc.sv.phase == Phase.WAITING and "hand lost" in tc.sv.picks[0].message


def test_on_table():
    assert on_table(ON_TABLE["cup"])
    assert not on_table(make_pose(t=(0.45, -0.95, -0.9)))      # dropped beside the table
    assert not on_table(make_pose(t=(0.6, -0.3, 0.3)))         # held up in the gripper


def test_restrict_acts_on_goal_identified_over_the_objects_left():
    assert restrict(est("cup", "right", True), set()) == ("cup", "right", True)
    assert restrict(est("cup", "top", False), {"bowl"}) == ("cup", "top", False)
    # a goal on a picked object is not identified; the prediction is the best object left
    e = IntentEstimate(("cup", "cube", "bowl"), (0.7, 0.1, 0.2), ("top", "right"), (0.9, 0.1), "cup", "top", True)
    assert restrict(e, {"cup"}) == ("bowl", "top", False)
    with pytest.raises(ValueError, match="already picked"):
        restrict(e, {"cup", "cube", "bowl"})
    with pytest.raises(ValueError, match="differ in length"):
        restrict(IntentEstimate(("cup",), (0.5, 0.5), ("top",), (1.0,), "cup", "top", True), set())


def test_the_ros_robot_backs_out_along_the_reversed_trajectory():
    """RosRobot.back_out: points reversed, times mirrored, velocities negated (no master)."""
    import rospy
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from tradedctl.ros.traded_control import RosRobot
    sent = []
    robot = RosRobot(None, "/sim/execute_trajectory", "/sim/set_gripper")
    robot.execute = lambda plan: (sent.append(plan), (True, "done"))[1]
    tr = JointTrajectory(joint_names=["a", "b"])
    for t, q, v in ((0.0, [0.0, 0.0], [0.0, 0.0]), (1.0, [0.5, -0.5], [0.4, -0.4]), (2.5, [1.0, -1.0], [0.0, 0.0])):
        tr.points.append(JointTrajectoryPoint(positions=q, velocities=v, time_from_start=rospy.Duration.from_sec(t)))
    assert robot.back_out(Plan(True, "", 0.0, tr, 2.5)) == (True, "done")
    back = sent[0].trajectory
    assert [p.time_from_start.to_sec() for p in back.points] == pytest.approx([0.0, 1.5, 2.5])
    assert [list(p.positions) for p in back.points] == [[1.0, -1.0], [0.5, -0.5], [0.0, 0.0]]
    assert list(back.points[1].velocities) == [-0.4, 0.4] and sent[0].duration == pytest.approx(2.5)


def test_the_in_process_clock_charges_the_computation_not_the_machines_load():
    """adapters.compute_seconds: a call's wall seconds, bounded by its CPU seconds (a loaded
    machine's waiting is not the robot's); LibraryPlanner and LibraryPerception put that on the clock."""
    import time
    from types import SimpleNamespace
    from tradedctl.control import adapters
    assert adapters.compute_seconds(5.0, 0.4) == 0.4          # single-threaded under load: the CPU seconds
    assert adapters.compute_seconds(0.3, 1.2) == 0.3          # multi-threaded on free cores: the wall seconds
    assert adapters.compute_seconds(0.2, -1e-9) == 0.0

    class Planner:                                             # waits (as under load), computes nothing
        def plan(self, q, objects, name, direction, motion):
            time.sleep(0.2)
            return SimpleNamespace(success=True, message="", planning_time=0.2, times=np.array([0.0, 1.5]))
    world = SimpleNamespace(joint_positions=lambda: {n: 0.0 for n in adapters.baxter.arm_joint_names("right")})
    clock = adapters.SimClock()
    p = adapters.LibraryPlanner(Planner(), world, SimpleNamespace(objects=lambda: {}), clock).plan("cup", "top", "grasp")
    assert p.success and p.planning_time < 0.05 and clock.t == p.planning_time and p.duration == 1.5

    class Initializer:
        def find(self, rgb, depth, names, camera=None):
            time.sleep(0.2)
            return SimpleNamespace(found=[], missing={"cup": "not seen"})
    per = adapters.LibraryPerception.__new__(adapters.LibraryPerception)
    per.world = SimpleNamespace(render=lambda: SimpleNamespace(rgb=None, depth=None), camera=None)
    per.init, per.clock, per._found = Initializer(), adapters.SimClock(), {}
    f = per.find(["cup"])
    assert 0.0 <= per.clock.t < 0.05 and "cup" in f.message
