"""ROS side of ``experiments.system_load``: a listener on the running graph (the sim's
``/clock`` and every node's ``/diagnostics``) and the node-address dump of a
``hosts:=split`` launch. The experiment itself stays free of rospy."""
from __future__ import annotations

import subprocess
import threading
import time
from pathlib import Path

import rosgraph
import rospy
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock


def wait_for_master(timeout: float) -> bool:
    """Poll until the master of ROS_MASTER_URI answers (at most ``timeout`` s)."""
    end = time.monotonic() + timeout
    while not rosgraph.is_master_online():
        if time.monotonic() > end:
            return False
        time.sleep(0.5)
    return True


class GraphMonitor:
    """The latest sim time and each node's latest diagnostics key/values."""

    def __init__(self, name: str = "system_load"):
        rospy.init_node(name, anonymous=True, disable_signals=True)
        self._lock = threading.Lock()
        self._t = 0.0
        self._diag = {}
        rospy.Subscriber("/clock", Clock, self._on_clock, queue_size=1)
        rospy.Subscriber("/diagnostics", DiagnosticArray, self._on_diag, queue_size=20)

    def _on_clock(self, m):
        self._t = m.clock.to_sec()

    def _on_diag(self, m):
        with self._lock:
            for st in m.status:
                self._diag[st.name.split(":")[0]] = {kv.key: kv.value for kv in st.values}

    def sim_time(self) -> float:
        return self._t

    def diagnostics(self, node: str) -> dict:
        with self._lock:
            return dict(self._diag.get(node, {}))

    def close(self):
        rospy.signal_shutdown("done")


def save_addresses(path: Path, nodes) -> None:
    """rosnode info of ``nodes`` and every node's URI (the host it binds)."""
    import rosnode
    lines = []
    master = rosgraph.Master("/system_load")
    for n in sorted(rosnode.get_node_names()):
        try:
            lines.append(f"{n}: {master.lookupNode(n)}")
        except Exception as e:
            lines.append(f"{n}: ? ({e})")
    lines.append("")
    for n in nodes:
        try:
            r = subprocess.run(["rosnode", "info", n], capture_output=True, text=True, timeout=60)
            lines.append(r.stdout)
        except Exception as e:
            lines.append(f"rosnode info {n}: {e}")
    path.write_text("\n".join(lines))
