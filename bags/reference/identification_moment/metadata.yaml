rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 9950000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 2840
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
    message_count: 53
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
      type_description_hash: RIHS01_5fa6c2c644db05176dd2ed59770c54d91e464181a6b0ae9393e3cd120c4bc01b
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
    message_count: 1010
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
      name: /store_plant/airspeed_command
      type: store_rig_msgs/msg/AirspeedCommand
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
      type_description_hash: RIHS01_b69089d28a85573f861f577eb34500e170ee39437a596ce0ef83b0d454dd8784
    message_count: 0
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
      type_description_hash: RIHS01_f8f28e43a803b236d2cbe56f5b96e8a0cbf6e4f2b13d0d3b25a0c30a0a30f082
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
      name: /gust_generator/command
      type: store_rig_msgs/msg/GustCommand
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
      type_description_hash: RIHS01_c7f2446372da0ee0d3f8739c8aa92819fd96c6473f6151bfd1d9bab02ce084ac
    message_count: 0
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
      type_description_hash: RIHS01_7acddc84d3880a0afce31d08a2f4c7a7596618c51804eee9a1917cf6f348dbf4
    message_count: 116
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
    message_count: 2840
  custom_data:
    store_rig.status: closed
    store_rig.updated_unix_ns: '1797859344919497292'
  ros_distro: jazzy
