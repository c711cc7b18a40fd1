<launch>
  <!-- The headless pybullet Baxter world and its head RGB-D camera (no display).
       Runs on simulated time: the sim node publishes /clock. -->
  <arg name="seed" default="0"/>
  <arg name="objects" default="[cup, cube, bowl]"/>
  <arg name="noise" default="false"/>
  <arg name="camera_rate" default="5.0"/>
  <arg name="camera_sync" default="false"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="depth_source" default="raycast"/>
  <arg name="depth_rate" default="30.0"/>
  <arg name="rgb_rate" default="2.0"/>
  <param name="/use_sim_time" value="true"/>
  <node pkg="tradedctl" type="sim" name="sim" output="screen" required="true">
    <rosparam command="load" file="$(find tradedctl)/config/sim.yaml"/>
    <param name="seed" value="$(arg seed)"/>
    <rosparam param="objects" subst_value="true">$(arg objects)</rosparam>
    <param name="noise" value="$(arg noise)"/>
    <param name="camera_rate" value="$(arg camera_rate)"/>
    <param name="camera_sync" value="$(arg camera_sync)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="depth_source" value="$(arg depth_source)"/>
    <param name="depth_rate" value="$(arg depth_rate)"/>
    <param name="rgb_rate" value="$(arg rgb_rate)"/>
  </node>
</launch>
