rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1771557475
  starting_time:
    nanoseconds_since_epoch: 1797063634520911703
  message_count: 15981
  topics_with_message_count:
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
    message_count: 3924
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
  - delay_example_2_0.mcap
  files:
  - path: delay_example_2_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797063634520911703
    duration:
      nanoseconds: 1771557475
    message_count: 15981
  custom_data:
    dz_servo.recorder_parameters: 'bag_name: delay_example_2

      chunk_interval_s: 0.5

      chunk_size: 1048576

      compression: zstd

      drain_max: 256

      duration_s: 0.0

      output_dir: bags/reference

      param_files:

      - /tmp/dz-run-fhmodujk/run_params.yaml

      - /work/main/config/delay_example_2.yaml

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
    dz_servo.params.run_params.yaml: "plant:\n  ros__parameters:\n    model: delay_example_2\n\
      \    rate_hz: 2000.0\n    clock_mode: lockstep\n    substeps: 1\n    command_timeout_s:\
      \ 0.05\n    lockstep_timeout_s: 5.0\n    duration_s: 2.0\n    wait_for_commander:\
      \ true\n    min_subscribers: 1\n    realtime_priority: 50\n    joint_prefix:\
      \ ''\n    deadzone.m_p: 1.0\n    deadzone.b_p: 0.5\n    deadzone.m_n: 1.0\n\
      \    deadzone.b_n: -0.5\n    deadzone.m_p_amp: 0.0\n    deadzone.b_p_amp: 1.0\n\
      \    deadzone.m_n_amp: 0.0\n    deadzone.b_n_amp: 1.0\n    deadzone.omega: 1.0\n\
      \    deadzone.phase: 0.0\n    initial_state:\n    - 1.0\n    - 0.5\n    - -0.5\n\
      \    - 0.0\n    physics.delay_s: 0.5\n    physics.odd_even_powers: false\n \
      \   sensors.dac_min_v: -500.0\n    sensors.dac_max_v: 500.0\n    sensors.dac_bits:\
      \ 16\n    sensors.encoder_counts_per_rev: 8388608\n    sensors.linear_quantum_m:\
      \ 1.0e-06\n    sensors.torque_noise_std: 0.0\n    sensors.seed: 0\ncontroller:\n\
      \  ros__parameters:\n    controller: backstepping\n    inverse: nonsmooth\n\
      \    k_dz: 100.0\n    model: delay_example_2\n    regulated_joint: 0\n    command_timeout_s:\
      \ 0.5\n    realtime_priority: 0\n    busy_poll_s: 0.002\n    deadzone.m_p: 1.0\n\
      \    deadzone.b_p: 1.5\n    deadzone.m_n: 1.0\n    deadzone.b_n: -1.5\n    reference.kind:\
      \ setpoint\n    reference.offset: 0.0\n    reference.amplitudes:\n    - 0.1\n\
      \    - 0.09\n    - 0.08\n    reference.frequencies:\n    - 2.5132741228718345\n\
      \    - 3.141592653589793\n    - 3.7699111843077517\n    reference.phases:\n\
      \    - -1.5707963267948966\n    - -1.5707963267948966\n    - -1.5707963267948966\n\
      \    gains.g:\n    - 6.0\n    - 10.0\n    - 15.0\n    gains.theta: 0.0\n"
    dz_servo.params.delay_example_2.yaml: "# Scenario: paper 001, example 2 (eq. 40),\
      \ SPEC section 4. Third-order time-delay plant with an\n# unmeasured state eta,\
      \ a dead-zone whose band moves through zero, and the backstepping robust\n#\
      \ stabilizer with bound-based overcompensation (eq. 41). Everything is dimensionless.\n\
      # Pass the whole file with --ros-args --params-file config/delay_example_2.yaml.\n\
      plant:\n  ros__parameters:\n    model: delay_example_2\n    rate_hz: 2000.0\
      \              # at 10 kHz the run differs by < 0.03 (of a 12.6 peak)\n    clock_mode:\
      \ lockstep         # reproducible default\n    # RK4 at 0.5 ms: substeps 4 changes\
      \ the run by < 2e-5 before the relay-like overcompensation\n    # starts switching\
      \ (then by one switching sample, <= 2 dt = 1e-3): x1^(1/3) is not Lipschitz\n\
      \    # at 0, so the error does not shrink like h^4 there.\n    substeps: 1\n\
      \    command_timeout_s: 0.05\n    lockstep_timeout_s: 5.0\n    duration_s: 0.0\
      \              # run until shut down; dz-run stops the run at run.duration_s\n\
      \    wait_for_commander: true   # realtime: tick only once a controller is connected\n\
      \    min_subscribers: 1        # dz-run sets 2 when it records (controller +\
      \ recorder)\n    realtime_priority: 50      # realtime executable: SCHED_FIFO\
      \ (0 = normal), see dz_plant/rt.py\n    joint_prefix: ''\n    # True dead-zone:\
      \ m = 1, b_r(t) = 0.5 + sin t, b_l(t) = 0.5 - sin t (the band moves and\n  \
      \  # stays 1 wide, b_r < 0 for part of the period). b_p = b_r, b_n = -b_l =\
      \ -0.5 + sin t.\n    deadzone.m_p: 1.0\n    deadzone.b_p: 0.5\n    deadzone.m_n:\
      \ 1.0\n    deadzone.b_n: -0.5\n    deadzone.m_p_amp: 0.0\n    deadzone.b_p_amp:\
      \ 1.0        # + sin t on b_r\n    deadzone.m_n_amp: 0.0\n    deadzone.b_n_amp:\
      \ 1.0        # b_l = 0.5 - sin t, so b_n = -b_l moves by + sin t\n    deadzone.omega:\
      \ 1.0          # rad/s\n    deadzone.phase: 0.0          # rad\n    initial_state:\
      \ [1.0, 0.5, -0.5, 0.0]   # eta(0), x1(0), x2(0), x3(0), paper 001 section 4\n\
      \    physics.delay_s: 0.5                   # tau (s), eq. 40; constant initial\
      \ history\n    # x2^(2/3)(t - 0.5) on the real branch |x2|^(2/3) (see dz_plant/models/delay.py);\
      \ true gives\n    # the SPEC's sign(x2)|x2|^(2/3) (that run also converges:\
      \ final |x| = 3.3e-4).\n    physics.odd_even_powers: false\n    # The paper\
      \ has no DAC. alpha_3(0) = -15 (0 + 10 (-0.5 + 3)) = -375, so the command peaks\
      \ at\n    # |v| = 376.5; +-500 leaves 33 % margin with an LSB of 0.015 at 16\
      \ bits. With the rig's\n    # +-10 the loop saturates for long and diverges\
      \ (|x| > 2000 at 10 s): it needs the range.\n    sensors.dac_min_v: -500.0\n\
      \    sensors.dac_max_v: 500.0\n    sensors.dac_bits: 16\n    # x1..x3 are joints\
      \ of kind 'state': not quantized by the encoder.\n    sensors.encoder_counts_per_rev:\
      \ 8388608\n    sensors.linear_quantum_m: 1.0e-06\n    sensors.torque_noise_std:\
      \ 0.0   # no torque sensor in paper 001\n    sensors.seed: 0\ncontroller:\n\
      \  ros__parameters:\n    controller: backstepping\n    # Eq. 41: v = alpha_3\
      \ + b_r_max (alpha_3 > 0), 0, alpha_3 - b_l_max (alpha_3 < 0) with\n    # m_min\
      \ = 1: the non-smooth inverse with the estimates set to the Assumption 2 bounds.\n\
      \    inverse: nonsmooth\n    k_dz: 100.0                  # unused (smooth inverse\
      \ only)\n    model: delay_example_2       # nominal model: fixes the order n\
      \ = 3 the gains must have\n    regulated_joint: 0           # x1\n    command_timeout_s:\
      \ 0.5\n    realtime_priority: 0       # executable: normal scheduling: it busy-polls\
      \ (busy_poll_s), and a\n                               # FIFO busy-poller starves\
      \ the recorder on 2 cores (measured)\n    busy_poll_s: 0.002        # executable:\
      \ poll between 2 kHz states (one core) for latency\n    deadzone.m_p: 1.0  \
      \          # m_min\n    deadzone.b_p: 1.5            # b_r_max = sup(0.5 + sin\
      \ t), the paper's bar b_r = 1.5\n    deadzone.m_n: 1.0            # m_min\n\
      \    deadzone.b_n: -1.5           # -b_l_max, bar b_l = 1.5\n    reference.kind:\
      \ setpoint     # stabilization of the origin\n    reference.offset: 0.0\n  \
      \  # Unused with a set point; kept non-empty because ROS cannot type an empty\
      \ list parameter.\n    reference.amplitudes: [0.1, 0.09, 0.08]\n    reference.frequencies:\
      \ [2.5132741228718345, 3.141592653589793, 3.7699111843077517]\n    reference.phases:\
      \ [-1.5707963267948966, -1.5707963267948966, -1.5707963267948966]\n    # alpha_1\
      \ = -6 x1, alpha_2 = -10 (x2 + 6 x1), alpha_3 = -15 (x3 + 10 (x2 + 6 x1)):\n\
      \    # Theta = 0, eps_1 = eps_2 = eps_3 = eps_4 = 1 (all powers 1).\n    gains.g:\
      \ [6.0, 10.0, 15.0]\n    gains.theta: 0.0\nrun:\n  ros__parameters:\n    duration_s:\
      \ 10.0             # the paper's figures span 10 s\n"
    dz_servo.recorder: "bag: bags/reference/delay_example_2\ntopics:\n  /clock:\n\
      \    type: rosgraph_msgs/msg/Clock\n    received: 3924\n    sequence_gaps: 0\n\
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
