"""The in-process episode (control/episode.py: the pick machine on library
adapters, one short pick) and the --ros episode's launch and result glue
(control/ros_episode.py, with roslaunch replaced by a writer of its result)."""
import json
import subprocess
import sys

import pytest

from tradedctl.control import ros_episode
from tradedctl.control.episode import Pipeline, episode_objects, run_episode


@pytest.fixture(scope="module")
def pipe():
    import torch
    torch.set_num_threads(1)
    return Pipeline.load()


def test_run_episode_decides_from_perception_and_scores_from_truth(pipe):
    from tradedctl.sim.world import World
    world = World(seed=0, noise=True)
    truth_callers = []
    real = world.object_poses

    def object_poses():          # who reads the ground truth?
        f = sys._getframe(1)
        if f.f_locals.get("self") is not world:          # the world's own bookkeeping is not a reader
            truth_callers.append(f.f_code.co_name)
        return real()
    world.object_poses = object_poses
    try:
        res = run_episode(pipe, mode="early", user="normal", seed=0, n_picks=1, world=world)
    finally:
        world.close()
    # the person looks at the table (run_episode) and the table is scored (score); nothing else
    assert set(truth_callers) <= {"run_episode", "score"}, truth_callers
    (out,) = res.outcomes
    (p,) = res.supervisor.picks
    assert res.objects == episode_objects(0)
    assert out.decided == (out.target, out.direction)          # a Normal user, the GRU: right goal
    assert out.picked and out.lifted                            # the robot's verdict agrees with the truth
    assert p.success is True and p.goal_identified
    # the goal rule is the intent node's (config/intent.yaml: the calibrated rule)
    from tradedctl.intent.goal import CalibratedGoalRule
    assert isinstance(pipe.predictor.rule, CalibratedGoalRule)
    assert p.demo_start < p.goal_time <= p.plan_start + 1e-9 < p.plan_end <= p.exec_start < p.exec_end
    s = res.summary
    assert s["picks"] == 1 and s["failed"] == 0 and s["lifted"] == 1
    assert s["duration"] == pytest.approx(max(p.demo_end, p.exec_end) - p.demo_start)
    assert 4.0 < p.exec_end - p.exec_start < 20.0               # grasp + carry at Baxter's speeds


def _fake_launch(result):
    calls = []

    def run(cmd, stdout=None, stderr=None, timeout=None, check=False, env=None):
        calls.append(cmd)
        assert env["ROS_MASTER_URI"] == f"http://localhost:{cmd[cmd.index('-p') + 1]}"   # a master of its own
        path = next(a.split(":=", 1)[1] for a in cmd if a.startswith("result_file:="))
        if result is not None:
            with open(path, "w") as f:
                f.write(result)
        return subprocess.CompletedProcess(cmd, 0)
    return run, calls


def test_ros_episode_launches_the_seeded_scene_and_reads_the_strict_result(monkeypatch):
    picks = [{"index": 0, "demo_start": 1.0, "demo_end": 4.0, "plan_start": 3.0, "plan_end": 3.2,
              "exec_start": 3.2, "exec_end": 10.0, "object_name": "cup", "message": ""}]
    result = json.dumps({"summary": {"until_execution": 2.2, "duration": 9.0, "object_accuracy": None,
                                     "direction_accuracy": 1.0, "picks": 1, "failed": 0, "mode": "late",
                                     "order": ["cup"], "user_order": ["cup"], "picks_ok": [True]},
                         "picks": picks, "timeline": {"t": [1.0, None]}, "log": []})
    run, calls = _fake_launch(result)
    monkeypatch.setattr(ros_episode.subprocess, "run", run)
    r = ros_episode.run_ros_episode(mode="late", user="noisy", seed=5, goal_rule="paper")
    (cmd,) = calls
    assert cmd[0] == "roslaunch" and cmd[3:5] == ["tradedctl", "teleop.launch"]
    assert {"mode:=late", "user:=noisy", "seed:=5", "exit_when_done:=true", "model:=set",
            "goal_rule:=paper"} <= set(cmd)
    assert f"objects:=[{', '.join(episode_objects(5))}]" in cmd
    assert r.objects == episode_objects(5) and r.supervisor.picks == picks
    assert r.summary["lifted"] == 1 and r.summary["object_accuracy"] is None
    assert "order" not in r.summary


def test_ros_episode_without_a_result_says_so(monkeypatch):
    run, _ = _fake_launch(None)
    monkeypatch.setattr(ros_episode.subprocess, "run", run)
    with pytest.raises(RuntimeError, match="did not finish episode 2"):
        ros_episode.run_ros_episode(seed=2)
