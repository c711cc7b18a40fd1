"""The Early/Late state machine, event by event."""
import pytest

from tradedctl.control.supervisor import Mode, Phase, Supervisor


def feed_demo(sv, t0, obj, direction, goal_at, end_at, wrong_first=0.0):
    """Intents at 10 Hz from t0; goal_identified from goal_at on; demo ends at end_at."""
    cmd = None
    sv.demo_started(t0, obj, direction)
    t = t0
    while t < end_at:
        pred = ("bowl", "right") if t < t0 + wrong_first else (obj, direction)
        c = sv.intent(t, *pred, goal_identified=t >= goal_at)
        cmd = cmd or c
        t += 0.1
    c = sv.demo_ended(end_at)
    return cmd or c


def test_early_plans_at_goal_and_late_at_end():
    for mode, expect_t in ((Mode.EARLY, 2.0), (Mode.LATE, 4.0)):
        sv = Supervisor(mode=mode, n_picks=1)
        sv.demo_started(0.0, "cup", "top")
        cmd = None
        for i in range(41):
            t = i * 0.1
            cmd = cmd or sv.intent(t, "cup", "top", goal_identified=t >= 2.0 - 1e-9)
            if cmd and sv.picks[0].plan_start is None:
                break
        cmd = cmd or sv.demo_ended(4.0)
        assert cmd.object_name == "cup" and cmd.direction == "top"
        assert sv.picks[0].plan_start == pytest.approx(expect_t)
        assert sv.phase == Phase.PLANNING


def test_full_episode_and_summary():
    sv = Supervisor(mode="early", n_picks=2)
    t = 0.0
    for obj in ("cup", "cube"):
        sv.demo_started(t, obj, "top")
        cmd = None
        for i in range(40):
            cmd = cmd or sv.intent(t + 0.1 * i, obj, "top", goal_identified=i >= 20)
        assert cmd is not None and sv.phase == Phase.PLANNING
        sv.plan_finished(t + 2.1, True)
        assert sv.phase == Phase.EXECUTING
        sv.demo_ended(t + 4.0)           # user finishes while the robot moves
        assert sv.phase == Phase.EXECUTING
        sv.execution_finished(t + 8.0, True)
        t += 8.0
    assert sv.phase == Phase.DONE
    s = sv.summary()
    assert s["object_accuracy"] == 1.0 and s["failed"] == 0
    assert s["until_execution"] == pytest.approx(2 * 2.1)
    assert s["duration"] == pytest.approx(16.0)


def test_wrong_prediction_is_executed_and_counted():
    sv = Supervisor(mode="late", n_picks=1)
    sv.demo_started(0.0, "cup", "top")
    sv.intent(0.5, "bowl", "right", goal_identified=False)
    cmd = sv.demo_ended(1.0)
    assert (cmd.object_name, cmd.direction) == ("bowl", "right")
    sv.plan_finished(1.2, True)
    sv.execution_finished(5.0, True)
    s = sv.summary()
    assert s["object_accuracy"] == 0.0 and s["direction_accuracy"] == 0.0


def test_failed_plan_moves_nothing_and_returns_to_waiting():
    sv = Supervisor(mode="early", n_picks=2)
    sv.demo_started(0.0, "cup", "top")
    assert sv.intent(1.0, "cup", "top", goal_identified=True) is not None
    sv.plan_finished(1.5, False, "goal unreachable")
    assert sv.phase == Phase.WAITING
    assert sv.picks[0].success is False and "unreachable" in sv.picks[0].message
    assert sv.picks[0].exec_start is None
    assert sv.summary()["failed"] == 1


def test_hand_lost_aborts_pick():
    sv = Supervisor(mode="early", n_picks=1, hand_timeout=0.5)
    sv.demo_started(0.0)
    sv.intent(0.1, "cup", "top", False)
    sv.intent(0.2, "cup", "top", False, hand_present=False)
    sv.intent(0.8, "cup", "top", False, hand_present=False)
    assert sv.phase == Phase.DONE and sv.picks[0].success is False
    assert "hand lost" in sv.picks[0].message


def test_events_out_of_phase_are_ignored():
    sv = Supervisor(mode="early", n_picks=1)
    assert sv.intent(0.0, "cup", "top", True) is None
    assert sv.demo_ended(0.0) is None
    sv.plan_finished(0.0, True)
    assert sv.phase == Phase.WAITING and sv.picks == []


def test_time_budget_and_the_bound_on_earlys_saving():
    from tradedctl.control.supervisor import Pick
    from tradedctl.experiments.teleop import early_saving_bound, time_budget
    picks = [Pick(0, demo_start=0.0, demo_end=4.0, plan_start=4.0, plan_end=4.5, exec_start=4.5, exec_end=12.5),
             Pick(1, demo_start=13.0, demo_end=16.0, plan_start=16.0, plan_end=16.2, exec_start=16.2,
                  exec_end=20.0)]
    b = time_budget(picks)
    assert b == pytest.approx({"picks": 2, "demonstration": 7.0, "planning": 0.7, "motion": 11.8})
    assert time_budget([p.__dict__ for p in picks]) == pytest.approx(b)
    # goals 2 s into each demonstration: at most 2 + 1 s of a 20 s episode = 15 %
    assert early_saving_bound([b], [20.0], 2.0) == pytest.approx(15.0)
    assert early_saving_bound([b], [20.0], 5.0) == 0.0
