# Parameters of the planner node (scripts/planner); the planner's own under planner/.
objects_topic: /sim/objects_state        # or /particle_tracker/objects_state, /gaussian_tracker/objects_state
joint_states_topic: /joint_states
gripper_state_topic: /robot/end_effector/right_gripper/state   # EndEffectorState: a retrieve needs 'gripping' (none published: finger joints)
execute_action: /robot/limb/right/follow_joint_trajectory   # FollowJointTrajectory (sim or real Baxter); '' = execute_service
goal_time_tolerance: 0.2                 # s, sent with each goal: the arm holds the end that long (the in-process robot settles 0.2 s too)
execute_service: /sim/execute_trajectory
gripper_service: /sim/set_gripper
service_timeout: 30.0                    # s per service call (a trajectory: its duration + this)
max_pose_age: 2.0                        # s (ROS time): poses stamped longer ago are refused; 0 = any age (README: chosen on the tracker's latency under load)
max_pose_wait: 2.0                       # s a request with stale poses waits for fresher ones first
max_joint_age: 0.0
planner:
  arm: right
  steps: 24                              # waypoints of the path (KOMO-like slices)
  approach_steps: 5                      # the last ones on the straight approach line
  lift_steps: 6                          # retrieve: the first ones on the straight lift
  lift_height: 0.12                      # m
  margin: 0.02                           # m, arm vs table / objects
  finger_table_margin: 0.013             # m, fingers vs table (low grasps)
  body_margin: 0.01                      # m, arm vs Baxter's torso / pedestal
  dropoff_position: [0.45, -0.55, 0.12]  # base frame, TCP at the end of retrieve
  dropoff_min_height: 0.10               # m, held object's lowest point above the table top there (TCP raised)
  upright_tolerance: 90.0                # deg, perceived poses tilted less are stood upright on the table
  max_candidates: 4                      # grasp candidates optimised before giving up
  velocity_scale: 1.0                    # of the URDF velocity limits
  acceleration_scale: 1.0                # of 1.0 rad/s^2
  time_limit: 5.0                        # s per SQP solve
  max_iters: 25
