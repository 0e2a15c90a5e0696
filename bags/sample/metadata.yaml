rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 5916139567
  starting_time:
    nanoseconds_since_epoch: 1797364200565997833
  message_count: 6065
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
      message_count: 32
    - topic_metadata:
        name: /wmm/touch_sensor/raw
        type: wmm_msgs/msg/TouchSensorRaw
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
        type_description_hash: RIHS01_af617ef77ec5c2584c9d4d216fd7c624502329126e0715a7fcfcedd3623360e9
      message_count: 501
    - topic_metadata:
        name: /wmm/tracking_error
        type: wmm_msgs/msg/TrackingError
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
        type_description_hash: RIHS01_5a2d4f6eec216ceab1be02d68ecaeb024b23aec505f03f2b40d49e0c7062f3d1
      message_count: 501
    - topic_metadata:
        name: /wmm/joint_states
        type: sensor_msgs/msg/JointState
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
        type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
      message_count: 501
    - topic_metadata:
        name: /wmm/wheel_encoders
        type: wmm_msgs/msg/WheelEncoders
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
        type_description_hash: RIHS01_5d8ad3f08579d1827327b94136473dccab9f6fd27192ea9d7a581f42bc2bba45
      message_count: 501
    - topic_metadata:
        name: /wmm/odom
        type: nav_msgs/msg/Odometry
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
        type_description_hash: RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
      message_count: 501
    - topic_metadata:
        name: /wmm/arm/joint_velocity_cmd
        type: wmm_msgs/msg/JointVelocityCommand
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
        type_description_hash: RIHS01_91f50cabf0f7ecafc99f86998e1d8684c05f2c28baf2433ddf2f73ef19c245e4
      message_count: 501
    - topic_metadata:
        name: /wmm/base/wheel_torque_cmd
        type: wmm_msgs/msg/WheelTorqueCommand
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
        type_description_hash: RIHS01_ec2adc61fc30ecb8ec880b94fc19ecb0d9c6939e97a710a4a97d0b2dbb364785
      message_count: 501
    - topic_metadata:
        name: /wmm/platform/motion
        type: wmm_msgs/msg/PlatformMotion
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
        type_description_hash: RIHS01_09b309a604924e6e1d1f32e24fd83aa0ef9c02cce802572a2fadeb7c30a79522
      message_count: 501
    - topic_metadata:
        name: /wmm/platform_error
        type: wmm_msgs/msg/PlatformError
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
        type_description_hash: RIHS01_ac56aebe8221b8340cec7e589386fce524b91866de3f32c39fd75f9f18ab94a5
      message_count: 501
    - topic_metadata:
        name: /wmm/sim/ground_truth
        type: nav_msgs/msg/Odometry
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
        type_description_hash: RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
      message_count: 501
    - topic_metadata:
        name: /wmm/sim/tracking_error
        type: wmm_msgs/msg/TrackingError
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
        type_description_hash: RIHS01_5a2d4f6eec216ceab1be02d68ecaeb024b23aec505f03f2b40d49e0c7062f3d1
      message_count: 501
    - topic_metadata:
        name: /wmm/sim/markers
        type: visualization_msgs/msg/MarkerArray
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
        type_description_hash: RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
      message_count: 21
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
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
        type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
      message_count: 501
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - bag_0.mcap
  files:
    - path: bag_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1797364200565997833
      duration:
        nanoseconds: 5916139567
      message_count: 6065
  custom_data:
    wmm.parameters.platform_controller: "control_rate_hz: 50.0\nestimation.bandwidth: 30.0\nestimation.window_s: 0.2\nestop_heartbeat_timeout_s: 0.5\nexecutor: events\ngeometry.L1: 0.2\ngeometry.L2: 0.2\ngeometry.L3: 0.2\ngeometry.b: 0.105\ngeometry.d: 0.01\ngeometry.r: 0.025\ninertia.I_c: 0.08\ninertia.I_m: 4.0e-05\ninertia.I_w: 8.0e-05\ninertia.m_c: 15.0\ninertia.m_w: 0.2\ninput_timeout_s: 0.1\nlimits.dls_damping: 0.02\nlimits.max_joint_rate: 1.0\nlimits.max_seam_rate: 0.1\nlimits.max_wheel_torque: 1.5\nlimits.singular_sin_theta2: 0.2\nmanipulator.k1: 2.0\nmanipulator.k2: 2.0\nmanipulator.k3: 2.0\nmanipulator.w_R_feedforward: 0.0\nmanipulator.w_R_tau: 0.5\nplatform.Q1: 0.005\nplatform.Q2: 0.13962634015954636\nplatform.delta1: 0.002\nplatform.delta2: 0.03490658503988659\nplatform.epsilon: 0.05235987755982989\nplatform.gamma1: 0.015\nplatform.gamma2: 0.3490658503988659\nplatform.k4: 1.0\nplatform.k5: 40.0\nplatform.k6: 2.0\nprofile: production\nrequire_cycle: false\nrequire_estop_heartbeat: false\nsafety.resume_ramp_s: 0.5\nstart_type_description_service: true\ntrigger: synced\nuse_sim_time: true\nv_R: 0.0075\n"
    wmm.parameters.manipulator_controller: "control_rate_hz: 50.0\nestimation.bandwidth: 30.0\nestimation.window_s: 0.2\nestop_heartbeat_timeout_s: 0.5\nexecutor: events\ngeometry.L1: 0.2\ngeometry.L2: 0.2\ngeometry.L3: 0.2\ngeometry.b: 0.105\ngeometry.d: 0.01\ngeometry.r: 0.025\ninertia.I_c: 0.08\ninertia.I_m: 4.0e-05\ninertia.I_w: 8.0e-05\ninertia.m_c: 15.0\ninertia.m_w: 0.2\ninput_timeout_s: 0.1\nlimits.dls_damping: 0.02\nlimits.max_joint_rate: 1.0\nlimits.max_seam_rate: 0.1\nlimits.max_wheel_torque: 1.5\nlimits.singular_sin_theta2: 0.2\nmanipulator.k1: 2.0\nmanipulator.k2: 2.0\nmanipulator.k3: 2.0\nmanipulator.w_R_feedforward: 0.0\nmanipulator.w_R_tau: 0.5\nplatform.Q1: 0.005\nplatform.Q2: 0.13962634015954636\nplatform.delta1: 0.002\nplatform.delta2: 0.03490658503988659\nplatform.epsilon: 0.05235987755982989\nplatform.gamma1: 0.015\nplatform.gamma2: 0.3490658503988659\nplatform.k4: 1.0\nplatform.k5: 40.0\nplatform.k6: 2.0\nprofile: production\nrequire_cycle: false\nrequire_estop_heartbeat: false\nsafety.resume_ramp_s: 0.5\nstart_type_description_service: true\ntrigger: synced\nuse_sim_time: true\nv_R: 0.0075\n"
  ros_distro: jazzy
