rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 4900000000
  files:
  - duration:
      nanoseconds: 4900000000
    message_count: 50
    path: bag_without_storage.db3
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 50
  relative_file_paths:
  - bag_without_storage.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 50
    topic_metadata:
      name: /flange
      offered_qos_profiles: ''
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  version: 8
