"""Fault injection for ``python -m tradedctl.experiments.faults``: kill nodes
of a running ``teleop.launch`` at a chosen moment of a pick and record what
``/traded_control/status`` said afterwards.

The moment: the first status of pick ``~pick`` in phase ``~phase``
(demonstrating | planning | executing; a later phase or pick if that one was
too short to be seen), then ``~delay`` wall seconds. The kill: SIGKILL to
the pid each of ``~nodes`` reports (the master's ``lookupNode``, the node's
``getPid``), all at once. Recorded in ``~out`` (JSON, rewritten at each
change): the kill (wall and ROS time, phase, pids) and every status whose
phase or ``unavailable`` changed (wall, ROS time, phase, unavailable,
message). The analysis is in ``tradedctl.experiments.faults``.
"""
from __future__ import annotations

import json
import os
import signal
import time
import xmlrpc.client

import rospy

from tradedctl.msg import TradedControlStatus

ORDER = {"initialising": -1, "waiting": -1, "demonstrating": 0, "planning": 1, "executing": 2}


def node_pid(node: str) -> int:
    import rosgraph
    code, msg, uri = xmlrpc.client.ServerProxy(rosgraph.get_master_uri()).lookupNode(rospy.get_name(), node)
    if code != 1:
        raise RuntimeError(f"{node}: {msg}")
    code, msg, pid = xmlrpc.client.ServerProxy(uri).getPid(rospy.get_name())
    if code != 1:
        raise RuntimeError(f"{node}: {msg}")
    return int(pid)


class Injector:
    def __init__(self, nodes, pick: int, phase: str, delay: float, out: str):
        self.nodes, self.pick, self.phase, self.delay, self.out = list(nodes), int(pick), phase, float(delay), out
        self.statuses, self.kill = [], None
        self._last = None
        self._armed_at = None

    def due(self, m) -> bool:
        if m.pick > self.pick:
            return True
        return m.pick == self.pick and m.phase in ORDER and ORDER[m.phase] >= ORDER[self.phase] \
            and (m.phase != "waiting")

    def on_status(self, m):
        key = (m.phase, tuple(m.unavailable))
        now_w, now_r = time.time(), rospy.get_time()
        if key != self._last:
            self._last = key
            self.statuses.append({"wall": now_w, "ros": now_r, "phase": m.phase, "pick": m.pick,
                                  "unavailable": list(m.unavailable), "message": m.message[:400]})
            self.save()
        if self.kill is None and self._armed_at is None and self.due(m):
            self._armed_at = (now_w, m.phase, m.pick)

    def step(self):
        if self.kill is None and self._armed_at is not None and time.time() - self._armed_at[0] >= self.delay:
            pids = {}
            for n in self.nodes:
                try:
                    pids[n] = node_pid("/" + n)
                except Exception as e:  # noqa: BLE001 - record, go on
                    pids[n] = f"no pid: {e}"
            for n, pid in pids.items():
                if isinstance(pid, int):
                    os.kill(pid, signal.SIGKILL)
            self.kill = {"wall": time.time(), "ros": rospy.get_time(), "nodes": self.nodes, "pids": pids,
                         "phase": self.statuses[-1]["phase"] if self.statuses else "",
                         "armed_phase": self._armed_at[1], "pick": self._armed_at[2], "delay": self.delay}
            rospy.logwarn("fault_injector: killed %s in %s of pick %d", pids, self.kill["phase"], self._armed_at[2])
            self.save()

    def save(self):
        if self.out:
            tmp = self.out + ".tmp"
            with open(tmp, "w") as f:
                json.dump({"kill": self.kill, "statuses": self.statuses, "target": {
                    "nodes": self.nodes, "pick": self.pick, "phase": self.phase, "delay": self.delay}}, f)
            os.replace(tmp, self.out)


def main():
    rospy.init_node("fault_injector")
    nodes = rospy.get_param("~nodes", [])
    if isinstance(nodes, str):
        nodes = [n for n in nodes.replace(",", " ").split() if n]
    inj = Injector(nodes, rospy.get_param("~pick", 0), rospy.get_param("~phase", "executing"),
                   rospy.get_param("~delay", 0.0), rospy.get_param("~out", ""))
    rospy.Subscriber("/traded_control/status", TradedControlStatus, inj.on_status, queue_size=50)
    while not rospy.is_shutdown():
        inj.step()
        time.sleep(0.02)
