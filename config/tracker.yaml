# Example parameters of the siamsa_tracker node (ros2 run siamsa_ros tracker --ros-args
# --params-file tracker.yaml). Every parameter, its unit and range: msg_conventions.md.
siamsa_tracker:
  ros__parameters:
    tracker_kind: siamsa        # siamsa (the model) | xcorr (training-free, needs torch)
    checkpoint: ''              # path of a converted checkpoint (siamsa convert) or model.pth
    variant: ''                 # iros22 | tii22 (needed for the authors' model.pth)
    device: cpu                 # cpu | cuda | cuda:N | auto
    threads: 1                  # torch CPU threads, 0 = all cores (1: fastest on a shared CPU)
    image_transport: raw        # raw (image_raw) | compressed (image_raw/compressed)
    image_qos: sensor_data      # sensor_data (best effort) | reliable
    object_width_m: 0.0         # known target width [m]; or set initial_range_m [m]
    initial_range_m: 0.0
    object_height_m: 0.0        # with object_width_m: Z from the box area [m]
    size_rate_gain: 0.0         # approach-aware size update (0 = the release; 0.5 for approaches)
    size_source: network        # network (the release) | flow (box scale from optical flow)
    low_confidence_score: 0.3
    lost_score: 0.15
    lost_patience: 3            # [frames]
    frame_buffer_size: 10       # [frames] for stamped init boxes
    publish_marker: false       # visualization_msgs/ImageMarker on ~/marker
