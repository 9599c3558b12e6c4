rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1626283290
  starting_time:
    nanoseconds_since_epoch: 1797063632128106756
  message_count: 15975
  topics_with_message_count:
  - topic_metadata:
      name: /parameter_events
      type: rcl_interfaces/msg/ParameterEvent
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204
    message_count: 54
  - topic_metadata:
      name: /joint_states
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 4001
  - topic_metadata:
      name: /drive/command
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 4000
  - topic_metadata:
      name: /controller/analysis
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 4000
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
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 3918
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
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      - history: unknown
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: automatic
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    message_count: 2
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - delay_example_1_0.mcap
  files:
  - path: delay_example_1_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797063632128106756
    duration:
      nanoseconds: 1626283290
    message_count: 15975
  custom_data:
    dz_servo.recorder_parameters: 'bag_name: delay_example_1

      chunk_interval_s: 0.5

      chunk_size: 1048576

      compression: zstd

      drain_max: 256

      duration_s: 0.0

      output_dir: bags/reference

      param_files:

      - /tmp/dz-run-xxx8tzk7/run_params.yaml

      - /work/main/config/delay_example_1.yaml

      periodic_topics:

      - joint_states

      - drive/command

      - controller/analysis

      queue_depth: 10000

      rate_hz: 2000.0

      split_duration_s: 0.0

      split_size_mb: 0.0

      topics:

      - joint_states

      - drive/command

      - controller/analysis

      - diagnostics

      - /clock

      - /parameter_events

      '
    dz_servo.params.run_params.yaml: "plant:\n  ros__parameters:\n    model: delay_example_1\n\
      \    rate_hz: 2000.0\n    clock_mode: lockstep\n    substeps: 1\n    command_timeout_s:\
      \ 0.05\n    lockstep_timeout_s: 5.0\n    duration_s: 2.0\n    wait_for_commander:\
      \ true\n    min_subscribers: 1\n    realtime_priority: 50\n    joint_prefix:\
      \ ''\n    deadzone.m_p: 1.0\n    deadzone.b_p: 0.4\n    deadzone.m_n: 1.0\n\
      \    deadzone.b_n: -0.4\n    deadzone.m_p_amp: 0.0\n    deadzone.b_p_amp: 0.1\n\
      \    deadzone.m_n_amp: 0.0\n    deadzone.b_n_amp: 0.1\n    deadzone.omega: 1.0\n\
      \    deadzone.phase: 0.0\n    initial_state:\n    - 2.0\n    - 0.5\n    - -2.0\n\
      \    physics.delay_s: 0.2\n    physics.disturbance_amplitude: 0.3\n    sensors.dac_min_v:\
      \ -20.0\n    sensors.dac_max_v: 20.0\n    sensors.dac_bits: 16\n    sensors.encoder_counts_per_rev:\
      \ 8388608\n    sensors.linear_quantum_m: 1.0e-06\n    sensors.torque_noise_std:\
      \ 0.0\n    sensors.seed: 0\ncontroller:\n  ros__parameters:\n    controller:\
      \ backstepping\n    inverse: nonsmooth\n    k_dz: 100.0\n    model: delay_example_1\n\
      \    regulated_joint: 0\n    command_timeout_s: 0.5\n    realtime_priority:\
      \ 0\n    busy_poll_s: 0.002\n    deadzone.m_p: 1.0\n    deadzone.b_p: 0.5\n\
      \    deadzone.m_n: 1.0\n    deadzone.b_n: -0.5\n    reference.kind: setpoint\n\
      \    reference.offset: 0.0\n    reference.amplitudes:\n    - 0.1\n    - 0.09\n\
      \    - 0.08\n    reference.frequencies:\n    - 2.5132741228718345\n    - 3.141592653589793\n\
      \    - 3.7699111843077517\n    reference.phases:\n    - -1.5707963267948966\n\
      \    - -1.5707963267948966\n    - -1.5707963267948966\n    gains.g:\n    - 9.0\n\
      \    - 15.0\n    gains.theta: 0.6666666666666666\n"
    dz_servo.params.delay_example_1.yaml: "# Scenario: paper 001, example 1 (eq. 38),\
      \ SPEC section 4. Nonlinear time-delay plant with an\n# unmeasured state eta,\
      \ a time-varying dead-zone input and the backstepping robust stabilizer\n# with\
      \ bound-based overcompensation (eq. 39). Everything is dimensionless (\"V\"\
      \ = units of v).\n# Pass the whole file with --ros-args --params-file config/delay_example_1.yaml.\n\
      plant:\n  ros__parameters:\n    model: delay_example_1\n    rate_hz: 2000.0\
      \              # the rig's 2 kHz loop; at 10 kHz the run differs by < 2.2e-3\n\
      \    clock_mode: lockstep         # reproducible default\n    substeps: 1  \
      \                # RK4 at 0.5 ms: substeps 4 changes the run by < 1e-11\n  \
      \  command_timeout_s: 0.05      # realtime watchdog: torque-off after 100 missed\
      \ samples\n    lockstep_timeout_s: 5.0\n    duration_s: 0.0              # run\
      \ until shut down; dz-run stops the run at run.duration_s\n    wait_for_commander:\
      \ true   # realtime: tick only once a controller is connected\n    min_subscribers:\
      \ 1        # dz-run sets 2 when it records (controller + recorder)\n    realtime_priority:\
      \ 50      # realtime executable: SCHED_FIFO (0 = normal), see dz_plant/rt.py\n\
      \    joint_prefix: ''\n    # True dead-zone, paper 001 notation m = 1, b_r(t)\
      \ = 0.4 + 0.1 sin t, b_l(t) = 0.4 - 0.1 sin t,\n    # converted at the boundary\
      \ (SPEC 1): b_p(t) = b_r(t), b_n(t) = -b_l(t) = -0.4 + 0.1 sin t.\n    deadzone.m_p:\
      \ 1.0\n    deadzone.b_p: 0.4\n    deadzone.m_n: 1.0\n    deadzone.b_n: -0.4\n\
      \    deadzone.m_p_amp: 0.0\n    deadzone.b_p_amp: 0.1        # + 0.1 sin t on\
      \ b_r\n    deadzone.m_n_amp: 0.0\n    deadzone.b_n_amp: 0.1        # b_l = 0.4\
      \ - 0.1 sin t, so b_n = -b_l moves by + 0.1 sin t\n    deadzone.omega: 1.0 \
      \         # rad/s: the papers' sin(t)\n    deadzone.phase: 0.0          # rad\n\
      \    initial_state: [2.0, 0.5, -2.0]   # eta(0), x1(0), x2(0), paper 001 section\
      \ 4\n    physics.delay_s: 0.2              # tau (s), eq. 38; constant initial\
      \ history x(t) = x(0), t < 0\n    physics.disturbance_amplitude: 0.3  # the\
      \ 0.3 sin t of the x2 equation\n    # The paper has no DAC. Ours keeps the rig's\
      \ 16 bits but widens the range: the command peaks\n    # at |v| = 12.19 at t\
      \ = 0 (alpha_2(0) = -11.69 minus b_l_max); +-20 leaves 64 % margin with\n  \
      \  # an LSB of 6.1e-4. (With the rig's +-10 the command saturates until t =\
      \ 0.23 s; the run\n    # still converges to the same final state.)\n    sensors.dac_min_v:\
      \ -20.0\n    sensors.dac_max_v: 20.0\n    sensors.dac_bits: 16\n    # x1, x2\
      \ are joints of kind 'state': the encoder does not quantize them (exact states,\
      \ as in\n    # the paper, which assumes them measured); the counts only matter\
      \ for revolute joints.\n    sensors.encoder_counts_per_rev: 8388608\n    sensors.linear_quantum_m:\
      \ 1.0e-06\n    sensors.torque_noise_std: 0.0   # no torque sensor in paper 001;\
      \ the effort is reported exactly\n    sensors.seed: 0\ncontroller:\n  ros__parameters:\n\
      \    controller: backstepping\n    # Eq. 39 overcompensates with the Assumption\
      \ 2 bounds: v = alpha/m_min + b_r_max (alpha > 0),\n    # 0, alpha/m_min - b_l_max\
      \ (alpha < 0). That is the non-smooth inverse with the estimates set\n    #\
      \ to the bounds, so the inverse is configured here rather than coded in the\
      \ controller.\n    inverse: nonsmooth\n    k_dz: 100.0                  # unused\
      \ (smooth inverse only)\n    model: delay_example_1       # nominal model: fixes\
      \ the order n = 2 the gains must have\n    regulated_joint: 0           # x1\n\
      \    command_timeout_s: 0.5\n    realtime_priority: 0       # executable: normal\
      \ scheduling: it busy-polls (busy_poll_s), and a\n                         \
      \      # FIFO busy-poller starves the recorder on 2 cores (measured)\n    busy_poll_s:\
      \ 0.002        # executable: poll between 2 kHz states (one core) for latency\n\
      \    deadzone.m_p: 1.0            # m_min (m_r = m_l = 1, constant)\n    deadzone.b_p:\
      \ 0.5            # b_r_max = sup(0.4 + 0.1 sin t), the paper's bar b_r = 0.5\n\
      \    deadzone.m_n: 1.0            # m_min\n    deadzone.b_n: -0.5          \
      \ # -b_l_max, bar b_l = 0.5\n    reference.kind: setpoint     # stabilization\
      \ of the origin\n    reference.offset: 0.0\n    # Unused with a set point; kept\
      \ non-empty because ROS cannot type an empty list parameter.\n    reference.amplitudes:\
      \ [0.1, 0.09, 0.08]\n    reference.frequencies: [2.5132741228718345, 3.141592653589793,\
      \ 3.7699111843077517]\n    reference.phases: [-1.5707963267948966, -1.5707963267948966,\
      \ -1.5707963267948966]\n    # alpha_1 = -9 x1^(5/3), alpha_2 = -15 (x2 + 9 x1^(5/3))^(7/5):\
      \ eps = 1, 5/3, 7/3.\n    gains.g: [9.0, 15.0]\n    gains.theta: 0.6666666666666666\
      \   # Theta = 2/3\nrun:\n  ros__parameters:\n    duration_s: 10.0          \
      \   # the paper's figures span 10 s\n"
    dz_servo.recorder: "bag: bags/reference/delay_example_1\ntopics:\n  /clock:\n\
      \    type: rosgraph_msgs/msg/Clock\n    received: 3918\n    sequence_gaps: 0\n\
      \    stamp_gaps: 0\n    duplicates: 0\n    resets: 0\n    publishers: 1\n  /controller/analysis:\n\
      \    type: sensor_msgs/msg/JointState\n    received: 4000\n    sequence_gaps:\
      \ 0\n    stamp_gaps: 0\n    duplicates: 0\n    resets: 0\n    publishers: 1\n\
      \  /diagnostics:\n    type: diagnostic_msgs/msg/DiagnosticArray\n    received:\
      \ 2\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates: 0\n    resets:\
      \ 0\n    publishers: 2\n  /drive/command:\n    type: sensor_msgs/msg/JointState\n\
      \    received: 4000\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 1\n  /joint_states:\n    type: sensor_msgs/msg/JointState\n\
      \    received: 4001\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 1\n  /parameter_events:\n    type: rcl_interfaces/msg/ParameterEvent\n\
      \    received: 54\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 4\nnot_discovered: []\nsequence_gaps: 0\n\
      stamp_gaps: 0\n"
  ros_distro: jazzy
