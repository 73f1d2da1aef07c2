rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 24000000000
  files:
  - duration:
      nanoseconds: 24000000000
    message_count: 35795
    path: rig_second_kind.mcap
    starting_time:
      nanoseconds_since_epoch: 1765000000001000000
  message_count: 35795
  relative_file_paths:
  - rig_second_kind.mcap
  ros_distro: kilted
  starting_time:
    nanoseconds_since_epoch: 1765000000001000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 11852
    topic_metadata:
      name: /rig/drive/joint_states
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 11850
    topic_metadata:
      name: /rig/rotor/joint_states
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 11852
    topic_metadata:
      name: /rig/rotor/proximity
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 241
    topic_metadata:
      name: /rig/motor/winding_temperature
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: volatile
        history: unknown
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/Temperature
      type_description_hash: 
        RIHS01_72514a14126ab9f8a9abec974c78e5610a367b59db5da355ff1fb982d5bad4b8
  version: 9
