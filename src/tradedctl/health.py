"""Health of a node's inputs and dependencies: pure logic, no ROS, no clock.

DESIGN.md, "Health is part of the data": every node says on ``/diagnostics``
whether its inputs arrive, what went wrong last, and whether the nodes and
services it depends on answer; the supervisor watches the same things to
name a dead node instead of misreporting it. Both use this one class; the
ROS side (``tradedctl.ros.health``) only turns its ``report`` into a
``diagnostic_msgs/DiagnosticStatus``.

Time is always passed in (seconds, any monotonic clock the caller uses), so
the logic is tested with timed events, like ``control/supervisor.py``.

Levels follow ``diagnostic_msgs/DiagnosticStatus``: ``OK`` (0), ``WARN`` (1),
``ERROR`` (2), ``STALE`` (3, nothing heard yet from a required input).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Deque, Dict, List, Optional, Tuple

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


@dataclass(frozen=True)
class Expectation:
    """What a healthy input looks like: at least ``min_rate`` Hz (None: no
    rate floor) and never older than ``max_age`` s (None: may be quiet)."""
    min_rate: Optional[float] = None
    max_age: Optional[float] = None
    required: bool = True           # False: reported, never makes the node unhealthy


@dataclass(frozen=True)
class Report:
    level: int
    message: str
    values: Tuple[Tuple[str, str], ...]

    @property
    def level_name(self) -> str:
        return LEVEL_NAMES[self.level]


class InputMonitor:
    """Arrival times of named inputs over a sliding window: rate and age."""

    def __init__(self, window: float = 5.0, max_samples: int = 2000):
        if not window > 0:
            raise ValueError(f"window must be > 0 s, got {window!r}")
        self.window = float(window)
        self._t: Dict[str, Deque[float]] = {}
        self._max = int(max_samples)

    def tick(self, name: str, t: float) -> None:
        q = self._t.setdefault(name, collections.deque(maxlen=self._max))
        if q and t < q[-1]:          # the clock jumped back (sim reset): start over
            q.clear()
        q.append(float(t))

    def names(self) -> List[str]:
        return list(self._t)

    def count(self, name: str) -> int:
        return len(self._t.get(name, ()))

    def age(self, name: str, now: float) -> float:
        """Seconds since the last arrival; ``inf`` when never heard."""
        q = self._t.get(name)
        return float(now - q[-1]) if q else math.inf

    def rate(self, name: str, now: float) -> float:
        """Arrivals per second over the last ``window`` seconds (0 when fewer than two)."""
        q = self._t.get(name)
        if not q:
            return 0.0
        while q and q[0] < now - self.window:
            q.popleft()
        if len(q) < 2:
            return 0.0
        span = max(now - q[0], q[-1] - q[0])
        return (len(q) - 1) / span if span > 0 else 0.0


class Health:
    """Inputs with expectations, dependencies that answer or not, the last error.

    ``report(now)`` gives the worst level over all of them and a message
    naming every input or dependency that is not as expected.
    """

    def __init__(self, window: float = 5.0, error_hold: float = 10.0):
        self.inputs = InputMonitor(window)
        self.expect: Dict[str, Expectation] = {}
        self.deps: Dict[str, Tuple[bool, str, float]] = {}
        self.error_hold = float(error_hold)
        self.last_error: Optional[Tuple[str, float]] = None
        self.counters: Dict[str, int] = collections.Counter()
        self.values: Dict[str, str] = {}

    # -- feeding ---------------------------------------------------------------
    def expect_input(self, name: str, min_rate: Optional[float] = None, max_age: Optional[float] = None,
                     required: bool = True) -> None:
        self.expect[name] = Expectation(min_rate, max_age, required)

    def tick(self, name: str, now: float) -> None:
        self.inputs.tick(name, now)

    def error(self, message: str, now: float) -> None:
        self.last_error = (str(message), float(now))
        self.counters["errors"] += 1

    def count(self, key: str, n: int = 1) -> None:
        """A named counter shown in the report (e.g. frames rejected)."""
        self.counters[key] += n

    def dependency(self, name: str, ok: bool, now: float, message: str = "") -> None:
        self.deps[name] = (bool(ok), str(message), float(now))

    def value(self, key: str, text: str) -> None:
        """A named figure shown in the report as is (e.g. the pose age at the last plan)."""
        self.values[str(key)] = str(text)

    # -- judging ---------------------------------------------------------------
    def unhealthy_inputs(self, now: float) -> List[str]:
        """Required inputs never received or silent past ``max_age`` (a slow one only warns;
        an optional input is never more than WARN)."""
        return [n for n, (lvl, *_) in self._inputs(now).items() if lvl >= ERROR]

    def down(self) -> List[str]:
        """Dependencies last reported not answering."""
        return [n for n, (ok, _, _) in self.deps.items() if not ok]

    def _inputs(self, now: float) -> Dict[str, Tuple[int, str, float, float]]:
        """{input: (level, why, rate Hz, age s)}."""
        out = {}
        for name in sorted(set(self.expect) | set(self.inputs.names())):
            e = self.expect.get(name, Expectation(required=False))
            age, rate = self.inputs.age(name, now), self.inputs.rate(name, now)
            level, why = OK, ""
            if math.isinf(age):
                level, why = (STALE if e.required else OK), "never received"
            elif e.max_age is not None and age > e.max_age:
                level, why = ERROR, f"silent for {age:.1f} s (max {e.max_age:g} s)"
            elif e.min_rate is not None and rate < e.min_rate:
                level, why = WARN, f"{rate:.1f} Hz (expected >= {e.min_rate:g} Hz)"
            if not e.required:
                level = min(level, WARN)
            out[name] = (level, why, rate, age)
        return out

    def report(self, now: float) -> Report:
        level, problems, values = OK, [], []
        for name, (lvl, why, rate, age) in self._inputs(now).items():
            values.append((f"{name} rate (Hz)", f"{rate:.2f}"))
            values.append((f"{name} age (s)", "never" if math.isinf(age) else f"{age:.2f}"))
            if lvl != OK:
                level = max(level, lvl)
                problems.append(f"{name}: {why}")
        for name, (ok, msg, t) in sorted(self.deps.items()):
            values.append((f"dependency {name}", ("up" if ok else "DOWN") + (f" ({msg})" if msg else "")))
            if not ok:
                level = max(level, ERROR)
                problems.append(f"{name} not answering" + (f": {msg}" if msg else ""))
        for key, n in sorted(self.counters.items()):
            values.append((key, str(n)))
        for key, text in sorted(self.values.items()):
            values.append((key, text))
        if self.last_error is not None:
            msg, t = self.last_error
            values.append(("last error", f"{msg} ({now - t:.1f} s ago)"))
            if now - t <= self.error_hold:
                level = max(level, WARN)
                problems.append(f"last error {now - t:.1f} s ago: {msg}")
        message = "; ".join(problems) if problems else "ok"
        return Report(level, message, tuple(values))


# -- which nodes are alive (the supervisor's view) --------------------------------

@dataclass
class _Node:
    alive: Optional[bool] = None     # None: never answered yet
    pid: Optional[int] = None
    why: str = ""
    misses: int = 0                  # unanswered pings in a row (a timeout, not a refusal)
    seen: bool = False               # answered at least once
    gone: bool = False               # refused (the process is gone), not merely slow to answer


@dataclass(frozen=True)
class TopicWatch:
    node: str
    max_age: float
    needs: Optional[str] = None      # only judged while this input is fresh (e.g. intent while the hand flows)


class Liveness:
    """Which of the nodes a supervisor depends on are alive, and what each is
    failing to do. Pure logic, time passed in (ROS time in the node).

    Fed by the driver with ping answers (``answered`` / ``refused`` /
    ``no_answer``: a refused connection is a dead process at once, an
    unanswered ping only after ``miss_limit`` in a row, a loaded machine
    being slow) and with input arrivals (``tick``) of topics watched through
    ``watch(topic, node, max_age, needs=...)``. A watched topic is judged only
    while it is expected: while ``enable``d and, with ``needs``, while that
    input is fresh; its silence counts from the later of its last message
    and the moment it became expected. ``down(now)`` names each dead or
    silent node with a truthful reason ("intent node not publishing /intent
    (silent 1.3 s)", "planner node not running (connection refused)"). A
    node that answers with another pid (without pids: answers again after
    being down) has restarted: ``restarts()`` hands each restart out once (a restarted
    tracker is empty and must be given its objects again).
    """

    def __init__(self, miss_limit: int = 3):
        self.nodes: Dict[str, _Node] = {}
        self.topics: Dict[str, TopicWatch] = {}
        self.enabled: Dict[str, bool] = {}
        self.inputs = InputMonitor(window=5.0, max_samples=50)
        self.miss_limit = int(miss_limit)
        self._restarted: set = set()
        self._expected: Dict[str, Optional[float]] = {}    # topic -> since when it is expected

    # -- feeding ---------------------------------------------------------------
    def depend(self, node: str) -> None:
        self.nodes.setdefault(node, _Node())

    def watch(self, topic: str, node: str, max_age: float, needs: Optional[str] = None) -> None:
        self.depend(node)
        self.topics[topic] = TopicWatch(node, float(max_age), needs)
        self.enabled.setdefault(topic, True)

    def enable(self, topic: str, on: bool, restart: bool = False) -> None:
        """Judge ``topic``'s freshness only while it is expected (e.g. objects while any are
        tracked); ``restart``: expected afresh from now (its earlier messages do not count,
        e.g. a tracker just given new objects)."""
        self.enabled[topic] = bool(on)
        if restart:
            self._expected[topic] = None
            self.inputs._t.pop(topic, None)

    def tick(self, topic: str, now: float) -> None:
        self.inputs.tick(topic, now)

    def answered(self, node: str, now: float, pid: Optional[int] = None) -> None:
        n = self.nodes.setdefault(node, _Node())
        if n.seen and ((pid is not None and n.pid is not None and pid != n.pid)
                       or ((pid is None or n.pid is None) and n.alive is False)):
            self._restarted.add(node)       # a new process (or, without pids, back after being down)
        n.alive, n.why, n.misses, n.seen, n.gone = True, "", 0, True, False
        if pid is not None:
            n.pid = pid

    def refused(self, node: str, now: float, why: str = "connection refused") -> None:
        n = self.nodes.setdefault(node, _Node())
        if n.seen:                   # never up yet: still "not started yet"
            n.alive, n.why, n.gone = False, why, True

    def no_answer(self, node: str, now: float, why: str = "did not answer a ping") -> None:
        n = self.nodes.setdefault(node, _Node())
        n.misses += 1
        if n.misses >= self.miss_limit and not n.gone:
            n.alive, n.why = False, why

    # -- judging ---------------------------------------------------------------
    def _expected_since(self, topic: str, w: TopicWatch, now: float) -> Optional[float]:
        on = self.enabled.get(topic, True) and (w.needs is None or self.inputs.age(w.needs, now) <= w.max_age)
        if not on:
            self._expected[topic] = None
        elif self._expected.get(topic) is None:
            self._expected[topic] = now
        return self._expected[topic]

    def down(self, now: float) -> Dict[str, str]:
        """{node: why} of every dependency dead, not started yet, or silent on a watched topic.
        Call it regularly (each call also notes when a watched topic became expected)."""
        out: Dict[str, str] = {}
        for name, n in self.nodes.items():
            if n.alive is False:
                out[name] = f"{name} node {'not running' if n.gone else 'not answering'} ({n.why})"
            elif not n.seen:
                out[name] = f"{name} node not started yet"
        for topic, w in self.topics.items():
            since = self._expected_since(topic, w, now)
            if since is None or w.node in out:
                continue
            age = self.inputs.age(topic, now)
            silent = min(age, now - since)
            if silent > w.max_age:
                what = f"silent {silent:.1f} s" if not math.isinf(age) else f"nothing for {silent:.1f} s"
                out[w.node] = f"{w.node} node not publishing {topic} ({what})"
        return out

    def dead(self) -> Dict[str, str]:
        """{node: why} of the dependencies whose process is gone or not started (pings only)."""
        return {name: (f"{name} node {'not running' if n.gone else 'not answering'} ({n.why})" if n.alive is False
                       else f"{name} node not started yet")
                for name, n in self.nodes.items() if n.alive is False or not n.seen}

    def restarts(self) -> set:
        """Nodes that restarted since the last call (each handed out once)."""
        out, self._restarted = self._restarted, set()
        return out
