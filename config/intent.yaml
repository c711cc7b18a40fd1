# intent node defaults (loaded into the node's private namespace)
model: gru                  # mlp (the paper's) | gru (the temporal model)
consecutive_frames: 80      # t: the same (object, direction) for t frames ...
ignored_frames: 300         # k: ... after the first k frames of the episode
episode_gap: 0.5            # s without a frame (or time going back) starts a new episode
hand_topic: /hand
leap_topic: /leap_motion/leap_device
objects_topic: /particle_tracker/objects_state   # ObjectsState, poses in head_camera (or base)
keep_missing: true          # an object that leaves the tracker output keeps its last position
# object_positions: {cup: [0.64, -0.32, -0.15], ...}   # base frame; set to use instead of the topic
mapping:                    # Leap (m, y up, z toward the user) -> base:
  scale: 1.5                #   p_base = base_origin + scale * R_base_leap (p_leap - leap_origin)
  leap_origin: [0.0, 0.20, 0.0]
  base_origin: [0.30, -0.35, 0.05]
