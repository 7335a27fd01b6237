rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    siamsa.init_box_xywh: 372.2103,287.1075,62.0,41.3333
    siamsa.video: demo_approach
  duration:
    nanoseconds: 7900000000
  files:
  - duration:
      nanoseconds: 7900000000
    message_count: 321
    path: demo_approach.mcap
    starting_time:
      nanoseconds_since_epoch: 1000000000000000000
  message_count: 321
  relative_file_paths:
  - demo_approach.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1000000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 80
    topic_metadata:
      name: /image_raw/compressed
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CompressedImage
      type_description_hash: 
        RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a
  - message_count: 80
    topic_metadata:
      name: /camera_info
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: 
        RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  - message_count: 1
    topic_metadata:
      name: /siamsa_tracker/init_box
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PolygonStamped
      type_description_hash: 
        RIHS01_b7cf07932f1523d4b4088075945c1a0141f7cd21da87cc940fc61652e9138b46
  - message_count: 80
    topic_metadata:
      name: /ground_truth/bbox
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PolygonStamped
      type_description_hash: 
        RIHS01_b7cf07932f1523d4b4088075945c1a0141f7cd21da87cc940fc61652e9138b46
  - message_count: 80
    topic_metadata:
      name: /ground_truth/position
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  version: 9
