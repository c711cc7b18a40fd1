#!/usr/bin/env python3
"""rostest: a whole Early episode through teleop.launch lifts the three objects
in the order the simulated user reached for them. ``watch_episode`` is also
what ``rt_teleop_bag.py`` follows its episode with."""
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String
from tradedctl.msg import ObjectsState, TradedControlStatus

TABLE_TOP_Z = -0.15     # base frame (scene/workspace.py)
LIFT = 0.10


def watch_episode(timeout: float) -> dict:
    """Follow a teleop.launch episode until traded_control's status says ``done``
    (or ``timeout`` sim seconds): ``user_order`` (the objects of the start key
    presses), ``lifted`` (objects risen LIFT above the table, in order),
    ``status`` (the last TradedControlStatus, as a dict) and ``phases`` (every
    phase it went through, in order) and ``diagnostics`` ({node: (level,
    message)}, the last /diagnostics status of each node)."""
    seen = {"user_order": [], "lifted": [], "status": {}, "phases": [], "diagnostics": {}}

    def on_diagnostics(m):
        for st in m.status:
            seen["diagnostics"][st.name.split(":")[0]] = (st.level, st.message)

    def on_key(m):
        p = m.data.split()
        if p and p[0] == "start" and len(p) >= 2:
            seen["user_order"].append(p[1])

    def on_scene(m):
        for o in m.objects_state:
            if o.pose.pose.position.z > TABLE_TOP_Z + LIFT and o.name not in seen["lifted"]:
                seen["lifted"].append(o.name)

    def on_status(m):
        seen["status"] = {k: getattr(m, k) for k in m.__slots__ if k != "header"}
        if not seen["phases"] or seen["phases"][-1] != m.phase:
            seen["phases"].append(m.phase)

    rospy.Subscriber("/hand_replay/key", String, on_key)
    rospy.Subscriber("/sim/objects_state_base", ObjectsState, on_scene)
    rospy.Subscriber("/traded_control/status", TradedControlStatus, on_status)
    rospy.Subscriber("/diagnostics", DiagnosticArray, on_diagnostics)
    deadline = rospy.get_time() + timeout
    while not rospy.is_shutdown() and seen["status"].get("phase") != "done" and rospy.get_time() < deadline:
        rospy.sleep(0.2)
    rospy.sleep(0.5)
    return seen


class TeleopTest(unittest.TestCase):
    def test_three_objects_lifted_in_the_users_order(self):
        seen = watch_episode(400.0)
        status, user_order, lifted = seen["status"], seen["user_order"], seen["lifted"]
        self.assertEqual(status.get("phase"), "done", f"episode did not finish: {status}")
        self.assertEqual(len(user_order), 3, f"demonstrations: {user_order}")
        self.assertEqual(sorted(user_order), ["bowl", "cube", "cup"])
        self.assertEqual(lifted, user_order, f"lifted {lifted}, user chose {user_order}")
        self.assertEqual(status.get("picks_total"), 3)
        self.assertIn("executing", seen["phases"], f"phases: {seen['phases']}")
        # every node of teleop.launch says on /diagnostics that it is alive
        nodes = {"sim", "object_initializer", "particle_tracker", "intent", "planner", "traded_control",
                 "hand_replay"}
        self.assertLessEqual(nodes, set(seen["diagnostics"]), f"diagnostics from {sorted(seen['diagnostics'])}")


if __name__ == "__main__":
    rospy.init_node("rt_teleop")
    rostest.rosrun("tradedctl", "teleop_early_episode", TeleopTest)
