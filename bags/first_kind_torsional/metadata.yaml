rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    sommer_twin.overrides: '["drive.kind=motor"]'
    sommer_twin.recorded_by: sommer_twin recorder
    sommer_twin.scenario: first_kind_torsional
  duration:
    nanoseconds: 90000000000
  files:
  - duration:
      nanoseconds: 90000000000
    message_count: 81196
    path: first_kind_torsional.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 81196
  relative_file_paths:
  - first_kind_torsional.mcap
  ros_distro: kilted
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 22501
    topic_metadata:
      name: /rotor/whirl
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: transient_local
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
  - message_count: 22501
    topic_metadata:
      name: /rotor/state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: transient_local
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
  - message_count: 22501
    topic_metadata:
      name: /motor/state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: transient_local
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
  - message_count: 4501
    topic_metadata:
      name: /clock
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: transient_local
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
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 4501
    topic_metadata:
      name: /capture/status
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: transient_local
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
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  - message_count: 190
    topic_metadata:
      name: /diagnostics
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
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  - message_count: 4501
    topic_metadata:
      name: /supervisor/status
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 0
        durability: transient_local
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
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  version: 9
