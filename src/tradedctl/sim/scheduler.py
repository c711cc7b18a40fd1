"""The sim loop's timing and its command queue: pure logic, no pybullet, no ROS.

* :class:`MultiRate`: which output streams (clock, joint states, tf, objects,
  camera, depth) fall due at a sim time; a stream that fell behind skips to
  its next slot instead of bursting.
* :class:`Pacer`: how long to sleep to run at ``real_time_factor`` x real time
  (0 = as fast as possible); restarted after each command, whose own time
  does not count. A sim that fell behind catches up at most ``max_lag`` wall
  seconds; the rest is forgiven, so it never runs faster than the factor for
  long (a burst would turn the other nodes' wall-time latencies into sim
  seconds, and feed them frames faster than real time).
* :class:`CommandQueue`: service threads queue commands to the one thread that
  owns the world and block until they are answered; a command may leave a
  *pending* completion (a predicate polled each step, a finish callback)
  that answers it later, e.g. a trajectory at its end; a reset cancels
  pending ones with a message.
"""
from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass
from typing import Callable, Dict


class MultiRate:
    def __init__(self, rates: Dict[str, float], t0: float = 0.0):
        """``rates``: stream -> Hz (<= 0: never due)."""
        self.period = {k: (1.0 / r if r > 0 else math.inf) for k, r in rates.items()}
        self.next = {k: float(t0) for k in rates}

    def due(self, t: float) -> set:
        out = set()
        for k, p in self.period.items():
            if p == math.inf or t + 1e-9 < self.next[k]:
                continue
            out.add(k)
            self.next[k] += p * max(1, math.floor((t - self.next[k]) / p) + 1)
        return out


class Pacer:
    def __init__(self, real_time_factor: float = 1.0, clock: Callable[[], float] = time.monotonic,
                 max_lag: float = 0.2):
        self.rtf, self.clock, self.max_lag = float(real_time_factor), clock, float(max_lag)
        self.restart(0.0)

    def restart(self, sim_t: float):
        self.wall0, self.sim0 = self.clock(), float(sim_t)

    def ahead(self, sim_t: float) -> float:
        """Seconds of wall time the sim is ahead of its pace (sleep that long; <= 0: none)."""
        if self.rtf <= 0:
            return 0.0
        a = (sim_t - self.sim0) / self.rtf - (self.clock() - self.wall0)
        if a < -self.max_lag:                  # behind by more than max_lag: forgive the rest
            self.wall0 -= self.max_lag + a
            a = -self.max_lag
        return a


@dataclass
class Pending:
    kind: str                          # "trajectory", "gripper", ...
    done: Callable[[], bool]           # polled each step
    finish: Callable[[], None]         # called once done: answers the command
    reply: Callable[[bool, str], None]  # the command's answer, for a cancel


class CommandQueue:
    def __init__(self):
        self.queue = queue.Queue()
        self.pending = []

    def put(self, fn: Callable, done: Callable[[bool, str], None]):
        """Queue ``fn(done)`` for the owner's thread; ``done(success, message)`` answers."""
        self.queue.put((fn, done))

    def call(self, fn: Callable, timeout: float):
        """From a service thread: run ``fn(done)`` in the owner's thread and wait for
        its answer (success, message), at most ``timeout`` s of wall time."""
        ev, out = threading.Event(), {}

        def done(ok, msg):
            out["r"] = (bool(ok), str(msg))
            ev.set()

        self.put(fn, done)
        if not ev.wait(timeout):
            return False, f"timed out after {timeout:.0f} s wall time"
        return out["r"]

    def run_queued(self, on_error: Callable[[Exception], None] = lambda e: None) -> int:
        """In the owner's thread: run every queued command (a raising one is answered
        with an internal error, never kills the loop); returns how many ran."""
        n = 0
        while True:
            try:
                fn, done = self.queue.get_nowait()
            except queue.Empty:
                return n
            try:
                fn(done)
            except Exception as e:  # noqa: BLE001 - a bad request never kills the node
                on_error(e)
                done(False, f"internal error: {e}")
            n += 1

    def add_pending(self, kind: str, done: Callable[[], bool], finish: Callable[[], None],
                    reply: Callable[[bool, str], None]):
        self.pending.append(Pending(kind, done, finish, reply))

    def poll(self):
        """Finish the pending commands that are done."""
        for p in list(self.pending):
            if p.done():
                self.pending.remove(p)
                p.finish()

    def cancel(self, kind: str, message: str):
        """Answer every pending command of ``kind`` with (False, message) and drop it."""
        for p in [p for p in self.pending if p.kind == kind]:
            self.pending.remove(p)
            p.reply(False, message)
