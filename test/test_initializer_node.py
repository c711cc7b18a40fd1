"""The object_initializer node's core beyond the find (ros/initializer_node.py):
auto start and the re-finding of lost objects, on a fake find and fake tracker
services (no master)."""
from types import SimpleNamespace

from tradedctl.perception.initializer import ReinitPolicy
from tradedctl.ros.initializer_node import InitializerNodeCore, TrackerCalls, parse_names
from tradedctl.srv import FindObjectsResponse
from tradedctl.msg import ObjectState


class FakeFind:
    def __init__(self, fail_first=0, visible=("cup", "cube")):
        self.calls, self.fail_first, self.visible = [], fail_first, set(visible)

    def have_frame(self):
        return True

    def find(self, names):
        self.calls.append(list(names))
        r = FindObjectsResponse()
        if len(self.calls) <= self.fail_first:
            r.success, r.message = False, "no rgb image received yet"
            return r, None
        for n in names or sorted(self.visible):
            if n in self.visible:
                r.found_objects.append(ObjectState(name=n))
        r.success = bool(r.found_objects) and all(n in self.visible for n in names)
        r.message = f"found {len(r.found_objects)} object(s)"
        return r, None


def _node(find, **kw):
    clock = SimpleNamespace(t=0.0)
    tracked, replaced = [], []
    calls = TrackerCalls(lambda t, objs, w: (tracked.append((t, [o.name for o in objs])), (True, "tracking"))[1],
                         lambda t, obj: (replaced.append((t, obj.name)), (True, "replaced"))[1])
    node = InitializerNodeCore(find, calls, lambda: clock.t, lambda dt: setattr(clock, "t", clock.t + dt),
                               policy=ReinitPolicy(1.0, 8.0), threaded=False, **kw)
    return node, clock, tracked, replaced


def test_auto_start_retries_the_find_then_starts_every_tracker():
    find = FakeFind(fail_first=2)
    node, clock, tracked, _ = _node(find)
    out = node.auto_start("[cup, cube]", ["/particle_tracker", "gaussian_tracker"], tries=5)
    assert find.calls == [["cup", "cube"]] * 3 and clock.t >= 2.0
    assert tracked == [("particle_tracker", ["cup", "cube"]), ("gaussian_tracker", ["cup", "cube"])]
    assert [ok for _, ok, _ in out] == [True, True]
    assert parse_names("cup, cube") == ["cup", "cube"] and parse_names(["bowl"]) == ["bowl"]


def test_auto_start_that_finds_nothing_starts_no_tracker():
    node, _, tracked, _ = _node(FakeFind(visible=()))
    assert node.auto_start([], ["particle_tracker"], tries=2) == [] and tracked == []


def _status(names, lost):
    return SimpleNamespace(names=list(names), lost=list(lost))


def test_a_lost_object_is_found_again_and_replaced_at_a_bounded_rate():
    find = FakeFind(visible=("cube",))
    node, clock, _, replaced = _node(find)
    node.on_status(_status(["cup", "cube"], [False, True]), "particle_tracker")
    assert replaced == [("particle_tracker", "cube")] and find.calls == [["cube"]]
    clock.t = 0.5                              # within the period: not tried again
    node.on_status(_status(["cup", "cube"], [False, True]), "particle_tracker")
    assert len(find.calls) == 1
    # the cup lost and not visible: retried with a doubling wait
    for t in (2.0, 2.5, 3.5, 4.0, 6.0):
        clock.t = t
        node.on_status(_status(["cup", "cube"], [True, False]), "particle_tracker")
    cup_tries = [c for c in find.calls if c == ["cup"]]
    assert 2 <= len(cup_tries) <= 3 and ("particle_tracker", "cup") not in replaced
    assert not node.busy.locked()


def test_an_object_no_longer_lost_is_not_replaced():
    find = FakeFind(visible=("cup",))
    node, _, _, replaced = _node(find)
    orig = find.find

    def find_then_recover(names):       # the tracker recovers while the find runs
        node.last_status["particle_tracker"] = _status(["cup"], [False])
        return orig(names)
    find.find = find_then_recover
    node.on_status(_status(["cup"], [True]), "particle_tracker")
    assert find.calls == [["cup"]] and replaced == []


def test_auto_start_runs_once_across_a_respawn():
    params = {"names": ["cup"]}
    g = lambda k, d=None: params.get(k, d)
    node, _, tracked, _ = _node(FakeFind())
    assert node.auto_start_once(g, ["particle_tracker"], params.__setitem__) and params["auto_started"] is True
    respawned, _, tracked2, _ = _node(FakeFind())
    assert respawned.auto_start_once(g, ["particle_tracker"], params.__setitem__) == [] and tracked2 == []
