#!/usr/bin/env python3
"""rostest (sim_control.test): trajectories, the grasp and bad input on the sim node.

* a short right-arm trajectory is executed and /joint_states follows it;
* bad trajectories (unknown joint, NaN, limits, mismatched points) and a bad
  /sim/reset answer success false, change nothing, and the node keeps serving;
* a trajectory over ~max_trajectory_duration and one moving the head are refused
  at once; with ~allow_head the head turns, and /sim/reset turns it back;
* the gripper closes on the cube, the hand lifts 10 cm and the cube's
  ground-truth pose rises with the hand.
The IK for the grasp comes from an in-process World (pybullet's IK), synced to
the node's /joint_states.
"""
import threading
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tradedctl.geometry import make_pose, rot_z
from tradedctl.msg import ObjectsState
from tradedctl.ros.convert import msg_to_pose
from tradedctl.scene import baxter
from tradedctl.srv import ExecuteTrajectory

ARM = baxter.arm_joint_names("right")


def trajectory(names, q0, q1, duration, n=20):
    m = JointTrajectory(joint_names=list(names))
    for t in np.linspace(duration / n, duration, n):
        m.points.append(JointTrajectoryPoint(positions=list(q0 + (q1 - q0) * t / duration),
                                             time_from_start=rospy.Duration.from_sec(t)))
    return m


class SimControlTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.lock = threading.Lock()
        cls.states = []
        rospy.Subscriber("/joint_states", JointState, cls._js)
        rospy.wait_for_service("/sim/execute_trajectory", 90)
        cls.execute = rospy.ServiceProxy("/sim/execute_trajectory", ExecuteTrajectory)
        cls.gripper = rospy.ServiceProxy("/sim/set_gripper", SetBool)
        cls.reset = rospy.ServiceProxy("/sim/reset", Trigger)
        cls.tf = tf2_ros.Buffer()
        tf2_ros.TransformListener(cls.tf)
        rospy.wait_for_message("/joint_states", JointState, 60)

    @classmethod
    def _js(cls, m):
        with cls.lock:
            cls.states.append(dict(zip(m.name, m.position)))

    def q(self, names=ARM):
        with self.lock:
            s = self.states[-1]
        return np.array([s[n] for n in names])

    def test_a_trajectory_is_followed(self):
        q0 = self.q()
        q1 = q0 + np.array([0.3, 0.2, 0.0, -0.2, 0.0, 0.2, 0.4])
        with self.lock:
            start = len(self.states)
        r = self.execute(trajectory(ARM, q0, q1, 1.5))
        self.assertTrue(r.success, r.message)
        with self.lock:
            seen = [np.array([s[n] for n in ARM]) for s in self.states[start:]]
        frac = [(s - q0)[0] / (q1 - q0)[0] for s in seen]
        self.assertGreater(sum(0.1 < f < 0.9 for f in frac), 10, "joint_states did not show the motion")
        self.assertLess(max(frac), 1.02)
        self.assertLess(np.max(np.abs(self.q() - q1)), 0.01)

    def test_b_bad_input_changes_nothing(self):
        q0 = self.q()
        bad = [trajectory(["right_s0", "nope"], np.zeros(2), np.ones(2), 1.0),
               trajectory(ARM, q0, q0 + np.nan, 1.0),
               trajectory(ARM, q0, q0 + 5.0, 10.0),       # beyond the joint limits
               trajectory(ARM, q0, q0 + 1.0, 0.05),       # far beyond the velocity limits
               JointTrajectory(joint_names=ARM)]           # no points
        mismatched = trajectory(ARM, q0, q0, 1.0)
        mismatched.points[3].positions = [0.0]
        bad.append(mismatched)
        for b in bad:
            r = self.execute(b)
            self.assertFalse(r.success)
            self.assertTrue(r.message)
        rospy.set_param("/sim/objects", ["cube", "banana"])
        r = self.reset()
        self.assertFalse(r.success)
        self.assertIn("banana", r.message)
        rospy.set_param("/sim/objects", ["cube", "cup", "bowl", "jug", "teapot"])
        rospy.set_param("/sim/placement_x", [0.6, 0.62])   # far too small for five objects
        rospy.set_param("/sim/placement_y", [-0.3, -0.28])
        r = self.reset()
        self.assertFalse(r.success)
        self.assertIn("cannot place", r.message)
        rospy.delete_param("/sim/placement_x")
        rospy.delete_param("/sim/placement_y")
        rospy.set_param("/sim/objects", ["cube", "cup", "bowl"])
        rospy.sleep(0.5)
        self.assertLess(np.max(np.abs(self.q() - q0)), 1e-3)
        objs = rospy.wait_for_message("/sim/objects_state_base", ObjectsState, 30)
        self.assertEqual(sorted(o.name for o in objs.objects_state), ["bowl", "cube", "cup"])

    def test_c_grasp_lifts_the_cube(self):
        from tradedctl.sim.world import World
        w = World()
        objs = rospy.wait_for_message("/sim/objects_state_base", ObjectsState, 30)
        T = {o.name: msg_to_pose(o.pose.pose) for o in objs.objects_state}["cube"]
        yaw = np.arctan2(T[1, 0], T[0, 0])

        def goal(h):
            return make_pose(rot_z(yaw) @ np.diag([1.0, -1.0, -1.0]), T[:3, 3] + [0, 0, h])

        def move(h, duration):
            with self.lock:
                s = dict(self.states[-1])
            w.set_joint_positions({n: s[n] for n in w.movable if n in s})
            q1 = w.inverse_kinematics("right", goal(h))
            r = self.execute(trajectory(ARM, self.q(), np.array([q1[n] for n in ARM]), duration))
            self.assertTrue(r.success, r.message)

        self.assertTrue(self.gripper(False).success)
        move(0.15, 3.0)
        move(0.02, 1.5)
        r = self.gripper(True)
        self.assertTrue(r.success and "holding cube" in r.message, r.message)

        def z_cube():
            m = rospy.wait_for_message("/sim/objects_state_base", ObjectsState, 10)
            return {o.name: o.pose.pose.position.z for o in m.objects_state}["cube"]

        def z_hand():
            return self.tf.lookup_transform("base", "right_gripper", rospy.Time(0), rospy.Duration(5)) \
                .transform.translation.z

        z0, h0 = z_cube(), z_hand()
        move(0.12, 1.5)
        rospy.sleep(0.5)
        rise, hand = z_cube() - z0, z_hand() - h0
        self.assertGreater(rise, 0.08)
        self.assertLess(abs(rise - hand), 0.01, (rise, hand))
        w.close()

    def test_d_busy_and_reset(self):
        q0 = self.q()
        first = {}
        th = threading.Thread(target=lambda: first.update(r=self.execute(
            trajectory(ARM, q0, q0 + np.array([0.3, 0, 0, 0, 0, 0, 0]), 4.0))))
        th.start()
        rospy.sleep(0.5)
        r = self.execute(trajectory(ARM, q0, q0, 1.0))
        self.assertFalse(r.success)
        self.assertIn("busy", r.message)
        rospy.set_param("/sim/seed", 5)
        rospy.set_param("/sim/objects", ["sphere", "jug"])
        r = self.reset()
        self.assertTrue(r.success, r.message)
        th.join(30)
        self.assertFalse(first["r"].success)
        self.assertIn("cancelled", first["r"].message)
        objs = rospy.wait_for_message("/sim/objects_state_base", ObjectsState, 30)
        self.assertEqual(sorted(o.name for o in objs.objects_state), ["jug", "sphere"])
        rospy.sleep(0.5)
        self.assertLess(np.max(np.abs(self.q() - baxter.named_pose("ready"))), 0.01)

    def test_e_refusals_and_reset_restores_the_head(self):
        q0 = self.q()
        long = JointTrajectory(joint_names=ARM)
        long.points.append(JointTrajectoryPoint(positions=list(q0), time_from_start=rospy.Duration.from_sec(1e5)))
        t0 = rospy.get_time()
        r = self.execute(long)                      # answered at once, not after 1e5 s
        self.assertFalse(r.success)
        self.assertIn("max_trajectory_duration", r.message)
        self.assertLess(rospy.get_time() - t0, 5.0)
        head = trajectory(["head_pan"], self.q(["head_pan"]), np.array([0.8]), 1.0)
        r = self.execute(head)
        self.assertFalse(r.success)
        self.assertIn("allow_head", r.message)
        self.assertLess(abs(self.q(["head_pan"])[0]), 1e-3)
        rospy.set_param("/sim/allow_head", True)
        try:
            r = self.execute(head)
            self.assertTrue(r.success, r.message)
            self.assertGreater(self.q(["head_pan"])[0], 0.7)
        finally:
            rospy.set_param("/sim/allow_head", False)
        r = self.reset()
        self.assertTrue(r.success, r.message)
        rospy.sleep(0.5)
        self.assertLess(abs(self.q(["head_pan"])[0]), 1e-3)
        self.assertLess(np.max(np.abs(self.q() - baxter.named_pose("ready"))), 0.01)


if __name__ == "__main__":
    rospy.init_node("rt_sim_control")
    rostest.rosrun("tradedctl", "sim_control", SimControlTest)
