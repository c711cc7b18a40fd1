"""One traded-control episode through ``teleop.launch`` (the nodes), for
``python -m tradedctl.experiments.teleop --ros``.

Runs ``roslaunch tradedctl teleop.launch`` headless with the episode's seed
and objects (``episode.episode_objects``: the same scene and user choices as
the in-process run), waits for ``traded_control`` to write its result file,
and returns it in the shape of ``episode.EpisodeResult`` (summary, picks,
timeline). Each episode gets a master of its own on a free port, so that it
never joins another graph running on this machine. It imports no rospy; the
ROS side lives in the nodes.
"""
from __future__ import annotations

import json
import os
import socket
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from tradedctl.control.episode import episode_objects


@dataclass
class _Picks:
    picks: list


@dataclass
class RosEpisodeResult:
    mode: str
    user: str
    seed: int
    objects: list
    summary: dict
    supervisor: _Picks
    timeline: dict = field(default_factory=dict)
    log: str = ""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def run_ros_episode(mode: str = "early", user: str = "normal", seed: int = 0, tracker: str = "particle",
                    timeout: float = 900.0, model: str = "set", goal_rule: str = None, model_dir: str = "",
                    family: str = "a") -> RosEpisodeResult:
    """``model``: the intent model (``model_dir``: its weights directory, '' = the package's);
    ``goal_rule``: override config/intent.yaml's (None: keep it); ``family``: the simulated user's."""
    objects = episode_objects(seed)
    with tempfile.TemporaryDirectory() as d:
        result = Path(d) / "episode.json"
        log = Path(d) / "launch.log"
        port = free_port()
        env = dict(os.environ, ROS_MASTER_URI=f"http://localhost:{port}")
        cmd = ["roslaunch", "-p", str(port), "tradedctl", "teleop.launch", f"mode:={mode}", f"user:={user}", f"seed:={seed}",
               f"tracker:={tracker}", f"objects:=[{', '.join(objects)}]", f"result_file:={result}",
               "exit_when_done:=true", f"model:={model}", f"family:={family}"] + \
            ([f"goal_rule:={goal_rule}"] if goal_rule else []) + \
            ([f"model_dir:={Path(model_dir).resolve()}"] if model_dir else [])
        with open(log, "w") as f:
            try:
                subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, timeout=timeout, check=False, env=env)
            except subprocess.TimeoutExpired:
                pass
        if not result.is_file():
            raise RuntimeError(f"teleop.launch did not finish episode {seed} ({mode}, {user}); "
                               f"last lines:\n{''.join(log.read_text().splitlines(True)[-20:])}")
        data = json.loads(result.read_text())
    s = dict(data["summary"])
    s["lifted"] = sum(bool(x) for x in s.get("picks_ok", []))   # grasp + retrieve succeeded (the robot's word)
    for k in ("order", "user_order", "picks_ok", "mode"):
        s.pop(k, None)
    return RosEpisodeResult(mode, user, seed, objects, s, _Picks(data["picks"]), data["timeline"])
