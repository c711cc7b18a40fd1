#!/usr/bin/env python3
"""rostest (issues 15 and 16), teleop.launch hosts:=split: kill ``~node`` (SIGKILL)
during pick 0's ``~phase``.

Issue 15: the episode completes, the status showed ``recovering`` naming the
node, the pick was planned and not failed for the fault, and the result file
parses as strict JSON.
Issue 16: perception (object_initializer, particle_tracker), intent, and
planning + supervision (planner, traded_control) are each bound to their own
loopback address (the respawned node too); TCPROS connections are established
on each of those addresses; each group wrote its own folders (the planner its
cache)."""
import json
import os
import socket
import struct
import time
import unittest
from pathlib import Path
from urllib.parse import urlparse

import rosgraph
import rospy
import rostest
from tradedctl.msg import TradedControlStatus
from tradedctl.ros.fault_injector import Injector

GROUPS = {"127.0.0.2": ("/object_initializer", "/particle_tracker"), "127.0.0.3": ("/intent",),
          "127.0.0.4": ("/planner", "/traded_control")}


def established_local_addresses() -> dict:
    """{local IPv4 address: count} of established TCP connections (/proc/net/tcp)."""
    out = {}
    with open("/proc/net/tcp") as f:
        next(f)
        for line in f:
            p = line.split()
            local, state = p[1], p[3]
            if state != "01":        # ESTABLISHED
                continue
            ip = socket.inet_ntoa(struct.pack("<I", int(local.split(":")[0], 16)))
            out[ip] = out.get(ip, 0) + 1
    return out


class TeleopSplitKillTest(unittest.TestCase):
    def test_killed_node_is_named_and_the_episode_completes_across_three_hosts(self):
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
        # issue 15: the kill, 'recovering' naming the node, the episode's end, strict JSON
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
        # issue 16: every group at its own address (the respawned node included), TCPROS on
        # each address, each group's own folders
        master = rosgraph.Master("/rt_teleop_split_kill")
        for ip, nodes in GROUPS.items():
            for n in nodes:
                self.assertEqual(urlparse(master.lookupNode(n)).hostname, ip, n)
        conns = established_local_addresses()
        for ip in GROUPS:
            self.assertGreater(conns.get(ip, 0), 0, f"no established TCP connection on {ip}: {conns}")
        root = Path(rospy.get_param("~hosts_dir"))
        for g in ("perception", "intent", "planning"):
            for sub in ("ros/log", "cache", "tmp"):
                self.assertTrue((root / g / sub).is_dir(), root / g / sub)
        self.assertTrue((root / "planning" / "cache" / "baxter.urdf").is_file(),
                        "the planner did not write its own cache")
        rospy.loginfo("rt_teleop_split_kill: killed %s in %s; named after %.2f s; summary %s", node,
                      inj.kill["phase"], named[0]["wall"] - inj.kill["wall"], d["summary"])


if __name__ == "__main__":
    rospy.init_node("rt_teleop_split_kill")
    rostest.rosrun("tradedctl", "teleop_split_kill_intent", TeleopSplitKillTest)
