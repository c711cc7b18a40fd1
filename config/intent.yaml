# intent node defaults (loaded into the node's private namespace)
model: set                  # set (per-object, any number of objects) | mlp (the paper's, 3 objects) | gru (3 objects)
goal_rule: calibrated       # calibrated (waits for confident, stable object AND direction) | paper (t after k)
consecutive_frames: 80      # paper rule: t, the same (object, direction) for t frames ...
ignored_frames: 300         # ... after the first k frames of the episode
# calibrated:               # override the model's chosen thresholds (models/intent_set.json: rule)
#   stable_frames: 36       #   frames the confident arg-max pair must hold
#   p_object: 0.9           #   calibrated object probability at least
#   p_direction: 0.9        #   calibrated direction probability at least
#   min_frames: 90          #   minimum evidence: frames of the episode ...
#   min_travel: 0.05        #   ... and palm travel from rest (m, base frame)
episode_gap: 0.5            # s without a frame (or time going back) starts a new episode
max_queue: 360              # hand frames waiting for the node at most (2 s): past it the oldest are dropped, counted, logged
max_batch: 180              # frames answered in one batch at most when the node is behind (ros/intent_node.py)
hand_topic: /hand
leap_topic: /leap_motion/leap_device
objects_topic: /particle_tracker/objects_state   # ObjectsState, poses in head_camera (or base)
object_timeout: 1.0         # s: an object absent from the tracker output this long drops out (a silent tracker drops none)
# keep_missing: false       # true: keep every object ever seen (unset: true for mlp/gru, which need 3; false for set)
# object_positions: {cup: [0.64, -0.32, -0.15], ...}   # base frame; set to use instead of the topic
mapping:                    # Leap (m, y up, z toward the user) -> base:
  scale: 1.5                #   p_base = base_origin + scale * R_base_leap (p_leap - leap_origin)
  leap_origin: [0.0, 0.20, 0.0]
  base_origin: [0.30, -0.35, 0.05]
