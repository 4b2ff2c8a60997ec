rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 152065000000
  files:
  - duration:
      nanoseconds: 59995000000
    message_count: 30922
    path: torsional_upsweep_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  - duration:
      nanoseconds: 59995000000
    message_count: 30924
    path: torsional_upsweep_1.mcap
    starting_time:
      nanoseconds_since_epoch: 60000000000
  - duration:
      nanoseconds: 32065000000
    message_count: 16527
    path: torsional_upsweep_2.mcap
    starting_time:
      nanoseconds_since_epoch: 120000000000
  message_count: 78373
  relative_file_paths:
  - torsional_upsweep_0.mcap
  - torsional_upsweep_1.mcap
  - torsional_upsweep_2.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 738
    topic_metadata:
      name: /motor_voltage
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  - message_count: 1523
    topic_metadata:
      name: /applied_voltage
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64
      type_description_hash: 
        RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
  - message_count: 30413
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 30413
    topic_metadata:
      name: /joint_states_filtered
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 15207
    topic_metadata:
      name: /clock
      offered_qos_profiles: []
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 79
    topic_metadata:
      name: /diagnostics
      offered_qos_profiles: []
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  version: 9
