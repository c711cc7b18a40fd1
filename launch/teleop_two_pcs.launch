<launch>
  <!-- Example: teleop.launch on two PCs, a perception PC beside the camera (object_initializer
       and the tracker: they take the 30 Hz depth stream) and the robot PC (this one: the
       master, the sim or the robot's drivers, intent, planner, traded_control, hand input).
       Run on the robot PC:
         roslaunch tradedctl teleop_two_pcs.launch perception_pc:=192.168.1.20 \
             perception_user:=me perception_env_loader:=/home/me/tradedctl/env_loader.sh
       roslaunch starts the perception nodes over ssh through the <machine> tag that
       teleop.launch declares for perception_pc (default="true" for the perception group,
       then robot_pc = localhost for the rest). Needs: passwordless ssh from the robot PC
       to the perception PC (its host key in ~/.ssh/known_hosts), the same tradedctl
       checkout built there (./setup.sh), and on each PC ROS_IP (or ROS_HOSTNAME) set to an
       address the other PC reaches: on the perception PC in env_loader.sh's environment
       (e.g. export ROS_IP in ~/.bashrc there, or TRADEDCTL_ROS_IP, see env_loader.sh).
       Only TCPROS / XML-RPC cross between the PCs: each keeps its own ROS_HOME, cache, /tmp. -->
  <arg name="perception_pc" default="perception-pc"/>
  <arg name="perception_user" default="$(optenv USER)"/>
  <arg name="perception_env_loader" default="$(find tradedctl)/env_loader.sh"/>
  <arg name="mode" default="early"/>
  <arg name="seed" default="0"/>
  <arg name="objects" default="[cup, cube, bowl]"/>
  <arg name="result_file" default=""/>
  <include file="$(find tradedctl)/launch/teleop.launch">
    <arg name="perception_pc" value="$(arg perception_pc)"/>
    <arg name="perception_user" value="$(arg perception_user)"/>
    <arg name="perception_env_loader" value="$(arg perception_env_loader)"/>
    <arg name="mode" value="$(arg mode)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="objects" value="$(arg objects)"/>
    <arg name="result_file" value="$(arg result_file)"/>
  </include>
</launch>
