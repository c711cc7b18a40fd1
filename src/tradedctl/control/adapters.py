"""In-process adapters of the pick ports (``control/ports.py``): the library
objects the nodes wrap (World, ObjectInitializer, MultiObjectTracker,
GraspPlanner), on one simulated clock.

The clock is the episode's time: planning adds the planner's measured
seconds (a real robot waits for them), perception adds the measured seconds of
a find (the node's ``find_objects`` call takes them too), robot motion adds the
sim seconds it took.

Measured seconds are :func:`compute_seconds`: the wall seconds, but never more
than the CPU seconds this process spent in the call (session 7). The benchmarks
run on a shared machine; at nice 19 under load 5-11, a find that needs 0.3-0.6 s
of CPU took 3-19 wall seconds and a plan that needs 0.1 s took 0.7-4.2 s
(``logs/s7/t3diag.py``, Table III episodes on seeds 20-22), so an episode's
duration measured the other jobs' load more than the robot: A -> B Table III
seeds 7-10 had Early pauses of 3-5.4 s between picks where the other rounds had
1-1.5 s. What a dedicated robot computer waits for is the computation itself: the
CPU seconds of a single-threaded call under contention, the wall seconds of a
multi-threaded one on free cores (then the CPU seconds are the larger). The
``--ros`` episodes run in real time and are not affected.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from tradedctl.control.ports import Found, Gripper, Plan
from tradedctl.scene import baxter, catalogue


def compute_seconds(wall: float, cpu: float) -> float:
    """Seconds a call's computation costs the episode: ``min(wall, cpu)`` (see the module
    docstring), never negative."""
    return max(0.0, min(float(wall), float(cpu)))


class _Timed:
    """Wall and process CPU seconds of a ``with`` block; ``seconds``: :func:`compute_seconds`."""

    def __enter__(self):
        self.w0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.w0, time.process_time() - self.c0
        self.seconds = compute_seconds(self.wall, self.cpu)
        return False


class SimClock:
    def __init__(self, t: float = 0.0):
        self.t = float(t)

    def now(self) -> float:
        return self.t


def track_request(name: str, T_cam_obj):
    """A tracker request for a catalogue object, its mesh named as ObjectOri."""
    from tradedctl.perception.tracking import TrackRequest
    spec = catalogue.spec(name)
    return TrackRequest(name, spec.mesh_path, T_cam_obj,
                        (catalogue.MESH_PACKAGE, catalogue.MESH_DIRECTORY, spec.mesh_file))


class LibraryPerception:
    """ObjectInitializer (find) + MultiObjectTracker (track) on the World's
    noisy depth; ``tracker_frames`` frames are tracked after each (re)start."""

    def __init__(self, world, initializer, tracker_kind: str, clock: SimClock, seed: int = 0,
                 tracker_frames: int = 15):
        from tradedctl.perception.tracking import MultiObjectTracker
        self.world, self.init, self.clock = world, initializer, clock
        self.tracker = MultiObjectTracker(tracker_kind, camera=world.camera, seed=seed)
        self.seed, self.frames, self.restarts = seed, tracker_frames, 0
        self._found = {}            # name -> T_cam_obj of the last find

    def _T_bc(self):
        return self.world.camera.T_base_camera

    def objects(self) -> dict:
        return {s.name: self._T_bc() @ s.T_cam_obj for s in self.tracker.states()}

    def find(self, names) -> Found:
        with _Timed() as tm:
            frame = self.world.render()
            res = self.init.find(frame.rgb, frame.depth, list(names), camera=self.world.camera)
        self.clock.t += tm.seconds
        self._found = {f.name: f.T_mesh for f in res.found}
        return Found({n: self._T_bc() @ T for n, T in self._found.items()},
                     "; ".join(f"{n}: {why}" for n, why in res.missing.items()))

    def track(self, names) -> str:
        if not names:
            self.tracker.stop()
            return ""
        current = {s.name: s.T_cam_obj for s in self.tracker.states()}
        missing = [n for n in names if n not in self._found and n not in current]
        if missing:
            return f"no pose to track {', '.join(missing)} from"
        self.tracker.track([track_request(n, self._found.get(n, current.get(n))) for n in names])
        self.settle()
        return ""

    def settle(self):
        """Track ``tracker_frames`` frames of the static scene (the tracker converges)."""
        from tradedctl.perception.tracking import SimFrames
        if not self.tracker.names:
            return
        frames = SimFrames(self.world, noise=True, static=True, seed=self.seed + 1000 * self.restarts)
        self.restarts += 1
        for _, t, depth in frames.frames(self.frames):
            self.tracker.update(depth, self.world.time + t)


class LibraryPlanner:
    """GraspPlanner from the World's joint state and the perceived poses."""

    def __init__(self, planner, world, perception, clock: SimClock, arm: str = "right"):
        self.planner, self.world, self.perception, self.clock = planner, world, perception, clock
        self.joints = baxter.arm_joint_names(arm)

    def plan(self, object_name, direction, motion) -> Plan:
        q = self.world.joint_positions()
        with _Timed() as tm:
            res = self.planner.plan(np.array([q[n] for n in self.joints]), self.perception.objects(),
                                    object_name, direction, motion)
        spent = compute_seconds(res.planning_time, tm.cpu)   # the planner's own wall seconds, CPU-bounded
        self.clock.t += spent
        dur = float(res.times[-1]) if res.success and len(res.times) else 0.0
        return Plan(res.success, res.message, spent, res, dur)


class WorldRobot:
    """The World's arm and gripper; sim seconds go onto the clock."""

    def __init__(self, world, clock: SimClock, arm: str = "right"):
        self.world, self.clock, self.arm = world, clock, arm

    def execute(self, plan: Plan):
        w0 = self.world.time
        r = plan.trajectory
        ok, msg = self.world.execute_trajectory(r.joint_names, r.times, r.positions)
        self.clock.t += self.world.time - w0
        return ok, msg

    def back_out(self, plan: Plan):
        """The plan's trajectory backwards (its end is where the arm is)."""
        r = plan.trajectory
        t = np.asarray(r.times, dtype=float)
        back = dataclasses.replace(r, times=t[-1] - t[::-1], positions=np.asarray(r.positions)[::-1])
        return self.execute(Plan(True, "back out", 0.0, back, float(t[-1])))

    def gripper(self, closed: bool) -> Gripper:
        w0 = self.world.time
        ok, msg = self.world.set_gripper(self.arm, closed=closed)
        self.clock.t += self.world.time - w0
        holding = (self.world.held_object(self.arm) is not None) if closed and ok else None
        return Gripper(ok, msg, holding)
