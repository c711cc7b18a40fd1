<launch>
  <!-- object_initializer plus the DBOT-style trackers.
       tracker:=particle|gaussian|both   which trackers run and get initialised
       with_trackers:=false              run the initialiser alone (it then only serves find_objects)
       auto_start:=true                  find the objects once and call <tracker>/track_objects
       reinit_lost:=true                 find lost objects again (track_status) -->
  <arg name="tracker" default="both"/>
  <arg name="with_trackers" default="true"/>
  <arg name="auto_start" default="true"/>
  <arg name="names" default="[]"/>
  <!-- re-find objects a tracker flags lost (track_status) and replace them through run_object_tracker -->
  <arg name="reinit_lost" default="true"/>

  <node pkg="tradedctl" type="object_initializer" name="object_initializer" output="screen"
        respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(find tradedctl)/config/object_initializer.yaml"/>
    <param name="auto_start" value="$(arg auto_start)"/>
    <param name="reinit_lost" value="$(arg reinit_lost)"/>
    <rosparam param="names" subst_value="true">$(arg names)</rosparam>
    <rosparam if="$(eval tracker == 'particle')" param="trackers">[particle_tracker]</rosparam>
    <rosparam if="$(eval tracker == 'gaussian')" param="trackers">[gaussian_tracker]</rosparam>
    <rosparam if="$(eval tracker == 'both')" param="trackers">[particle_tracker, gaussian_tracker]</rosparam>
  </node>

  <group if="$(arg with_trackers)">
    <include if="$(eval tracker in ('particle', 'both'))" file="$(find tradedctl)/launch/particle_tracker.launch"/>
    <include if="$(eval tracker in ('gaussian', 'both'))" file="$(find tradedctl)/launch/gaussian_tracker.launch"/>
  </group>
</launch>
