# gaussian_tracker: DBOT's gaussian_tracker.yaml names and meanings
# (reference/dbot.md section 1.3), loaded as the node's private params.
# Where our default differs from DBOT's, the comment says so and why.
depth_image_topic: /camera/depth/image
camera_info_topic: /camera/depth/camera_info
# DBOT: 8 (80x60); at 8 our small objects cover 2-4 pixels, at 4 25-40.
downsampling_factor: 4
threads: 1                  # extension: embree threads (0 = all cores)
max_triangles: 3000         # extension: mesh simplification for ray casting
camera_info_timeout: 2.0    # DBOT's GF node waits 2 s

gaussian_filter:
  moving_average_update_rate: 1.0
  center_object_frame: true
  unscented_transform:
    alpha: 1.0
  # extension: per-object pixel budget (0 = all pixels, DBOT)
  max_pixels: 200
  # extension: initial pose sigma (linear m, angular rad); DBOT: 0
  initial_sigma: [0.0, 0.0]
  # extension: measurement updates per frame (iterated filter); DBOT: 1
  iterations: 1
  object_transition:
    linear_sigma_x: 0.002
    linear_sigma_y: 0.002
    linear_sigma_z: 0.002
    angular_sigma_x: 0.01
    angular_sigma_y: 0.01
    angular_sigma_z: 0.01
    velocity_factor: 0.8
  observation:
    fg_noise_std: 0.001
    # uniform tail arguments
    tail_weight: 0.1
    uniform_tail_min: -5000.0
    uniform_tail_max: 5000.0
    bg_depth: -3.0          # DBOT: background at infinity; see bg_offset
    bg_noise_std: 100.0
    # extension: a pixel a hypothesis does not cover predicts the object's
    # far side + bg_offset (a finite stand-in for DBOT's background at infinity)
    bg_offset: 0.1
    # extension: a return this far (m) in front of every sigma point's render
    # is an unknown occluder and left to the tail
    occlusion_margin: 0.03
