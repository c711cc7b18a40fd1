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
         model:=set|mlp|gru          intent model (set, the default: any number of objects, calibrated
                                     temperatures for the calibrated goal rule; mlp / gru: 3 objects)
         model_dir:=                 its weights directory ('' = the package's models/)
         family:=a|b|c               the simulated user's family (tradedctl.intent.families; c: held out)
         goal_rule:=calibrated|paper the intent node's goal rule (default: config/intent.yaml's);
                                     traded_control acts on its goal_identified
         result_file:=               write the episode's Table III row there (JSON)
         exit_when_done:=true        end the launch when the episode is over
         execute_action:=/robot/limb/right/follow_joint_trajectory   the arm's FollowJointTrajectory action
         gripper_service:=/sim/set_gripper   the gripper port (std_srvs/SetBool, true = close); a real
                                     Baxter: /robot/end_effector/right_gripper/set_closed with
                                     the gripper_relay node running (baxter_gripper.launch)
         hosts:=one|split            split: perception (initializer, tracker), intent, and
                                     planning + supervision (planner, traded_control) each as
                                     its own host: ROS_IP / ROS_HOSTNAME 127.0.0.2 / .3 / .4,
                                     and its own HOME, ROS_HOME, TRADEDCTL_CACHE and TMPDIR
                                     under hosts_dir/<group>, so that nothing but the master
                                     and TCPROS is shared (sim and hand_replay stay as launched)
         hosts_dir:=...              the groups' folders (default $ROS_HOME/hosts)
         perception_pc:=ADDRESS      run perception (initializer, tracker) on that PC through
                                     roslaunch's <machine> (ssh), the rest here; with
                                     perception_user and perception_env_loader (the remote
                                     tradedctl checkout's env_loader.sh). teleop_two_pcs.launch
                                     is the example; README "Nodes on several hosts". -->
  <arg name="mode" default="early"/>
  <arg name="user" default="normal"/>
  <arg name="bag" default=""/>
  <arg name="bag_topic" default="/hand"/>
  <arg name="tracker" default="particle"/>
  <arg name="seed" default="0"/>
  <arg name="objects" default="[cup, cube, bowl]"/>
  <arg name="model" default="set"/>
  <arg name="goal_rule" default=""/>
  <arg name="model_dir" default=""/>
  <arg name="family" default="a"/>
  <arg name="n_picks" default="3"/>
  <arg name="result_file" default=""/>
  <arg name="exit_when_done" default="true"/>
  <arg name="camera_rate" default="5.0"/>
  <!-- ray-cast depth rate, and periodic RGB (0: only on /camera/rgb/request, which the
       object initializer calls before each detection) -->
  <arg name="depth_rate" default="30.0"/>
  <arg name="rgb_rate" default="2.0"/>
  <arg name="execute_action" default="/robot/limb/right/follow_joint_trajectory"/>
  <arg name="gripper_service" default="/sim/set_gripper"/>
  <arg name="hosts" default="one"/>
  <arg name="hosts_dir" default="$(optenv ROS_HOME /tmp/tradedctl_ros)/hosts"/>
  <arg name="split" value="$(eval hosts == 'split')"/>
  <arg name="perception_pc" default=""/>
  <arg name="perception_user" default="$(optenv USER)"/>
  <arg name="perception_env_loader" default=""/>
  <!-- each split group's folders, made when the launch is read (the group's own "disk") -->
  <param if="$(arg split)" name="/hosts_split/dirs" type="str"
         command="mkdir -pv $(arg hosts_dir)/perception/ros/log $(arg hosts_dir)/perception/cache $(arg hosts_dir)/perception/tmp $(arg hosts_dir)/intent/ros/log $(arg hosts_dir)/intent/cache $(arg hosts_dir)/intent/tmp $(arg hosts_dir)/planning/ros/log $(arg hosts_dir)/planning/cache $(arg hosts_dir)/planning/tmp"/>

  <include file="$(find tradedctl)/launch/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="objects" value="$(arg objects)"/>
    <arg name="noise" value="true"/>
    <arg name="camera_rate" value="$(arg camera_rate)"/>
    <arg name="depth_rate" value="$(arg depth_rate)"/>
    <arg name="rgb_rate" value="$(arg rgb_rate)"/>
  </include>

  <!-- perception host (hosts:=split: 127.0.0.2; perception_pc:=ADDRESS: that machine) -->
  <group>
    <machine if="$(eval perception_pc != '')" name="perception_pc" address="$(arg perception_pc)"
             user="$(arg perception_user)" env-loader="$(arg perception_env_loader)" default="true"/>
    <env if="$(arg split)" name="ROS_IP" value="127.0.0.2"/>
    <env if="$(arg split)" name="ROS_HOSTNAME" value="127.0.0.2"/>
    <env if="$(arg split)" name="HOME" value="$(arg hosts_dir)/perception"/>
    <env if="$(arg split)" name="ROS_HOME" value="$(arg hosts_dir)/perception/ros"/>
    <env if="$(arg split)" name="ROS_LOG_DIR" value="$(arg hosts_dir)/perception/ros/log"/>
    <env if="$(arg split)" name="TRADEDCTL_CACHE" value="$(arg hosts_dir)/perception/cache"/>
    <env if="$(arg split)" name="TMPDIR" value="$(arg hosts_dir)/perception/tmp"/>
  <include file="$(find tradedctl)/launch/tracking.launch">
    <arg name="tracker" value="$(arg tracker)"/>
    <arg name="names" value="$(arg objects)"/>
  </include>
  </group>

  <!-- the nodes below run on the PC this is launched on (the robot PC) -->
  <machine if="$(eval perception_pc != '')" name="robot_pc" address="localhost" default="true"/>

  <!-- intent host (hosts:=split: 127.0.0.3) -->
  <group>
    <env if="$(arg split)" name="ROS_IP" value="127.0.0.3"/>
    <env if="$(arg split)" name="ROS_HOSTNAME" value="127.0.0.3"/>
    <env if="$(arg split)" name="HOME" value="$(arg hosts_dir)/intent"/>
    <env if="$(arg split)" name="ROS_HOME" value="$(arg hosts_dir)/intent/ros"/>
    <env if="$(arg split)" name="ROS_LOG_DIR" value="$(arg hosts_dir)/intent/ros/log"/>
    <env if="$(arg split)" name="TRADEDCTL_CACHE" value="$(arg hosts_dir)/intent/cache"/>
    <env if="$(arg split)" name="TMPDIR" value="$(arg hosts_dir)/intent/tmp"/>
  <node pkg="tradedctl" type="intent" name="intent" output="screen" respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(find tradedctl)/config/intent.yaml"/>
    <param name="model" value="$(arg model)"/>
    <param name="goal_rule" value="$(arg goal_rule)" if="$(eval arg('goal_rule') != '')"/>
    <param name="model_dir" value="$(arg model_dir)" if="$(eval arg('model_dir') != '')"/>
    <param name="objects_topic" value="/$(arg tracker)_tracker/objects_state"/>
  </node>
  </group>

  <!-- planning + supervision host (hosts:=split: 127.0.0.4) -->
  <group>
    <env if="$(arg split)" name="ROS_IP" value="127.0.0.4"/>
    <env if="$(arg split)" name="ROS_HOSTNAME" value="127.0.0.4"/>
    <env if="$(arg split)" name="HOME" value="$(arg hosts_dir)/planning"/>
    <env if="$(arg split)" name="ROS_HOME" value="$(arg hosts_dir)/planning/ros"/>
    <env if="$(arg split)" name="ROS_LOG_DIR" value="$(arg hosts_dir)/planning/ros/log"/>
    <env if="$(arg split)" name="TRADEDCTL_CACHE" value="$(arg hosts_dir)/planning/cache"/>
    <env if="$(arg split)" name="TMPDIR" value="$(arg hosts_dir)/planning/tmp"/>
  <node pkg="tradedctl" type="planner" name="planner" output="screen" respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(find tradedctl)/config/planner.yaml"/>
    <param name="execute_action" value="$(arg execute_action)"/>
    <param name="gripper_service" value="$(arg gripper_service)"/>
    <param name="objects_topic" value="/$(arg tracker)_tracker/objects_state"/>
    <!-- hand the retrieved object over off the table, to the robot's right (it drops to the floor) -->
    <rosparam param="planner/dropoff_position">[0.45, -0.95, 0.0]</rosparam>
  </node>

  <node pkg="tradedctl" type="traded_control" name="traded_control" output="screen"
        required="$(arg exit_when_done)">
    <rosparam command="load" file="$(find tradedctl)/config/traded_control.yaml"/>
    <param name="execute_action" value="$(arg execute_action)"/>
    <param name="gripper_service" value="$(arg gripper_service)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="n_picks" value="$(arg n_picks)"/>
    <param name="tracker_ns" value="/$(arg tracker)_tracker"/>
    <param name="result_file" value="$(arg result_file)"/>
    <param name="exit_when_done" value="$(arg exit_when_done)"/>
    <param name="user" value="$(arg user)"/>
    <param name="seed" value="$(arg seed)"/>
  </node>
  </group>

  <node pkg="tradedctl" type="hand_replay" name="hand_replay" output="screen" respawn="true" respawn_delay="1">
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
