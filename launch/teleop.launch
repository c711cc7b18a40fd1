<launch>
  <!-- The whole traded-control system, headless, on simulated time:
       sim -> object_initializer -> tracker -> intent -> traded_control -> planner -> sim,
       with a hand source (a simulated user through hand_replay, or a recorded hand bag).
         mode:=early|late            when the robot plans (goal identified / demonstration ended)
         user:=normal|noisy|biased   the simulated user (ignored when bag:= is given)
         bag:=/path/hand.bag         replay a recorded /hand or /leap_motion/leap_device bag instead
         bag_topic:=/hand            the hand topic in that bag
         tracker:=particle|gaussian  which tracker perceives the objects
         seed:=0                     scene (sim) and user (hand_replay) seed
         objects:="[cup, cube, bowl]"
         model:=mlp|gru|set          intent model
         model_dir:=                 its weights directory ('' = the package's models/)
         family:=a|b                 the simulated user's family (tradedctl.intent.families)
         goal_rule:=calibrated|paper the intent node's goal rule (default: config/intent.yaml's);
                                     traded_control acts on its goal_identified
         result_file:=               write the episode's Table III row there (JSON)
         exit_when_done:=true        end the launch when the episode is over -->
  <arg name="mode" default="early"/>
  <arg name="user" default="normal"/>
  <arg name="bag" default=""/>
  <arg name="bag_topic" default="/hand"/>
  <arg name="tracker" default="particle"/>
  <arg name="seed" default="0"/>
  <arg name="objects" default="[cup, cube, bowl]"/>
  <arg name="model" default="gru"/>
  <arg name="goal_rule" default=""/>
  <arg name="model_dir" default=""/>
  <arg name="family" default="a"/>
  <arg name="n_picks" default="3"/>
  <arg name="result_file" default=""/>
  <arg name="exit_when_done" default="true"/>
  <arg name="camera_rate" default="5.0"/>

  <include file="$(find tradedctl)/launch/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="objects" value="$(arg objects)"/>
    <arg name="noise" value="true"/>
    <arg name="camera_rate" value="$(arg camera_rate)"/>
  </include>

  <include file="$(find tradedctl)/launch/tracking.launch">
    <arg name="tracker" value="$(arg tracker)"/>
    <arg name="names" value="$(arg objects)"/>
  </include>

  <node pkg="tradedctl" type="intent" name="intent" output="screen">
    <rosparam command="load" file="$(find tradedctl)/config/intent.yaml"/>
    <param name="model" value="$(arg model)"/>
    <param name="goal_rule" value="$(arg goal_rule)" if="$(eval arg('goal_rule') != '')"/>
    <param name="model_dir" value="$(arg model_dir)" if="$(eval arg('model_dir') != '')"/>
    <param name="objects_topic" value="/$(arg tracker)_tracker/objects_state"/>
  </node>

  <node pkg="tradedctl" type="planner" name="planner" output="screen">
    <rosparam command="load" file="$(find tradedctl)/config/planner.yaml"/>
    <param name="objects_topic" value="/$(arg tracker)_tracker/objects_state"/>
    <!-- hand the retrieved object over off the table, to the robot's right (it drops to the floor) -->
    <rosparam param="planner/dropoff_position">[0.45, -0.95, 0.0]</rosparam>
  </node>

  <node pkg="tradedctl" type="traded_control" name="traded_control" output="screen"
        required="$(arg exit_when_done)">
    <rosparam command="load" file="$(find tradedctl)/config/traded_control.yaml"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="n_picks" value="$(arg n_picks)"/>
    <param name="tracker_ns" value="/$(arg tracker)_tracker"/>
    <param name="result_file" value="$(arg result_file)"/>
    <param name="exit_when_done" value="$(arg exit_when_done)"/>
    <param name="user" value="$(arg user)"/>
    <param name="seed" value="$(arg seed)"/>
  </node>

  <node pkg="tradedctl" type="hand_replay" name="hand_replay" output="screen">
    <param name="user" value="$(arg user)"/>
    <param name="family" value="$(arg family)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="bag" value="$(arg bag)"/>
    <param name="bag_topic" value="$(arg bag_topic)"/>
    <!-- teleop: the user sees the real scene, reaches for an object still on the
         table, and starts each demonstration when the robot is waiting for one -->
    <param name="teleop" value="true"/>
    <param name="episodes" value="$(arg n_picks)"/>
    <param name="scene_topic" value="/sim/objects_state"/>
    <param name="status_topic" value="/traded_control/status"/>
  </node>
</launch>
