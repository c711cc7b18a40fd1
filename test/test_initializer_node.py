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


# -- on-demand camera subscriptions (CameraTopics) -----------------------------------
def _camera_world():
    """A fake camera behind fake subscriptions: each sleep of the waiting core is one
    camera tick delivering depth + camera_info (and the RGB frame once asked for)."""
    import numpy as np
    import rospy
    from sensor_msgs.msg import CameraInfo
    from tradedctl.ros.convert import array_to_depth_image, array_to_rgb_image
    from tradedctl.ros.initializer import InitializerCore
    from tradedctl.ros.initializer_node import CameraTopics

    w = SimpleNamespace(t=10.0, events=[], subs={}, rgb_asked=None, connected=True)

    class Init:       # the detector + registration, reduced to what the core passes it
        def find(self, rgb, depth, wanted, camera=None):
            w.events.append(("detect", int(rgb[0, 0, 0])))
            return SimpleNamespace(found=[], missing={}, seconds=0.0)

    core = InitializerCore(Init())

    class Sub:
        def __init__(self, topic, which, cb):
            self.which, self.cb = which, cb
            w.subs[which] = self
            w.events.append(("subscribe", which))

        def unregister(self):
            w.subs.pop(self.which, None)
            w.events.append(("unregister", self.which))

        def get_num_connections(self):
            return int(w.connected)

    def tick(dt):
        w.t += 1.0 / 30
        stamp = rospy.Time.from_sec(w.t)
        if "depth" in w.subs:
            w.subs["depth"].cb(array_to_depth_image(np.ones((12, 16), np.float32), "head_camera", stamp))
        if "info" in w.subs:
            info = CameraInfo(width=16, height=12, K=[10.0, 0, 8.0, 0, 10.0, 6.0, 0, 0, 1])
            info.header.stamp, info.header.frame_id = stamp, "head_camera"
            w.subs["info"].cb(info)
        if w.rgb_asked is not None and "rgb" in w.subs:
            w.subs["rgb"].cb(array_to_rgb_image(np.full((12, 16, 3), w.rgb_asked, np.uint8), "head_camera",
                                                rospy.Time.from_sec(w.t)))
            w.rgb_asked = None

    def request_rgb():
        w.events.append(("request", sorted(w.subs)))
        w.rgb_asked = 7            # the frame of now, told apart by its colour
    core.request_rgb = request_rgb
    core.source = CameraTopics(core, Sub, {"rgb": "/rgb", "depth": "/depth", "info": "/info"}, timeout=1.0,
                               sleep=tick, now=lambda: w.t)
    return core, w


def test_a_find_subscribes_asks_for_rgb_once_connected_and_unsubscribes():
    core, w = _camera_world()
    resp, _ = core.find(["cup"])
    kinds = [e[0] for e in w.events]
    assert kinds[:3] == ["subscribe"] * 3, w.events
    assert w.events[3] == ("request", ["depth", "info", "rgb"])     # every topic up before the RGB request
    assert kinds[4:7] == ["unregister"] * 3 and not w.subs and not core.source.is_open()
    assert w.events[7:] == [("detect", 7)]      # on the RGB frame asked for, after unsubscribing
    assert resp.success and "found 0 object(s)" in resp.message
    # a second find subscribes again and never pairs the frames kept from the first
    w.events.clear()
    core.request_rgb = lambda: w.events.append(("request", sorted(w.subs)))   # this camera sends no RGB now
    resp, _ = core.find(["cup"])
    assert not any(e[0] == "detect" for e in w.events)
    assert resp.success is False and "no rgb image received yet" in resp.message
    assert core.source.opened == 2 and not w.subs


def test_auto_start_holds_the_camera_open_and_waits_for_depth_only():
    core, w = _camera_world()
    node = InitializerNodeCore(core, TrackerCalls(lambda t, o, s: (True, ""), lambda t, o: (True, "")),
                               lambda: w.t, lambda dt: None, threaded=False)
    node.sleep = lambda dt: core.source.sleep(dt)
    node.auto_start(["cup"], ["particle_tracker"], tries=2)
    assert core.source.opened == 1                                 # one subscription for the wait and the find
    assert [e for e in w.events if e[0] == "detect"] == [("detect", 7)]
    assert not w.subs and not core.source.is_open()
