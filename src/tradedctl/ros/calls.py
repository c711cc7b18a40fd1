"""Service calls with a timeout: rospy's ServiceProxy has none, so the call
runs in a thread that is given up on after ``timeout`` s (the answer, if it
ever comes, is dropped). Used by every node that calls a service and must not
hang on a dead or stuck one.

The timeout is in ROS time (simulated time under ``/use_sim_time``: a
trajectory of 3 sim seconds takes 30 wall seconds when the sim runs at a
tenth of real time on loaded cores), and a call is given up in any case
after ``WALL_FACTOR`` times as many wall seconds (a dead sim stops the clock)."""
from __future__ import annotations

import threading
import time

import rospy

#: A call is given up after this many times its timeout in wall seconds, whatever the ROS clock says.
WALL_FACTOR = 10.0


class Caller:
    """Service calls with a timeout each; remembers which services did not answer."""

    def __init__(self, timeout: float = 30.0, health=None):
        """``health``: optional ``NodeDiagnostics`` told after each call whether the service answered."""
        self.timeout = float(timeout)
        self.unavailable = set()
        self._lock = threading.Lock()
        self.health = health

    def __call__(self, name, srv_type, *args, timeout: float = None):
        """(response, '') when it answered with success; else (response or None, why)."""
        timeout = self.timeout if timeout is None else float(timeout)
        box = {}
        try:
            rospy.wait_for_service(name, timeout=min(5.0, timeout))
        except rospy.ROSException:
            return self._down(name, f"{name} unavailable")

        def run():
            try:
                box["r"] = rospy.ServiceProxy(name, srv_type)(*args)
            except Exception as e:      # ServiceException, shutdown, bad response
                box["e"] = str(e) or type(e).__name__
        th = threading.Thread(target=run, daemon=True)
        th.start()
        t_ros, t_wall = rospy.get_time(), time.monotonic()
        while th.is_alive():
            th.join(0.05)
            if (rospy.get_time() - t_ros >= timeout or time.monotonic() - t_wall >= WALL_FACTOR * timeout
                    or rospy.is_shutdown()):
                break
        if th.is_alive():
            return self._down(name, f"{name} did not answer within {timeout:.0f} s")
        if "e" in box:
            return self._down(name, f"{name}: {box['e']}")
        with self._lock:
            self.unavailable.discard(name)
        if self.health is not None:
            self.health.dependency(name, True)
        r = box["r"]
        return r, "" if getattr(r, "success", True) else (r.message or f"{name} failed")

    def _down(self, name, why):
        with self._lock:
            self.unavailable.add(name)
        if self.health is not None:
            self.health.dependency(name, False, why)
        return None, why
