<launch>
  <!-- A real Baxter's electric gripper as the planner's gripper port: gripper_relay serves
       /robot/end_effector/<side>_gripper/set_closed (std_srvs/SetBool, true = close) and
       drives /robot/end_effector/<side>_gripper/command (baxter_core_msgs/EndEffectorCommand,
       same md5 as tradedctl/EndEffectorCommand). Then:
         roslaunch tradedctl teleop.launch gripper_service:=/robot/end_effector/right_gripper/set_closed ... -->
  <arg name="side" default="right"/>
  <arg name="timeout" default="5.0"/>
  <node pkg="tradedctl" type="gripper_relay" name="$(arg side)_gripper_relay" output="screen">
    <param name="side" value="$(arg side)"/>
    <param name="timeout" value="$(arg timeout)"/>
  </node>
</launch>
