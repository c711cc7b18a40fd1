#!/usr/bin/env python3
"""rostest (issue 15): kill ``~node`` (SIGKILL) during pick 0's ``~phase`` of a
teleop.launch episode; the episode completes, the status showed
``recovering`` naming the node, the pick was planned and not failed for the
fault, and the result file parses as strict JSON."""
import json
import os
import threading
import time
import unittest

import rospy
import rostest
from tradedctl.msg import TradedControlStatus
from tradedctl.ros.fault_injector import Injector


class TeleopKillTest(unittest.TestCase):
    def test_killed_node_is_named_and_the_episode_completes(self):
        node = rospy.get_param("~node", "intent")
        result = rospy.get_param("~result_file")
        if os.path.exists(result):
            os.remove(result)
        inj = Injector([node], 0, rospy.get_param("~phase", "demonstrating"), rospy.get_param("~delay", 0.3), "")
        last = {}

        def on_status(m):
            inj.on_status(m)
            last["s"] = m
        rospy.Subscriber("/traded_control/status", TradedControlStatus, on_status, queue_size=50)
        deadline = time.time() + 540
        while not rospy.is_shutdown() and time.time() < deadline:
            inj.step()
            if "s" in last and last["s"].phase == "done":
                break
            time.sleep(0.02)
        self.assertIsNotNone(inj.kill, f"never killed {node}; statuses {inj.statuses[-3:]}")
        self.assertTrue(isinstance(inj.kill["pids"][node], int), inj.kill)
        after = [s for s in inj.statuses if s["wall"] >= inj.kill["wall"]]
        named = [s for s in after if s["phase"] == "recovering"
                 and (any(node in u for u in s["unavailable"]) or node in s["message"])]
        self.assertTrue(named, f"no 'recovering' status naming {node}: {after[:5]}")
        self.assertEqual(last["s"].phase, "done", f"episode did not finish: {last.get('s')}")
        time.sleep(1.0)
        with open(result) as f:
            d = json.loads(f.read(), parse_constant=lambda c: self.fail(f"not strict JSON: {c}"))
        # the episode completed its pick: decided and planned (the grasp itself may miss, as
        # without a fault: that is not what this test is about), and not failed for the fault
        self.assertEqual(len(d["picks"]), 1, d["summary"])
        p = d["picks"][0]
        self.assertIsNotNone(p["plan_end"], p)
        for word in ("hand lost", "not running", "unavailable", "did not answer", node):
            self.assertNotIn(word, p["message"], p)
        rospy.loginfo("rt_teleop_kill: killed %s in %s; named after %.2f s; summary %s", node,
                      inj.kill["phase"], named[0]["wall"] - inj.kill["wall"], d["summary"])


if __name__ == "__main__":
    rospy.init_node("rt_teleop_kill")
    rostest.rosrun("tradedctl", "teleop_kill_intent", TeleopKillTest)
