#!/usr/bin/env python3
"""rostest: teleop.launch hosts:=split. One Early pick completes with perception
(object_initializer, particle_tracker), intent, and planning + supervision (planner,
traded_control) each bound to its own loopback address; the master lists each node at
its group's address, TCPROS connections are established on each of those addresses,
and each group wrote its own folders (the planner its cache)."""
import os
import socket
import struct
import unittest
from pathlib import Path
from urllib.parse import urlparse

import rosgraph
import rospy
import rostest

from rt_teleop import watch_episode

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


class TeleopSplitTest(unittest.TestCase):
    def test_one_pick_across_three_hosts(self):
        seen = watch_episode(200.0)
        status, user_order, lifted = seen["status"], seen["user_order"], seen["lifted"]
        self.assertEqual(status.get("phase"), "done", f"episode did not finish: {status}")
        self.assertEqual(status.get("picks_total"), 1)
        self.assertEqual(len(user_order), 1, f"demonstrations: {user_order}")
        self.assertEqual(lifted, user_order, f"lifted {lifted}, user chose {user_order}")
        master = rosgraph.Master("/rt_teleop_split")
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


if __name__ == "__main__":
    rospy.init_node("rt_teleop_split")
    rostest.rosrun("tradedctl", "teleop_split_hosts", TeleopSplitTest)
