<?xml version="1.0"?>
<package format="2">
  <name>tradedctl</name>
  <version>0.1.0</version>
  <description>Traded-control teleoperation from hand gestures (Oh et al.): a headless pybullet
    Baxter world, Mask R-CNN + CPD tracker initialisation, DBOT-style particle and Gaussian
    trackers, an MLP grasp-intent predictor and an OSQP/fcl/toppra grasp planner.</description>
  <maintainer email="tradedctl-dev@users.noreply.github.com">tradedctl developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>trajectory_msgs</depend>
  <depend>std_srvs</depend>
  <depend>actionlib_msgs</depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <exec_depend>rospy</exec_depend>
  <exec_depend>actionlib</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>rosservice</test_depend>
  <test_depend>rostopic</test_depend>
</package>
