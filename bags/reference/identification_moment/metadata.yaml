rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 9950000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 2882
  topics_with_message_count:
  - topic_metadata:
      name: /diagnostics
      type: diagnostic_msgs/msg/DiagnosticArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    message_count: 37
  - topic_metadata:
      name: /identification/moment
      type: store_rig_msgs/msg/AeroCoefficients
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_4e868de10cb8883504d08e6e962227e185e81dd9aad6865da2f2aac512c6d8aa
    message_count: 116
  - topic_metadata:
      name: /lco/status
      type: store_rig_msgs/msg/LcoStatus
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_e79a95f585adb78a8f390da1e447f020f3d0bf759e68efdf0e4bd8939c57f684
    message_count: 60
  - topic_metadata:
      name: /lockstep/ack
      type: store_rig_msgs/msg/LockstepAck
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_16f500eecf1bab32f83f8fbcd4747e56fd88c47e19ce56286f9e2a65888b6fbf
    message_count: 1068
  - topic_metadata:
      name: /sensors/accel_pitch
      type: store_rig_msgs/msg/SensorSamples
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_734168138d2e18db91f5a20bfafeb9032724774e9c10b235298cdbf0c190d165
    message_count: 200
  - topic_metadata:
      name: /sensors/accel_plunge
      type: store_rig_msgs/msg/SensorSamples
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_734168138d2e18db91f5a20bfafeb9032724774e9c10b235298cdbf0c190d165
    message_count: 200
  - topic_metadata:
      name: /sensors/gust_probe
      type: store_rig_msgs/msg/SensorSamples
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_734168138d2e18db91f5a20bfafeb9032724774e9c10b235298cdbf0c190d165
    message_count: 200
  - topic_metadata:
      name: /sensors/rvdt_pitch
      type: store_rig_msgs/msg/SensorSamples
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_734168138d2e18db91f5a20bfafeb9032724774e9c10b235298cdbf0c190d165
    message_count: 200
  - topic_metadata:
      name: /sensors/rvdt_plunge
      type: store_rig_msgs/msg/SensorSamples
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_734168138d2e18db91f5a20bfafeb9032724774e9c10b235298cdbf0c190d165
    message_count: 200
  - topic_metadata:
      name: /store_plant/conditions
      type: store_rig_msgs/msg/RunConditions
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_f081e2dbe0ee6de03cae212bd77556d9735d2e3cc5f6437f1534072320c0b986
    message_count: 1
  - topic_metadata:
      name: /store_plant/state
      type: store_rig_msgs/msg/PlantState
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_2dce6c30626893edc26abbe6aa6104b47b49529fd5e1eb2fae8704c08e18eda1
    message_count: 200
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 200
  - topic_metadata:
      name: /gust_generator/gust
      type: store_rig_msgs/msg/GustState
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_0b8eab0b4f6507ceebf9bfda565ed8acac50ba3fa49ee49e740e9853d78a2040
    message_count: 200
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - identification_moment_0.mcap
  files:
  - path: identification_moment_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 9950000000
    message_count: 2882
  custom_data:
    store_rig.status: closed
    store_rig.updated_unix_ns: '1797314705722500864'
  ros_distro: jazzy
