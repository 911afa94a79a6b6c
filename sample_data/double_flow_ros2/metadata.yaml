rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 19930000000
  files:
  - duration:
      nanoseconds: 19930000000
    message_count: 622
    path: double_flow_ros2.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000000000000
  message_count: 622
  relative_file_paths:
  - double_flow_ros2.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /fipp/config
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 1
    topic_metadata:
      name: /tf_static
      offered_qos_profiles: []
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  - message_count: 200
    topic_metadata:
      name: /tf
      offered_qos_profiles: []
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  - message_count: 20
    topic_metadata:
      name: /velodyne_points
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/PointCloud2
      type_description_hash: 
        RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5
  - message_count: 200
    topic_metadata:
      name: /fipp/ground_truth
      offered_qos_profiles: []
      serialization_format: cdr
      type: hdl_people_tracking/msg/TrackArray
      type_description_hash: 
        RIHS01_8c43a4e62f54280a05d90f80c2bef21f0b06a2b353607e7d40b671b8fbef630a
  - message_count: 200
    topic_metadata:
      name: /hdl_people_tracking_nodelet/tracks
      offered_qos_profiles: []
      serialization_format: cdr
      type: hdl_people_tracking/msg/TrackArray
      type_description_hash: 
        RIHS01_8c43a4e62f54280a05d90f80c2bef21f0b06a2b353607e7d40b671b8fbef630a
  version: 9
