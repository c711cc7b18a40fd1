"""``/diagnostics`` for a node: publishes a :class:`tradedctl.health.Health`
through Debian's ``diagnostic_updater`` once a second (wall clock, so a node
on simulated time still reports while ``/clock`` is silent).

    health = NodeDiagnostics("particle_tracker")       # after rospy.init_node
    health.expect_input("depth", min_rate=5, max_age=2.0)
    health.tick("depth")                                # in the callback
    health.error("frame skipped: depth 1e30 beyond far = 10 m")
    health.dependency("/particle_tracker/run_object_tracker", True)

``rostopic echo /diagnostics`` shows one status per node (name ``<node>:
health``, hardware_id ``tradedctl``) with the input rates and ages, counters,
the dependencies and the last error.
"""
from __future__ import annotations

import threading
import time

import rospy

from tradedctl.health import Health


class NodeDiagnostics:
    def __init__(self, name: str | None = None, period: float = 1.0, window: float = 5.0):
        import diagnostic_updater
        self.health = Health(window=window)
        self._lock = threading.Lock()
        self.name = name or rospy.get_name().lstrip("/")
        self.updater = diagnostic_updater.Updater()
        self.updater.setHardwareID("tradedctl")
        self.updater.add("health", self._run)       # published as "<node>: health"
        self._period = float(period)
        threading.Thread(target=self._loop, daemon=True, name="diagnostics").start()

    @staticmethod
    def now() -> float:
        return time.monotonic()

    def expect_input(self, name, min_rate=None, max_age=None, required=True):
        with self._lock:
            self.health.expect_input(name, min_rate, max_age, required)

    def tick(self, name: str) -> None:
        with self._lock:
            self.health.tick(name, self.now())

    def error(self, message: str) -> None:
        with self._lock:
            self.health.error(message, self.now())

    def count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self.health.count(key, n)

    def value(self, key: str, text: str) -> None:
        with self._lock:
            self.health.value(key, text)

    def dependency(self, name: str, ok: bool, message: str = "") -> None:
        with self._lock:
            self.health.dependency(name, ok, self.now(), message)

    def _run(self, stat):
        with self._lock:
            r = self.health.report(self.now())
        stat.summary(r.level if r.level <= 2 else 3, r.message)
        for k, v in r.values:
            stat.add(k, v)
        return stat

    def _loop(self):
        while not rospy.is_shutdown():
            try:
                self.updater.force_update()
            except Exception as e:  # a closed publisher at shutdown
                if not rospy.is_shutdown():
                    rospy.logwarn_throttle(10, "diagnostics: %s", e)
            time.sleep(self._period)


class Counted:
    """A publisher whose messages are counted as an output rate in ``/diagnostics``:
    ``pub = Counted(rospy.Publisher(...), diag, "hand out")``; ``pub.publish(m)``."""

    def __init__(self, publisher, diagnostics: NodeDiagnostics, name: str):
        self.publisher, self.diag, self.name = publisher, diagnostics, name

    def publish(self, *args, **kwargs):
        self.publisher.publish(*args, **kwargs)
        self.diag.tick(self.name)

    def __getattr__(self, attr):       # get_num_connections, name, unregister, ...
        return getattr(self.publisher, attr)
