"""tradedctl.health: input rates and ages, dependencies and errors, fed timed events."""
import math

import pytest

from tradedctl.health import ERROR, OK, STALE, WARN, Health, InputMonitor


def test_rate_and_age_from_timed_ticks():
    m = InputMonitor(window=2.0)
    for i in range(31):                     # 30 Hz for 1 s
        m.tick("depth", 10.0 + i / 30.0)
    assert m.rate("depth", 11.0) == pytest.approx(30.0, rel=0.05)
    assert m.age("depth", 11.5) == pytest.approx(0.5)
    assert m.age("never", 11.0) == math.inf
    assert m.rate("depth", 20.0) == 0.0     # all ticks left the window


def test_clock_jumping_back_starts_over():
    m = InputMonitor()
    m.tick("x", 100.0)
    m.tick("x", 1.0)                        # /sim/reset restarted sim time
    assert m.count("x") == 1 and m.age("x", 2.0) == pytest.approx(1.0)


def test_silent_required_input_is_an_error_and_named():
    h = Health()
    h.expect_input("depth", min_rate=20, max_age=1.0)
    assert h.report(0.0).level == STALE
    for i in range(60):
        h.tick("depth", i / 30.0)
    assert h.report(2.0).level == OK
    r = h.report(4.0)                       # 2 s of silence
    assert r.level == ERROR and "depth" in r.message and "silent" in r.message
    assert h.unhealthy_inputs(4.0) == ["depth"]


def test_slow_input_warns():
    h = Health()
    h.expect_input("depth", min_rate=20, max_age=5.0)
    for i in range(11):
        h.tick("depth", i * 0.2)            # 5 Hz
    r = h.report(2.1)
    assert r.level == WARN and "depth: 4.8 Hz (expected >= 20 Hz)" in r.message


def test_dependency_down_is_an_error_until_it_answers():
    h = Health()
    h.dependency("/planner/plan", False, 1.0, "timeout")
    r = h.report(1.5)
    assert r.level == ERROR and "/planner/plan not answering" in r.message
    assert h.down() == ["/planner/plan"]
    h.dependency("/planner/plan", True, 2.0)
    assert h.report(2.5).level == OK and h.down() == []


def test_last_error_warns_for_a_while_and_stays_listed():
    h = Health(error_hold=10.0)
    h.error("frame skipped: depth beyond far", 5.0)
    h.count("frames_rejected")
    r = h.report(6.0)
    assert r.level == WARN and "frame skipped" in r.message
    assert ("frames_rejected", "1") in r.values
    r = h.report(20.0)
    assert r.level == OK and any(k == "last error" for k, _ in r.values)


def test_optional_input_never_makes_the_node_unhealthy():
    h = Health()
    h.expect_input("rgb", max_age=1.0, required=False)
    assert h.report(0.0).level == OK
    h.tick("rgb", 0.0)
    assert h.report(10.0).level <= WARN and h.unhealthy_inputs(10.0) == []
