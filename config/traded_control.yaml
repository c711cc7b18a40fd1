# traded_control node (scripts/traded_control)
mode: early                       # early | late
n_picks: 3                        # demonstrations (pick attempts) per episode
# the goal rule is the intent node's (config/intent.yaml); this node acts on Intent.goal_identified
hand_timeout: 1.0                 # s without intent during a demonstration = hand lost
key_topic: /hand_replay/key       # "start <object> <direction>" / "end"
planner_service: /planner/plan
gripper_service: /sim/set_gripper
find_objects_service: /object_initializer/find_objects
execute_action: /robot/limb/right/follow_joint_trajectory   # arm motions (sim or real Baxter); '' = execute_service
execute_service: /sim/execute_trajectory
service_timeout: 30.0             # s, every service call (a trajectory: its duration + execute_margin)
execute_margin: 30.0
# who is alive (issue 15): pinged nodes (and tracker_ns), topic freshness, resuming
watch_nodes: [/intent, /planner, /object_initializer]
joint_states_topic: /joint_states
ping_period: 0.3                  # s (wall) between pings of every watched node
ping_timeout: 2.0                 # s; three unanswered pings in a row = not answering (a refused connection: at once)
objects_max_age: 3.0              # s (ROS time): tracker objects_state / track_status silent longer = tracker down
intent_max_age: 1.5               # s: no /intent while hand frames with a hand arrive = intent node down
joint_states_max_age: 3.0
resume_timeout: 120.0             # s an interrupted pick step waits for its dependency to come back
fault_grace: 2.0                  # s after a failed step to see whether a dependency went down
