#!/usr/bin/env python3
"""rostest: gripper_relay drives a Baxter gripper through EndEffectorCommand / State.
The test node plays the gripper's firmware: it publishes its state at 20 Hz and, on a
``go`` command, moves to the commanded position over a few states, gripping when closing
(an object between the fingers), echoing the command's sender and sequence."""
import json
import threading
import unittest

import rospy
import rostest
from std_srvs.srv import SetBool

from tradedctl.msg import EndEffectorCommand, EndEffectorState

BASE = "/robot/end_effector/right_gripper"


class FakeFirmware:
    def __init__(self):
        self.lock = threading.Lock()
        self.s = EndEffectorState(id=131073, enabled=1, calibrated=1, ready=1, position=100.0)
        self.target, self.answer = None, True
        self.commands = []
        self.pub = rospy.Publisher(BASE + "/state", EndEffectorState, queue_size=5)
        rospy.Subscriber(BASE + "/command", EndEffectorCommand, self.on_command)
        rospy.Timer(rospy.Duration(0.05), self.tick)

    def on_command(self, m):
        with self.lock:
            self.commands.append(m)
            if not self.answer or m.id != self.s.id or m.command != "go":
                return
            self.target = float(json.loads(m.args)["position"])
            self.s.command, self.s.command_sender, self.s.command_sequence = m.command, m.sender, m.sequence
            self.s.moving = 1

    def tick(self, _):
        with self.lock:
            if self.target is not None:
                step = max(-25.0, min(25.0, self.target - self.s.position))
                self.s.position += step
                if self.target < self.s.position and self.s.position <= 40.0:   # the object
                    self.s.position, self.target, self.s.gripping, self.s.moving = 40.0, None, 1, 0
                elif abs(self.target - self.s.position) < 1e-6:
                    self.s.gripping = 0 if self.target > 50 else self.s.gripping
                    self.target, self.s.moving = None, 0
            self.s.timestamp = rospy.Time.now()
            self.pub.publish(self.s)


class GripperRelayTest(unittest.TestCase):
    def test_close_open_and_timeout(self):
        fw = FakeFirmware()
        rospy.wait_for_service(BASE + "/set_closed", timeout=20)
        call = rospy.ServiceProxy(BASE + "/set_closed", SetBool)
        rospy.sleep(0.5)
        r = call(True)
        self.assertTrue(r.success, r.message)
        self.assertIn("gripping", r.message)
        self.assertEqual(fw.commands[-1].id, 131073)
        self.assertEqual(json.loads(fw.commands[-1].args), {"position": 0.0})
        r = call(False)
        self.assertTrue(r.success, r.message)
        self.assertIn("open", r.message)
        fw.answer = False                      # the gripper stops answering
        r = call(True)
        self.assertFalse(r.success)
        self.assertIn("did not finish", r.message)


if __name__ == "__main__":
    rospy.init_node("rt_gripper_relay")
    rostest.rosrun("tradedctl", "gripper_relay", GripperRelayTest)
