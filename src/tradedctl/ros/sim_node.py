"""The ``sim`` node's core: the world's loop, its services and its outputs, with
no publisher, service or parameter server of its own, so pytest drives it
step by step with no master (``test/test_sim_node.py``).

:class:`SimCore` owns the ``World`` (``sim.world``) and runs in one thread
(:meth:`SimCore.step` is one physics step). Service threads hand it commands
through ``sim.scheduler.CommandQueue`` and block until answered: a trajectory
at its end, the gripper once it settled. Outputs fall due by
``sim.scheduler.MultiRate`` (clock, joint states, tf, objects, RGB, ray-cast
depth) and go to an outputs object (:class:`RosOutputs` publishes them; a test
records them); ``sim.scheduler.Pacer`` keeps ``real_time_factor``.

Refusals (nothing moves): a trajectory longer than ``max_trajectory_duration``,
one moving a head joint unless ``allow_head``, one while another runs. The
reset restores every joint (the head included), opens the grippers, cancels a
running trajectory (its caller learns it) and places a new scene.

Parameters and defaults: config/sim.yaml (the node's private namespace).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from tradedctl.geometry import invert
from tradedctl.scene import baxter, scenes
from tradedctl.sim.scheduler import CommandQueue, MultiRate, Pacer

#: Parameters of the sim node and their defaults (config/sim.yaml).
DEFAULTS = {
    "seed": 0, "objects": ["cup", "cube", "bowl"], "noise": False, "real_time_factor": 1.0,
    "clock_rate": 240.0, "joint_state_rate": 50.0, "tf_rate": 30.0, "objects_state_rate": 30.0,
    "camera_rate": 5.0, "camera_sync": False, "async_render": True, "gripper_arm": "right",
    "publish_segmentation": True, "physics_rate": 240.0, "max_trajectory_duration": 60.0, "allow_head": False,
    "depth_source": "raycast", "depth_rate": 30.0, "rgb_rate": 2.0, "raycast_threads": 1, "raycast_processes": 0,
    "gripper_state_rate": 10.0, "max_lag": 0.2,
}


class SimCore:
    def __init__(self, param: Callable, out, log: Callable[[str], None] = lambda s: None):
        """``param(name, default)``: the node's parameters (read again where a test may
        change them at run time: ``allow_head``, ``seed``, ``objects`` at a reset);
        ``out``: the outputs (see :class:`RosOutputs`); ``log``: errors worth a line."""
        from tradedctl.sim.world import World, start_joint_positions
        g = lambda k: param(k, DEFAULTS[k])
        self.param, self.out, self.log = param, out, log
        self.seed, self.objects = int(g("seed")), list(g("objects"))
        self.noise, self.camera_sync = bool(g("noise")), bool(g("camera_sync"))
        self.async_render, self.arm = bool(g("async_render")), g("gripper_arm")
        self.publish_seg = bool(g("publish_segmentation"))
        self.time_step = 1.0 / float(g("physics_rate"))
        self.max_duration, self.allow_head = float(g("max_trajectory_duration")), bool(g("allow_head"))
        self.depth_source = str(g("depth_source"))
        if self.depth_source not in ("raycast", "render"):
            log(f"~depth_source {self.depth_source!r} unknown (raycast, render); using raycast")
            self.depth_source = "raycast"
        self.camera_rate = float(g("camera_rate"))
        if self.depth_source == "raycast":
            # the render process makes RGB only, at ~rgb_rate (never above ~camera_rate)
            self.camera_rate = min(float(g("rgb_rate")), self.camera_rate)
        self.rgb_waiters = []        # (sim time of the request, done callback) of /camera/rgb/request
        # with the render process the node's own world never renders: no EGL context here
        self.world = World(seed=self.seed, noise=self.noise, time_step=self.time_step,
                           renderer="tiny" if self.async_render else "auto")
        try:
            self.world.set_scene(self.objects, seed=self.seed, **self.placement())
        except ValueError as e:
            log(f"bad initial scene ({e}); starting with no objects")
            self.objects = []
        self.home = dict(self.world.joint_positions(), **start_joint_positions())   # what the reset restores
        self.cam = self.world.camera
        self.raycasting = self.depth_source == "raycast"
        self.raycast = self.raycaster = None     # the caster in this loop / in its own process
        self.raycast_threads = int(g("raycast_threads"))
        if self.raycasting and int(g("raycast_processes")) > 0:
            from tradedctl.sim.async_raycast import AsyncRaycaster
            try:
                self.raycaster = AsyncRaycaster(seed=self.seed, noise=self.noise, camera=self.cam,
                                                nthreads=self.raycast_threads, processes=int(g("raycast_processes")),
                                                rng=self.world.rng)
            except RuntimeError as e:
                log(f"{e}; ray casting in the loop instead")
        if self.raycasting and self.raycaster is None:
            self._inline_raycast()
        self.renderer = None
        self.cam_due = False
        if self.async_render:
            from tradedctl.sim.renderer import AsyncRenderer
            self.renderer = AsyncRenderer(seed=self.seed, noise=self.noise, camera=self.cam)
        self.commands = CommandQueue()
        self.fjt = None              # the FollowJointTrajectory action server, if attached
        joints = baxter.joints().values()
        #: /tf carries the links that move (a joint that is not fixed); the fixed joints' links
        #: (37 of 56) go once to /tf_static, as robot_state_publisher does for a real Baxter
        self.parents = {j.child: j.parent for j in joints if j.type != "fixed"}
        self.fixed_parents = {j.child: j.parent for j in joints if j.type == "fixed"}
        self.T_camera_base = invert(self.cam.T_base_camera)
        self.rates = MultiRate({"clock": float(g("clock_rate")), "js": float(g("joint_state_rate")),
                                "tf": float(g("tf_rate")), "obj": float(g("objects_state_rate")),
                                "cam": self.camera_rate, "ee": float(g("gripper_state_rate")),
                                "depth": float(g("depth_rate")) if self.raycasting else 0.0},
                               self.world.time)
        self.pacer = Pacer(float(g("real_time_factor")), max_lag=float(g("max_lag")))
        self.pacer.restart(self.world.time)

    def placement(self) -> dict:
        """Placement region from ``placement_x`` / ``placement_y`` ([min, max], base frame;
        default: the workspace's); ValueError for a malformed one."""
        from tradedctl.scene import workspace
        out = {}
        for k, d in (("x", workspace.PLACEMENT_X), ("y", workspace.PLACEMENT_Y)):
            r = self.param(f"placement_{k}", list(d))
            if not (isinstance(r, (list, tuple)) and len(r) == 2 and all(isinstance(v, (int, float)) for v in r)
                    and r[0] <= r[1]):
                raise ValueError(f"~placement_{k} must be [min, max], got {r!r}")
            out[f"{k}_range"] = (float(r[0]), float(r[1]))
        return out

    # ---------------------------------------------------------------- services (any thread)
    def refuse_trajectory(self, names, t) -> str:
        """Why a parsed trajectory is refused before it reaches the world ('' = accepted)."""
        if len(t) and float(t[-1]) > self.max_duration:
            return (f"trajectory lasts {float(t[-1]):.1f} s, over ~max_trajectory_duration = "
                    f"{self.max_duration:g} s; refused, nothing moved")
        head = [n for n in names if n.startswith("head")]
        if head and not bool(self.param("allow_head", self.allow_head)):
            return (f"head joints {head} are refused (turning the head moves the camera off the table; "
                    f"set ~allow_head to allow it); nothing moved")
        return ""

    def check_for_action(self, names, t, Q):
        """The action's goal check: the world's, plus the duration cap and the head (ValueError)."""
        refused = self.refuse_trajectory(list(names), np.asarray(t, float).reshape(-1))
        if refused:
            raise ValueError(refused)
        return self.world.check_trajectory(names, t, Q)

    def execute(self, names, t, Q):
        """Run a trajectory to its end: (success, message)."""
        refused = self.refuse_trajectory(names, t)
        if refused:
            return False, refused

        def start(done):
            w = self.world
            if w.trajectory_active():
                return done(False, "busy: another trajectory is executing (it goes on unchanged)")
            try:
                w.start_trajectory(names, t, Q)
            except ValueError as e:
                return done(False, str(e))
            t_end = w.time + (t[-1] if len(t) else 0.0) + 0.2

            def finished():
                q = w.joint_positions()
                err = max(abs(q[n] - Q[-1, i]) for i, n in enumerate(names))
                done(True, f"executed {len(Q)} points over {t[-1]:.2f} s; final error {err:.4f} rad")
            self.commands.add_pending("trajectory", lambda: not w.trajectory_active() and w.time >= t_end,
                                      finished, done)
        return self.commands.call(start, timeout=60.0 + 30.0 * float(t[-1]))

    def gripper(self, closed: bool):
        """Close or open the gripper and wait until it settled: (success, message);
        a close says what it holds ("holding cup" / "nothing grasped")."""
        def start(done):
            try:
                self.world.start_gripper(self.arm, closed)
            except ValueError as e:
                return done(False, str(e))

            def finished():
                held = self.world.held_object(self.arm)
                done(True, f"{self.arm} gripper {'closed' if closed else 'open'}"
                     + ((f", holding {held}" if held else ", nothing grasped") if closed else ""))
            self.commands.add_pending("gripper", lambda: not self.world.gripper_busy(self.arm), finished, done)
        return self.commands.call(start, timeout=60.0)

    def set_object_pose(self, name: str, T):
        def start(done):
            try:
                T2 = self.world.move_object(name, T)
            except ValueError as e:
                return done(False, f"{e}; world unchanged")
            done(True, f"{name} moved to ({T2[0, 3]:.3f}, {T2[1, 3]:.3f}, {T2[2, 3]:.3f}) in base")
        return self.commands.call(start, timeout=30.0)

    def rgb_request(self):
        """An RGB frame of the current state, answered once it is published."""
        def start(done):
            self.rgb_waiters.append((self.world.time, done))
            self.cam_due = True
            if self.renderer is None:   # inline rendering: right now
                self.camera(self.world.time)
        return self.commands.call(start, timeout=30.0)

    def reset(self):
        """New scene from ``seed`` and ``objects``, every joint back to its start,
        grippers open, a running trajectory cancelled (its caller is told)."""
        seed, objects = self.param("seed", self.seed), self.param("objects", self.objects)
        try:
            seed = int(seed)
            objects = [str(o) for o in objects] if isinstance(objects, (list, tuple)) else None
            if objects is None:
                raise ValueError("~objects must be a list of object names")
            poses = scenes.place(objects, seed, **self.placement())   # validate before touching the world
        except (ValueError, TypeError) as e:
            return False, f"reset refused, world unchanged: {e}"

        def start(done):
            w = self.world
            if self.fjt is not None:
                self.fjt.abort_for_reset()
            self.commands.cancel("trajectory", "trajectory cancelled by /sim/reset")
            w.cancel_trajectory()
            for arm in baxter.ARMS:
                w.start_gripper(arm, closed=False)
            w.set_joint_positions(self.home)   # every joint, the head included
            w.set_object_poses(poses)
            self.seed, self.objects = seed, objects
            done(True, f"scene {objects} with seed {seed}")
        return self.commands.call(start, timeout=60.0)

    # ---------------------------------------------------------------- the loop (the owner's thread)
    def start(self):
        L = self.world.link_poses()
        fixed = [(invert(L[p]) @ L[c], p, c) for c, p in self.fixed_parents.items() if c in L and p in L]
        self.out.static([(self.world.T_world_base, "world", "base"), (self.cam.T_base_camera, "base",
                                                                      self.cam.frame_id)] + fixed, self.world.time)

    def step(self) -> float:
        """Run queued commands, one physics step, finish pending commands, publish
        what is due; returns the wall seconds to sleep to keep the pace."""
        w = self.world
        if self.commands.run_queued(lambda e: self.log(f"command failed: {e}")):
            self.pacer.restart(w.time)
        w.step(self.time_step)
        self.commands.poll()
        if self.fjt is not None:
            self.fjt.tick()
        t = w.time
        due = self.rates.due(t)
        if "clock" in due:
            self.out.clock(t)
        if due & {"js", "tf", "obj"}:
            self.publish_state(t, "js" in due, "tf" in due, "obj" in due)
        if "ee" in due:
            self.out.gripper_state(self.arm, w.gripper_state(self.arm), t)
        if self.raycaster is not None:
            self._depth_done(block=False)
        if "depth" in due:
            if self.raycaster is not None:
                self._depth_done(block=True)          # the last frame first: frames are never dropped
            if self.raycaster is not None:
                self.raycaster.request(w.link_poses(), w.object_poses(), t)
            else:
                depth, seg = self.raycast.render_world(w)
                self.out.depth(depth, seg if self.publish_seg else None, self.cam, t)
        if "cam" in due and self.rgb_wanted():
            self.camera(t)
        elif self.renderer is not None:
            f = self.renderer.poll()
            if f is not None:
                self.publish_frame(f)
            if self.cam_due and self.renderer.request(w.state()):
                self.cam_due = False   # a frame that fell due while the renderer was busy
        return self.pacer.ahead(w.time)

    def rgb_wanted(self) -> bool:
        """Does the periodic frame fall due? Always when depth comes from the render; with
        ray-cast depth (the frame is RGB only) only while someone listens to the RGB topics
        (``out.rgb_listeners()``, 0 = nobody; outputs without a count always get it): a
        detection asks for its frame through /camera/rgb/request, which renders regardless."""
        return not self.raycasting or self.out.rgb_listeners() != 0

    def _inline_raycast(self):
        from tradedctl.sim.raycast import RaycastCamera
        self.raycast = RaycastCamera(self.world, nthreads=self.raycast_threads)

    def _depth_done(self, block: bool):
        """Publish the frame the ray-cast process finished (waiting for it with ``block``), with
        the stamp of the state it shows. A failed process is replaced by casting in the loop."""
        r = self.raycaster.wait(30.0) if block else self.raycaster.poll()
        if r is not None:
            t, depth, seg = r
            self.out.depth(depth, seg if self.publish_seg else None, self.cam, t)
        elif self.raycaster.error is not None or (block and self.raycaster.busy is not None):
            self.log(f"ray-cast process failed ({self.raycaster.error or 'no frame in 30 s'}); "
                     f"ray casting in the loop from now on (its noise starts over)")
            self.raycaster.close()
            self.raycaster = None
            self._inline_raycast()

    def publish_state(self, t, js, tf, objs):
        w = self.world
        if js:
            self.out.joint_state(w.joint_positions(), w.joint_velocities(), t)
        if tf:
            L = w.link_poses()
            self.out.tf([(invert(L[p]) @ L[c], p, c) for c, p in self.parents.items() if c in L and p in L], t)
        if objs:
            self.out.objects(w.object_poses(), w.object_velocities(), self.T_camera_base, self.cam.frame_id, t)

    def publish_frame(self, f):
        """A rendered frame: RGB (and depth + segmentation when they are not ray-cast);
        answers the RGB requests it covers."""
        self.out.frame(f, self.cam, with_depth=not self.raycasting, with_seg=self.publish_seg and not self.raycasting)
        for entry in [e for e in self.rgb_waiters if e[0] <= f.time + 1e-9]:
            self.rgb_waiters.remove(entry)
            entry[1](True, f"rgb frame of sim time {f.time:.3f} published")

    def camera(self, t):
        if self.renderer is None:
            self.publish_frame(self.world.render())
            return
        if self.camera_sync:
            f = self.renderer.render(self.world.state())
            if f is not None:
                self.publish_frame(f)
            else:
                self.log(f"render failed: {self.renderer.error}")
            return
        f = self.renderer.poll()
        if f is not None:
            self.publish_frame(f)
        # renderer busy: render as soon as it is free (frames are never queued up)
        self.cam_due = not self.renderer.request(self.world.state())

    def close(self):
        if self.renderer is not None:
            self.renderer.close()
        if self.raycaster is not None:
            self.raycaster.close()


class Outbox:
    """Publishes small messages from a thread of its own, through synchronous publishers
    (``queue_size=None``), in the order they were handed over.

    Why: a rospy publisher with a queue gives each subscriber connection a thread, and
    every ``publish`` wakes each of them and yields (``time.sleep(0)`` in rospy's
    ``QueuedConnection.write_data``). /clock at 240 Hz to ~10 subscribers made that
    ~2 400 thread hand-offs a sim second, about a fifth of the sim's CPU. Here one thread
    is woken per batch and writes to every connection itself. The sim's loop never waits
    for a socket: when the thread falls behind by more than ``maxlen`` messages (a peer
    that stopped reading), the oldest are dropped, as a publisher queue drops them."""

    def __init__(self, maxlen: int = 2000):
        import collections
        import threading
        self._q = collections.deque(maxlen=maxlen)
        self._cv = threading.Condition()
        self._thread = threading.Thread(target=self._run, daemon=True, name="sim outbox")
        self._thread.start()

    def put(self, publisher, msg):
        with self._cv:
            self._q.append((publisher, msg))
            self._cv.notify()

    def _run(self):
        import rospy
        while not rospy.is_shutdown():
            with self._cv:
                while not self._q:
                    self._cv.wait(0.5)
                    if rospy.is_shutdown():
                        return
                batch = list(self._q)
                self._q.clear()
            for pub, msg in batch:
                try:
                    pub.publish(msg)
                except Exception as e:  # a closed topic at shutdown; never let one message stop the rest
                    if not rospy.is_shutdown():
                        rospy.logwarn_throttle(10.0, "sim: publishing on %s failed: %s", pub.name, e)


class RosOutputs:
    """The sim's outputs on ROS topics (made at construction: call after init_node).

    The small high-rate topics (/clock, /joint_states, /tf, the object and gripper states)
    go through an :class:`Outbox`; images keep rospy's queued publishers (a queue of 2 per
    subscriber: a slow image reader never holds up the others). Messages nobody subscribes
    to (the segmentation, the objects in base) are not built."""

    def __init__(self, diag=None):
        import warnings

        import rospy
        import tf2_ros
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, Image, JointState
        from tf2_msgs.msg import TFMessage
        from tradedctl.msg import ObjectsState
        from tradedctl.ros.health import Counted
        P = lambda topic, cls, n: rospy.Publisher(topic, cls, queue_size=n)

        def S(topic, cls):    # synchronous: written by the outbox thread
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SyntaxWarning)   # rospy's "explicit queue_size" advice
                return rospy.Publisher(topic, cls, queue_size=None)
        C = (lambda p, name: Counted(p, diag, name)) if diag is not None else (lambda p, name: p)
        self.rospy, self.Clock, self.TFMessage = rospy, Clock, TFMessage
        self._S, self.outbox = S, Outbox()
        self.clock_pub, self.js_pub, self.tf_pub = S("/clock", Clock), S("/joint_states", JointState), \
            S("/tf", TFMessage)
        self.depth_pub = C(P("/camera/depth/image", Image, 2), "depth out")
        self.depth_info_pub = P("/camera/depth/camera_info", CameraInfo, 2)
        self.rgb_pub = C(P("/camera/rgb/image_raw", Image, 2), "rgb out")
        self.rgb_info_pub = P("/camera/rgb/camera_info", CameraInfo, 2)
        self.seg_pub = P("/sim/segmentation", Image, 2)
        self.objects_pub, self.objects_base_pub = S("/sim/objects_state", ObjectsState), \
            S("/sim/objects_state_base", ObjectsState)
        self.static_tf = tf2_ros.StaticTransformBroadcaster()
        self.ee_pubs = {}

    def _stamp(self, t):
        return self.rospy.Time.from_sec(t)

    def static(self, transforms, t):
        from tradedctl.ros.sim import transform_msg
        self.static_tf.sendTransform([transform_msg(T, p, c, self._stamp(t)) for T, p, c in transforms])

    def rgb_listeners(self) -> int:
        """Subscribers of the RGB image and its camera_info."""
        return self.rgb_pub.get_num_connections() + self.rgb_info_pub.get_num_connections()

    def clock(self, t):
        self.outbox.put(self.clock_pub, self.Clock(clock=self._stamp(t)))

    def joint_state(self, positions, velocities, t):
        from tradedctl.ros.sim import joint_state_msg
        self.outbox.put(self.js_pub, joint_state_msg(positions, velocities, self._stamp(t)))

    def gripper_state(self, arm, state, t):
        """``/robot/end_effector/<arm>_gripper/state`` (EndEffectorState), as a Baxter reports it."""
        from tradedctl.msg import EndEffectorState
        from tradedctl.ros.sim import end_effector_state_msg
        if arm not in self.ee_pubs:
            self.ee_pubs[arm] = self._S(f"/robot/end_effector/{arm}_gripper/state", EndEffectorState)
        self.outbox.put(self.ee_pubs[arm], end_effector_state_msg(state, self._stamp(t)))

    def tf(self, transforms, t):
        from tradedctl.ros.sim import transform_msg
        s = self._stamp(t)
        self.outbox.put(self.tf_pub, self.TFMessage([transform_msg(T, p, c, s) for T, p, c in transforms]))

    def objects(self, poses, velocities, T_camera_base, frame_id, t):
        from tradedctl.ros.sim import objects_state_msg
        s = self._stamp(t)
        self.outbox.put(self.objects_pub, objects_state_msg(poses, velocities, T_camera_base, frame_id, s))
        if self.objects_base_pub.get_num_connections():
            self.outbox.put(self.objects_base_pub, objects_state_msg(poses, velocities, np.eye(4), "base", s))

    def depth(self, depth, seg, cam, t):
        from tradedctl.ros.convert import array_to_depth_image, camera_info_msg
        from tradedctl.ros.sim import segmentation_msg
        s = self._stamp(t)
        self.depth_pub.publish(array_to_depth_image(depth, cam.frame_id, s))
        self.depth_info_pub.publish(camera_info_msg(cam, s))
        if seg is not None and self.seg_pub.get_num_connections():
            self.seg_pub.publish(segmentation_msg(seg, cam.frame_id, s))

    def frame(self, f, cam, with_depth: bool, with_seg: bool):
        from tradedctl.ros.convert import array_to_depth_image, array_to_rgb_image, camera_info_msg
        from tradedctl.ros.sim import segmentation_msg
        s = self._stamp(f.time)
        info = camera_info_msg(cam, s)
        if with_depth:
            self.depth_pub.publish(array_to_depth_image(f.depth, cam.frame_id, s))
            self.depth_info_pub.publish(info)
        self.rgb_pub.publish(array_to_rgb_image(f.rgb, cam.frame_id, s))
        self.rgb_info_pub.publish(info)
        if with_seg and self.seg_pub.get_num_connections():
            self.seg_pub.publish(segmentation_msg(f.seg, cam.frame_id, s))


def trajectory_action(core: SimCore, p: dict):
    """Baxter's FollowJointTrajectory action server on the core's arm (``p``: the
    ``~follow_joint_trajectory`` params); attached to the core (its tick, its reset)."""
    from types import SimpleNamespace
    from tradedctl.ros.joint_trajectory_action import JointTrajectoryActionServer
    w = core.world
    arm = p.get("arm", "right")
    robot = SimpleNamespace(
        time=lambda: w.time, joint_positions=w.joint_positions, joint_velocities=w.joint_velocities,
        check=core.check_for_action, start=lambda n, t, Q: w.start_trajectory(n, t, Q),
        stop=w.stop_joints, busy=w.trajectory_active)

    def submit(fn):
        core.commands.put(lambda done: (fn(), done(True, "")), lambda ok, msg: None)
    tol = {k: p[k] for k in ("path_tolerance", "goal_tolerance", "goal_time", "stopped_velocity_tolerance")
           if k in p}
    core.fjt = JointTrajectoryActionServer(p.get("name", f"/robot/limb/{arm}/follow_joint_trajectory"),
                                           baxter.arm_joint_names(arm), robot, submit,
                                           feedback_rate=float(p.get("feedback_rate", 50.0)), **tol)
    return core.fjt


def advertise(core: SimCore):
    """The sim's services on ROS (call after init_node): /sim/execute_trajectory,
    /sim/set_gripper, /sim/reset, /sim/set_object_pose, /camera/rgb/request.
    A malformed request is answered with success false, nothing moved."""
    import rospy
    from std_srvs.srv import SetBool, SetBoolResponse, Trigger, TriggerResponse
    from tradedctl.ros.convert import msg_to_pose
    from tradedctl.ros.sim import trajectory_from_msg
    from tradedctl.srv import ExecuteTrajectory, ExecuteTrajectoryResponse, SetObjectPose, SetObjectPoseResponse

    def execute(req):
        try:
            names, t, Q = trajectory_from_msg(req.trajectory)
        except ValueError as e:
            return ExecuteTrajectoryResponse(False, str(e))
        return ExecuteTrajectoryResponse(*core.execute(names, t, Q))

    def set_pose(req):
        try:
            T = msg_to_pose(req.pose)
        except ValueError as e:
            return SetObjectPoseResponse(False, f"{req.name}: {e}; world unchanged")
        return SetObjectPoseResponse(*core.set_object_pose(req.name, T))
    return [rospy.Service("/sim/execute_trajectory", ExecuteTrajectory, execute),
            rospy.Service("/sim/set_gripper", SetBool, lambda r: SetBoolResponse(*core.gripper(bool(r.data)))),
            rospy.Service("/sim/reset", Trigger, lambda r: TriggerResponse(*core.reset())),
            rospy.Service("/sim/set_object_pose", SetObjectPose, set_pose),
            rospy.Service("/camera/rgb/request", Trigger, lambda r: TriggerResponse(*core.rgb_request()))]
