rosbag2_bagfile_information:
  compression_format: zstd
  compression_mode: file
  custom_data: null
  duration:
    nanoseconds: 265980000000
  files:
  - duration:
      nanoseconds: 265980000000
    message_count: 26340
    path: vicon_pose_bag.db3.zstd
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 26340
  relative_file_paths:
  - vicon_pose_bag.db3.zstd
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 26340
    topic_metadata:
      name: /vicon/rig/pose
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  version: 9
