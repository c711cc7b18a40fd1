"""Service calls with a timeout: rospy's ServiceProxy has none, so the call
runs in a thread that is given up on after ``timeout`` s (the answer, if it
ever comes, is dropped). Used by every node that calls a service and must not
hang on a dead or stuck one."""
from __future__ import annotations

import threading

import rospy


class Caller:
    """Service calls with a timeout each; remembers which services did not answer."""

    def __init__(self, timeout: float = 30.0):
        self.timeout = float(timeout)
        self.unavailable = set()
        self._lock = threading.Lock()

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
        th.join(timeout)
        if th.is_alive():
            return self._down(name, f"{name} did not answer within {timeout:.0f} s")
        if "e" in box:
            return self._down(name, f"{name}: {box['e']}")
        with self._lock:
            self.unavailable.discard(name)
        r = box["r"]
        return r, "" if getattr(r, "success", True) else (r.message or f"{name} failed")

    def _down(self, name, why):
        with self._lock:
            self.unavailable.add(name)
        return None, why
