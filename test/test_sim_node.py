"""The sim node's core (ros/sim_node.py) and the loop's timing and queue
(sim/scheduler.py), stepped in-process with recorded outputs: no master."""
import threading

import numpy as np
import pytest

from tradedctl.scene import baxter
from tradedctl.sim.scheduler import CommandQueue, MultiRate, Pacer


def test_multirate_falls_due_at_each_rate_and_skips_what_it_missed():
    r = MultiRate({"a": 10.0, "b": 2.0, "off": 0.0})
    due = [r.due(k / 100.0) for k in range(101)]
    assert sum("a" in d for d in due) == 11 and sum("b" in d for d in due) == 3
    assert not any("off" in d for d in due)
    r = MultiRate({"a": 10.0})
    assert r.due(0.0) == {"a"} and r.due(0.55) == {"a"} and r.due(0.58) == set() and r.due(0.6) == {"a"}


def test_pacer_keeps_the_real_time_factor():
    wall = [0.0]
    p = Pacer(0.5, clock=lambda: wall[0])
    p.restart(10.0)
    assert p.ahead(11.0) == pytest.approx(2.0)        # 1 sim s at 0.5x takes 2 wall s
    wall[0] = 2.5
    assert p.ahead(11.0) == pytest.approx(-0.2)       # 0.5 s behind: only max_lag (0.2) is caught up
    wall[0] = 2.6
    assert p.ahead(11.0) == pytest.approx(-0.2)       # still only 0.2 behind
    assert p.ahead(11.1) == pytest.approx(0.0)        # 0.1 sim s later it is on pace again: no burst
    q = Pacer(0.5, clock=lambda: wall[0], max_lag=10.0)
    q.restart(10.0)
    wall[0] += 5.0
    assert q.ahead(11.0) == pytest.approx(-3.0)       # within max_lag: all of it is caught up
    assert Pacer(0.0).ahead(1e6) == 0.0


def test_command_queue_answers_from_the_owner_thread_and_cancels_pending():
    q = CommandQueue()
    answers = []

    def client(fn):
        answers.append(q.call(fn, timeout=5.0))
    flag = {"done": False}
    t = threading.Thread(target=client, args=(lambda done: q.add_pending("trajectory", lambda: flag["done"],
                                                                      lambda: done(True, "at the end"), done),))
    t.start()
    while not q.pending:
        q.run_queued()
    q.poll()
    assert answers == []                  # not done yet
    flag["done"] = True
    q.poll()
    t.join()
    assert answers == [(True, "at the end")]
    t = threading.Thread(target=client, args=(lambda done: q.add_pending("trajectory", lambda: False,
                                                                      lambda: None, done),))
    t.start()
    while not q.pending:
        q.run_queued()
    q.cancel("trajectory", "cancelled by reset")
    t.join()
    assert answers[-1] == (False, "cancelled by reset")
    t = threading.Thread(target=client, args=(lambda done: 1 / 0,))
    t.start()
    while t.is_alive():
        q.run_queued()
    assert answers[-1][0] is False and "internal error" in answers[-1][1]


class Outputs:
    def __init__(self):
        self.n = {}
        self.last = {}

    def __getattr__(self, name):
        def rec(*args, **kw):
            self.n[name] = self.n.get(name, 0) + 1
            self.last[name] = args
        return rec


@pytest.fixture(scope="module")
def core():
    from tradedctl.ros.sim_node import SimCore
    params = {"async_render": False, "depth_source": "render", "camera_rate": 2.0, "real_time_factor": 0.0,
              "noise": False}
    c = SimCore(lambda k, d: params.get(k, d), Outputs())
    c.params = params
    c.start()
    yield c
    c.close()


def _serve(core, fn, *args):
    """Call a service of the core from a thread while stepping its loop here."""
    out = []
    t = threading.Thread(target=lambda: out.append(fn(*args)))
    t.start()
    while t.is_alive():
        core.step()
    return out[0]


def test_the_loop_publishes_at_its_rates(core):
    out = core.out
    n0 = dict(out.n)
    t0 = core.world.time
    for _ in range(240):                  # one sim second
        core.step()
    assert core.world.time - t0 == pytest.approx(1.0, abs=1e-6)
    got = {k: out.n.get(k, 0) - n0.get(k, 0) for k in ("clock", "joint_state", "tf", "objects", "frame")}
    assert got["clock"] in (239, 240, 241) and got["joint_state"] in (49, 50, 51)
    assert got["tf"] in (29, 30, 31) and got["objects"] in (29, 30, 31) and got["frame"] in (1, 2, 3)
    static = [c for _, _, c in out.last["static"][0]]
    assert out.n["static"] == 1 and static[:2] == ["base", core.cam.frame_id]
    # fixed joints' links once on /tf_static, the moving ones on /tf (as robot_state_publisher)
    moving = {c for _, _, c in out.last["tf"][0]}
    assert {"head_camera_link", "right_hand_link", "torso", "right_gripper"} <= set(static[2:])
    assert {"head", "right_upper_shoulder", "right_wrist", "r_gripper_l_finger"} <= moving
    assert not moving & set(static) and len(moving) + len(static[2:]) == 56
    assert out.n.get("gripper_state", 0) - n0.get("gripper_state", 0) in (9, 10, 11)


def test_gripper_state_says_closed_on_nothing_and_open(core):
    """The EndEffectorState the sim publishes: a gripper closed in the air grips nothing
    (missed), an open one is at 100 % and not gripping."""
    from tradedctl.ros.sim import end_effector_state_msg
    assert _serve(core, core.gripper, True)[0]
    for _ in range(30):
        core.step()
    arm, state, t = core.out.last["gripper_state"]
    assert arm == "right" and state["closed"] and state["held"] is None and not state["moving"]
    m = end_effector_state_msg(state, None)
    assert (m.gripping, m.missed, m.moving) == (m.STATE_FALSE, m.STATE_TRUE, m.STATE_FALSE)
    assert m.position < 5.0
    assert _serve(core, core.gripper, False)[0]
    for _ in range(30):
        core.step()
    state = core.out.last["gripper_state"][1]
    m = end_effector_state_msg(state, None)
    assert not state["closed"] and m.position > 95.0 and m.gripping == m.STATE_FALSE and m.missed == m.STATE_FALSE


def test_a_trajectory_runs_to_its_end_and_refusals_move_nothing(core):
    names = baxter.arm_joint_names("right")
    q0 = core.world.joint_positions()
    start = np.array([q0[n] for n in names])
    Q = np.stack([start, start + 0.05])
    ok, msg = _serve(core, core.execute, names, np.array([0.0, 0.5]), Q)
    assert ok and "executed 2 points" in msg
    q1 = core.world.joint_positions()
    assert abs(q1[names[0]] - (start[0] + 0.05)) < 0.01
    ok, msg = core.execute(names, np.array([0.0, 1e5]), Q)            # refused before the queue
    assert not ok and "max_trajectory_duration" in msg
    ok, msg = core.execute(["head_pan"], np.array([0.0, 1.0]), np.array([[0.0], [0.5]]))
    assert not ok and "head" in msg and core.world.joint_positions()["head_pan"] == pytest.approx(q0["head_pan"])


def test_reset_restores_every_joint_and_cancels_a_running_trajectory(core):
    names = baxter.arm_joint_names("right")
    q = core.world.joint_positions()
    start = np.array([q[n] for n in names])
    core.params["allow_head"] = True
    ok, _ = _serve(core, core.execute, ["head_pan"], np.array([0.0, 0.3]), np.array([[q["head_pan"]], [0.4]]))
    core.params["allow_head"] = False
    assert ok and core.world.joint_positions()["head_pan"] == pytest.approx(0.4, abs=0.02)
    answers = []
    t = threading.Thread(target=lambda: answers.append(core.execute(names, np.array([0.0, 20.0]),
                                                                    np.stack([start, start + 0.3]))))
    t.start()
    while not core.commands.pending:
        core.step()
    ok, msg = _serve(core, core.reset)
    t.join(10)
    assert ok and answers == [(False, "trajectory cancelled by /sim/reset")]
    q2 = core.world.joint_positions()
    assert q2["head_pan"] == pytest.approx(core.home["head_pan"], abs=1e-6)
    assert max(abs(q2[n] - core.home[n]) for n in names) < 0.01, {n: q2[n] - core.home[n] for n in names}
    core.params["objects"] = "cup"                                   # not a list: refused, world unchanged
    poses = core.world.object_poses()
    ok, msg = core.reset()
    assert not ok and "refused" in msg and set(core.world.object_poses()) == set(poses)
    del core.params["objects"]


def test_gripper_says_what_it_holds(core):
    ok, msg = _serve(core, core.gripper, True)
    assert ok and "nothing grasped" in msg
    ok, msg = _serve(core, core.gripper, False)
    assert ok and msg.endswith("open")


def test_with_raycast_depth_rgb_is_rendered_only_for_listeners_or_on_request():
    """Issue 16: RGB at ``rgb_rate`` while someone listens, and always after a request;
    with nobody on the RGB topics the periodic frame is skipped (depth goes on)."""
    from tradedctl.ros.sim_node import SimCore

    class Quiet(Outputs):
        listeners = 0

        def rgb_listeners(self):
            return self.listeners
    params = {"async_render": False, "depth_source": "raycast", "rgb_rate": 4.0, "depth_rate": 10.0,
              "real_time_factor": 0.0, "noise": False, "objects": ["cube"], "raycast_processes": 0}
    out = Quiet()
    c = SimCore(lambda k, d: params.get(k, d), out)
    try:
        for _ in range(120):               # half a sim second, nobody listening
            c.step()
        assert out.n.get("frame", 0) == 0 and out.n.get("depth", 0) in (4, 5, 6)
        ok, msg = _serve(c, c.rgb_request)
        assert ok and "rgb frame" in msg and out.n["frame"] == 1
        out.listeners = 1                  # a subscriber: the periodic frames come again
        for _ in range(120):
            c.step()
        assert out.n["frame"] in (2, 3, 4)
    finally:
        c.close()


def test_the_ray_cast_process_gives_the_frames_of_the_in_loop_caster():
    """Issue 16: depth cast by caster processes (``raycast_processes`` 1, and 2 each casting
    every other row) is the in-loop caster's (the default, 0) frame for frame: the same pixels,
    the same Kinect noise, the same stamps, the arm moving through the view included."""
    import numpy as np
    from tradedctl.ros.sim_node import SimCore
    from tradedctl.scene import baxter

    class Frames(Outputs):
        def __init__(self):
            super().__init__()
            self.frames = []

        def depth(self, depth, seg, cam, t):
            self.frames.append((round(t, 6), depth.copy(), None if seg is None else seg.copy()))
    cores = []
    for processes in (0, 1, 2):
        params = {"async_render": False, "depth_source": "raycast", "rgb_rate": 0.0, "depth_rate": 30.0,
                  "real_time_factor": 0.0, "noise": True, "objects": ["cube", "cup"], "seed": 4,
                  "raycast_processes": processes}
        cores.append(SimCore(lambda k, d, p=params: p.get(k, d), Frames()))
    try:
        assert cores[0].raycaster is None and [len(c.raycaster.workers) for c in cores[1:]] == [1, 2]
        from tradedctl.geometry import make_pose
        w0, arm = cores[0].world, baxter.arm_joint_names("right")
        q0 = np.array([w0.joint_positions()[n] for n in arm])
        above = w0.object_poses()["cube"][:3, 3] + [0.0, 0.0, 0.15]
        q1 = w0.inverse_kinematics("right", make_pose(np.diag([1.0, -1.0, -1.0]), above))
        q1 = np.array([q1[n] for n in arm])
        w0.set_joint_positions(dict(zip(arm, q0)))
        for k in range(64):                      # 2 frames at rest, then the arm swinging into view
            for c in cores:
                if k >= 16 and k % 8 == 0:
                    c.world.set_joint_positions(dict(zip(arm, q0 + (q1 - q0) * min(1.0, (k - 8) / 48))))
                c.step()
        a = cores[0].out.frames
        for c in cores[1:]:
            c._depth_done(block=True)            # the frame still in flight
            b = c.out.frames
            assert len(a) == len(b) >= 5
            for (ta, da, sa), (tb, db, sb) in zip(a, b):
                assert ta == tb
                assert np.array_equal(np.isnan(da), np.isnan(db)) and np.array_equal(da[~np.isnan(da)],
                                                                                     db[~np.isnan(db)])
                assert np.array_equal(sa, sb)
        assert not np.array_equal(np.isnan(a[0][1]), np.isnan(a[-1][1]))   # the arm did come into view
    finally:
        for c in cores:
            c.close()
