# object_initializer defaults (private params of the node)
rgb_topic: /camera/rgb/image_raw
depth_topic: /camera/depth/image
camera_info_topic: /camera/depth/camera_info
weights: ""            # empty: <package>/models/maskrcnn_rgbd.pt (RGB-D); maskrcnn_tiny.pt: the first, RGB-only weights
score_threshold: 0.5   # Mask R-CNN detections below are ignored
shape_labels: true     # name objects by detector scores and their shape in the depth (perception/shape_labels.py)
max_pair_dt: 0.5       # s; the latest rgb and depth must be this close
subscribe_on_demand: true   # subscribe to the camera topics only while a find needs a frame (else all along)
frame_wait: 5.0        # wall s a find waits for the topics once subscribed, and for the RGB frame
use_up: true           # seed CPD rotations with the table's up axis (camera fixed on Baxter's head)
upright: true          # objects stand on the table: keep their z axis up when it fits as well
base_frame: base      # tf frame the camera pose (up prior) is looked up in; no tf: the constant head pose
auto_start: false      # find the objects once and start the trackers
names: []              # objects to find on auto_start (empty = every object detected)
trackers: [particle_tracker, gaussian_tracker]
tracker_wait: 20.0     # s to wait for each tracker's track_objects service
auto_start_tries: 10
reinit_lost: false     # find lost objects again (tracking.launch: true); see scripts/object_initializer
reinit_period: 1.0     # s between tries for one object, doubling after each miss ...
reinit_max_period: 8.0 # ... up to this
objects:
  package: tradedctl
  directory: meshes
frame_check:           # the trackers' depth checks (perception/frame_check.py): garbage answers success false
  near: 0.2
  far: 8.0
  max_out_of_range: 0.05
  min_valid_pixels: 50
