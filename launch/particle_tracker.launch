<launch>
  <!-- The particle tracker (DBOT-style, multi-object), headless. Includable:
       tracking.launch includes it for tracker:=particle|both.
       Start tracking with: rosservice call /particle_tracker/track_objects ... -->
  <arg name="depth_image_topic" default="/camera/depth/image"/>
  <arg name="camera_info_topic" default="/camera/depth/camera_info"/>
  <arg name="config" default="$(find tradedctl)/config/particle_tracker.yaml"/>
  <arg name="downsampling_factor" default="4"/>
  <arg name="output" default="log"/>
  <node pkg="tradedctl" type="particle_tracker" name="particle_tracker" output="$(arg output)" required="false"
        respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(arg config)"/>
    <param name="depth_image_topic" value="$(arg depth_image_topic)"/>
    <param name="camera_info_topic" value="$(arg camera_info_topic)"/>
    <param name="downsampling_factor" value="$(arg downsampling_factor)"/>
  </node>
</launch>
