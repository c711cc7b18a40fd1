# Parameters of the sim node (scripts/sim); rates are in sim-time Hz.
seed: 0                          # scene seed (/sim/reset reads ~seed and ~objects again)
objects: [cup, cube, bowl]       # the paper's teleoperation task uses three; tracking all seven
noise: false                     # Kinect depth noise (CameraModel.add_noise)
physics_rate: 240.0              # physics steps per sim second
real_time_factor: 1.0            # pace sim time to this multiple of wall time; 0 = as fast as possible
max_lag: 0.2                     # wall s a sim that fell behind catches up; the rest is forgiven (no bursts)
clock_rate: 240.0                # /clock
joint_state_rate: 50.0           # /joint_states
tf_rate: 30.0                    # /tf (robot links)
objects_state_rate: 30.0         # /sim/objects_state, /sim/objects_state_base
gripper_state_rate: 10.0         # /robot/end_effector/<gripper_arm>_gripper/state (EndEffectorState, as a Baxter)
camera_rate: 5.0                 # depth_source render: depth + rgb + camera_info (a 640x480 frame costs ~0.3 s of CPU)
depth_source: raycast            # raycast: depth by ray casting (tradedctl.sim.raycast) at depth_rate; render: pybullet
depth_rate: 30.0                 # depth_source raycast: depth + camera_info + segmentation
rgb_rate: 2.0                    # depth_source raycast: rgb (pybullet render; at most camera_rate), and after each /camera/rgb/request
raycast_threads: 1               # Embree threads of the ray caster (0 = all cores)
raycast_processes: 0             # 0: depth cast in the loop (the default: measured best on these 2 shared cores); n: n processes, each every n-th image row, while physics goes on
camera_sync: false               # true: physics waits for every frame (exact camera_rate in sim time)
async_render: true               # render in a second process so physics keeps real time
max_trajectory_duration: 60.0    # /sim/execute_trajectory refuses longer trajectories (s)
allow_head: false                # true: trajectories may move head_pan (it can turn the camera off the table)
gripper_arm: right               # the arm /sim/set_gripper drives
publish_segmentation: true       # /sim/segmentation (ground truth for evaluation, never for trackers)
# placement_x: [0.50, 0.75]      # optional placement region (base frame), default scene/workspace.py
# placement_y: [-0.65, -0.05]
follow_joint_trajectory:         # Baxter's joint trajectory action (tradedctl.ros.joint_trajectory_action)
  arm: right                     # served at /robot/limb/<arm>/follow_joint_trajectory (or name: ...)
  path_tolerance: 0.2            # rad, per joint unless the goal says; Baxter's defaults
  goal_tolerance: -1.0           # rad; <= 0: no final position check (Baxter's default)
  goal_time: 0.0                 # s after the end the goal is judged (goal_time_tolerance overrides)
  stopped_velocity_tolerance: 0.25   # rad/s at the end
  feedback_rate: 50.0            # Hz sim time
