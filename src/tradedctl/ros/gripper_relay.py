"""A real Baxter's gripper behind the planner's gripper port (std_srvs/SetBool, true = close).

Baxter's electric gripper takes ``baxter_core_msgs/EndEffectorCommand`` on
``/robot/end_effector/<side>_gripper/command`` and reports
``baxter_core_msgs/EndEffectorState`` on ``.../state``; Debian has no
baxter_core_msgs, so the package carries both definitions (``msg/``, same fields,
same md5 sums). ``GripperRelayCore`` (no rospy) turns a close / open request into
the command baxter_interface sends for it (``go`` with ``{"position": 0.0}`` or
``100.0``, to the id the state reports, with a sequence number) and judges the
states that follow: the request is done once the gripper echoes that sequence and
has stopped moving (ok: gripping / closed on nothing / open), failed on an error
flag, an uncalibrated or disabled gripper, or no state at all. ``scripts/gripper_relay``
is the node.
"""
from __future__ import annotations

import json

TRUE = 1


class GripperRelayCore:
    def __init__(self, sender: str = "tradedctl"):
        self.sender = sender
        self.state = None
        self.sequence = 0

    def on_state(self, msg) -> None:
        self.state = msg

    def command(self, closed: bool, make):
        """(command message or None, error). ``make()`` builds an empty EndEffectorCommand."""
        s = self.state
        if s is None:
            return None, "no gripper state received yet (is the robot enabled?)"
        if s.enabled != TRUE:
            return None, "gripper not enabled"
        if s.calibrated != TRUE:
            return None, "gripper not calibrated"
        if s.error == TRUE:
            return None, "gripper in an error state"
        self.sequence += 1
        m = make()
        m.id = s.id
        m.command = m.CMD_GO
        m.args = json.dumps({"position": 0.0 if closed else 100.0})
        m.sender = self.sender
        m.sequence = self.sequence
        return m, None

    def result(self, closed: bool):
        """None while the last command is not done, else (ok, message)."""
        s = self.state
        if s is None or s.command_sequence != self.sequence or s.command_sender != self.sender:
            return None
        if s.error == TRUE:
            return False, "gripper error"
        if s.moving == TRUE:
            return None
        if closed:
            if s.gripping == TRUE:
                return True, f"gripper closed, gripping (position {s.position:.0f} %)"
            return True, f"gripper closed on nothing (position {s.position:.0f} %)"
        return True, f"gripper open (position {s.position:.0f} %)"
