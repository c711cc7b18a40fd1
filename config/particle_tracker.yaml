# particle_tracker: DBOT's particle_tracker.yaml names and meanings
# (reference/dbot.md section 1.3), loaded as the node's private params.
# Where our default differs from DBOT's, the comment says so and why.
depth_image_topic: /camera/depth/image
camera_info_topic: /camera/depth/camera_info
# DBOT: 8 (80x60). Our head camera sees the objects small: at 8 the cube and
# the sphere cover 2-4 pixels and drift; at 4 (160x120) they cover 25-40.
downsampling_factor: 4
# extension: embree threads for ray casting (0 = all cores)
threads: 1
# extension: simplify meshes above this many triangles for ray casting
max_triangles: 3000
# seconds to wait for camera_info before warning (DBOT: 60 s for the PF node)
camera_info_timeout: 60.0

particle_filter:
  cpu:
    sample_count: 100       # per object (DBOT: 100 shared by all objects' blocks)
  # not supported (README, Tracking): use_gpu, gpu/*, moving_average_update_rate
  # (only 1.0: no smoothing), center_object_frame (only true); other values stop the node
  max_kl_divergence: 2.0
  # extension: per-object pixel budget; an object that would cover more
  # pixels uses every s-th row/column (0 = all, DBOT). 200 as the Gaussian
  # tracker's (session 7; was 100): at 100 the jug (101-200 pixels) was scored on
  # every 2nd row and column, a quarter of its pixels, too few of its handle
  # to tell its yaw: started 10-20 deg off on a static scene it stayed 20 deg
  # off, at 200 it comes back to 5-8 deg (teleop episode seeds 3-5, not the
  # reported ones: claimed-frame rotation p95 16.5 -> 13.0 deg, the jug's 19.5 -> 11.8)
  max_pixels: 200
  # extensions for initial poses 2-6 cm / 10-30 deg off (particle_filter.py's docstring):
  # scatter the initial particles (linear m, angular rad; DBOT: 0), use
  # initial_sample_count of them during the first anneal_frames frames of a
  # (re)started object, with the log-likelihood scaled by a factor rising
  # from anneal_start to 1 (annealing; DBOT: off). Chosen on the robustness
  # benchmark's tuning scenes (--tune, seeds 10000..10002): from 4 cm / 20 deg
  # ADD-S AUC 79.6 (do nothing) -> 96.7, from 6 cm / 30 deg 71.6 -> 94.8.
  initial_spread: [0.02, 0.15]
  initial_sample_count: 300
  anneal_frames: 15
  anneal_start: 0.1
  # extension: a start the start-up search located (initial_search) restarts with this
  # spread (linear m, angular rad), sample_count particles and no annealing
  located_spread: [0.003, 0.02]
  # extension (DBOT: a fixed count): an object whose support stayed at least settle_support
  # and whose mean moved less than settle_move m (centre shift + radius x turn) a frame for
  # settle_frames frames in a row keeps settled_count particles; the first frame either fails,
  # it is resampled back to sample_count (0: off). Cuts the 7-object frame by about a quarter.
  settled_count: 50
  settle_support: 0.6
  settle_frames: 10
  settle_move: 0.01
  observation:
    occlusion:
      initial_occlusion_prob: 0.1
      p_occluded_visible: 0.1
      p_occluded_occluded: 0.7
    kinect:
      tail_weight: 0.01
      model_sigma: 0.003
      sigma_factor: 0.0014247
  object_transition:
    linear_sigma_x: 0.0025
    linear_sigma_y: 0.0025
    linear_sigma_z: 0.0025
    angular_sigma_x: 0.02
    angular_sigma_y: 0.02
    angular_sigma_z: 0.02
    # DBOT: 0.8. Ours 0: with a damped random walk on the velocity, a static object's
    # weakly seen yaw (a lego's, a jug's) drifts like an integrated random walk (10-45 deg
    # within 4 s on the head camera from the truth, static tuning scenes of episode seeds
    # 3, 7, 10, 11); a plain random walk on the pose halves its p95 there (README, Tracking)
    velocity_factor: 0.0

# extension: the start-up (and re-lock) search both trackers share
# (perception/startup.py): on the first frame of a (re)started object, a
# translation grid (step, within radius of the given pose) x yaw candidates
# about the support plane's normal, the best `keep` refined by point-to-plane
# ICP on the object's standing points (the other objects' footprints masked),
# scored by the rendered depth; the filter starts from the winner.
initial_search:
  enabled: true
  radius: 0.06              # m
  step: 0.02                # m
  yaw: 25.0                 # deg between yaw candidates
  yaw_steps: 1              # 0, +-yaw
  keep: 10
  icp_iterations: 8
  passes: 2                 # objects starting together: the 2nd pass masks the others at their 1st-pass poses
  # re-lock (startup.relock): every relock_every frames (staggered) a tracked, supported object's
  # mean is refined by ICP on all its standing points, kept when it beats the filter's pose by
  # relock_margin net pixels and relock_share of its footprint, turning it by at most relock_max_turn deg
  relock_every: 10
  relock_margin: 2.0
  relock_share: 0.05
  relock_max_turn: 15.0
  relock_iterations: 6       # ICP steps, the gate shrinking from relock_gate (m) to 5 mm
  relock_gate: 0.02
  relock_min_support: 0.1   # re-lock objects whose last support was at least this (0.3 left a drifted lego at 0.25 unlocked)

# extension: depth-frame validation before the filter sees a frame
# (perception/frame_check.py); a rejected frame changes nothing
frame_check:
  near: 0.2                 # m: finite values outside [near, far] are no depth
  far: 8.0
  max_out_of_range: 0.05    # more than this share of the finite pixels out of range: reject
  min_valid_pixels: 50      # (downsampled) pixels
  min_valid_ratio: 0.5      # valid share below this x the recent median: an implausible jump
  max_median_change: 0.3    # relative change of the median depth: an implausible jump
  history: 15               # accepted frames in the reference
  rebaseline_after: 10      # consecutive 'jumps' are a new view: accepted

# extension: /<tracker>/track_status (TrackStatus); see perception/tracking.py
track_status:
  support_threshold: 0.3    # confidence below: unsupported
  lost_after: 0.5           # s unsupported: lost, held at the last supported pose
  empty_threshold: 0.05     # confidence below this is no support at all (fallen, moved, hidden) ...
  lost_after_empty: 0.2     # ... and is lost after this many s
  converge_time: 1.5        # s after a (re)start before an unsupported object can be lost (one already
                            # supported since, by the no-support rule within it)
  resume_threshold: 0.5     # a held object resumes after resume_frames frames above this
  resume_frames: 3
  min_observed_share: 0.2   # a block is updated only when this share of its footprint has depth,
  max_occluded_share: 0.5   # at most this share of it is seen well in front of the render (occluded),
  occluded_margin: 0.03     # m: "well in front"
  min_support_to_move: 0.1  # and its last confidence was at least this (else held where it is)
  support_tolerance: 0.003  # m; a pixel supports the pose within tol = this + factor z^2 (the floor, Kinect) ...
  support_sigma_factor: 0.003
  support_noise_factor: 2.5  # ... or this x the depth noise measured on the frames where larger (0: the floor only)
  min_informative_share: 0.25  # support counts only footprint pixels whose render stands out of the surface (at least this share)
