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
