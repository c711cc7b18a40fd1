<launch>
  <!-- The system without a user, for the bad-call probe (python -m tradedctl.experiments.probe):
       sim, object_initializer, both trackers, intent, planner and traded_control as in
       teleop.launch (respawning as there), no hand_replay. -->
  <arg name="seed" default="0"/>
  <arg name="objects" default="[cup, cube, bowl]"/>
  <include file="$(find tradedctl)/launch/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="objects" value="$(arg objects)"/>
    <arg name="noise" value="true"/>
  </include>
  <include file="$(find tradedctl)/launch/tracking.launch">
    <arg name="tracker" value="both"/>
    <arg name="names" value="$(arg objects)"/>
  </include>
  <node pkg="tradedctl" type="intent" name="intent" output="log" respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(find tradedctl)/config/intent.yaml"/>
  </node>
  <node pkg="tradedctl" type="planner" name="planner" output="log" respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(find tradedctl)/config/planner.yaml"/>
    <param name="objects_topic" value="/particle_tracker/objects_state"/>
  </node>
  <node pkg="tradedctl" type="traded_control" name="traded_control" output="log" required="true">
    <rosparam command="load" file="$(find tradedctl)/config/traded_control.yaml"/>
    <param name="exit_when_done" value="false"/>
  </node>
</launch>
