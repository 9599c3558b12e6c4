rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1696190238
  starting_time:
    nanoseconds_since_epoch: 1797063625119246315
  message_count: 15962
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
    message_count: 78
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
    message_count: 3881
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
  - pmsm_0.mcap
  files:
  - path: pmsm_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797063625119246315
    duration:
      nanoseconds: 1696190238
    message_count: 15962
  custom_data:
    dz_servo.recorder_parameters: 'bag_name: pmsm

      chunk_interval_s: 0.5

      chunk_size: 1048576

      compression: zstd

      drain_max: 256

      duration_s: 0.0

      output_dir: bags/reference

      param_files:

      - /tmp/dz-run-sy2cdxel/run_params.yaml

      - /work/main/config/pmsm.yaml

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
    dz_servo.params.run_params.yaml: "plant:\n  ros__parameters:\n    model: pmsm\n\
      \    rate_hz: 2000.0\n    clock_mode: lockstep\n    substeps: 1\n    command_timeout_s:\
      \ 0.05\n    lockstep_timeout_s: 5.0\n    joint_prefix: ''\n    duration_s: 2.0\n\
      \    wait_for_commander: true\n    min_subscribers: 1\n    realtime_priority:\
      \ 50\n    deadzone.m_p: 36.65\n    deadzone.b_p: 0.082\n    deadzone.m_n: 38.54\n\
      \    deadzone.b_n: -0.063\n    deadzone.m_p_amp: 0.0\n    deadzone.b_p_amp:\
      \ 0.0\n    deadzone.m_n_amp: 0.0\n    deadzone.b_n_amp: 0.0\n    deadzone.omega:\
      \ 1.0\n    deadzone.phase: 0.0\n    initial_state:\n    - 0.0\n    - 0.0\n \
      \   physics.inertia: 0.045\n    physics.damping: 2.16\n    physics.friction_enabled:\
      \ true\n    physics.coulomb_friction: 0.2\n    physics.static_friction: 0.3\n\
      \    physics.stribeck_velocity: 0.05\n    physics.friction_smoothing_velocity:\
      \ 0.01\n    physics.cogging_enabled: true\n    physics.cogging_amplitude: 0.03\n\
      \    physics.cogging_periods: 36.0\n    physics.disturbance_enabled: true\n\
      \    physics.disturbance_offset: 0.02\n    physics.disturbance_amplitude: 0.05\n\
      \    physics.disturbance_frequency_hz: 0.5\n    sensors.dac_min_v: -10.0\n \
      \   sensors.dac_max_v: 10.0\n    sensors.dac_bits: 16\n    sensors.encoder_counts_per_rev:\
      \ 8388608\n    sensors.linear_quantum_m: 1.0e-06\n    sensors.torque_noise_std:\
      \ 0.02\n    sensors.seed: 0\ncontroller:\n  ros__parameters:\n    controller:\
      \ afrc\n    inverse: smooth\n    k_dz: 100.0\n    model: pmsm\n    regulated_joint:\
      \ 0\n    command_timeout_s: 0.5\n    realtime_priority: 0\n    busy_poll_s:\
      \ 0.002\n    deadzone.m_p: 36.65\n    deadzone.b_p: 0.082\n    deadzone.m_n:\
      \ 38.54\n    deadzone.b_n: -0.063\n    reference.kind: multisine\n    reference.offset:\
      \ 0.27\n    reference.amplitudes:\n    - 0.1\n    - 0.09\n    - 0.08\n    reference.frequencies:\n\
      \    - 2.5132741228718345\n    - 3.141592653589793\n    - 3.7699111843077517\n\
      \    reference.phases:\n    - -1.5707963267948966\n    - -1.5707963267948966\n\
      \    - -1.5707963267948966\n    gains.k_z: 1000.0\n    gains.k_a: 0.5\n    gains.gamma:\n\
      \    - 0.1\n    - 3.5\n    - 0.2\n    gains.theta_min:\n    - 0.02\n    - 1.0\n\
      \    - -0.1\n    gains.theta_max:\n    - 0.06\n    - 3.0\n    - 0.1\n    gains.theta_0:\n\
      \    - 0.04\n    - 1.5\n    - 0.0\n    gains.beta_f: 0.5\n    gains.k_f: 5.0\n\
      \    gains.gamma_f: 1.0\n    gains.lambda_0: 1.5\n    gains.eps: 1.0\n    gains.b_d:\
      \ 0.5\n    gains.effort_limit: 0.0\n    gains.robust_gain_limit: 40.0\n"
    dz_servo.params.pmsm.yaml: "# Scenario: direct-drive PMSM servo of paper 002 (Wang\
      \ & Wang, IJCAS 2016), SPEC section 2.\n# One section per node; pass the whole\
      \ file with --ros-args --params-file config/pmsm.yaml.\nplant:\n  ros__parameters:\n\
      \    model: pmsm\n    rate_hz: 2000.0              # fs = 2 kHz, the rig's control\
      \ loop (paper 002 section 4.1)\n    clock_mode: lockstep         # reproducible\
      \ default; dz-run --clock-mode realtime for wall clock\n    substeps: 1    \
      \              # RK4 at 0.5 ms is accurate here (friction tanh slope ~670 1/s)\n\
      \    command_timeout_s: 0.05      # realtime watchdog: torque-off after 100\
      \ missed samples\n    lockstep_timeout_s: 5.0      # lockstep: a state unanswered\
      \ this long is an error, not a hang\n    joint_prefix: ''\n    duration_s: 0.0\
      \              # run until shut down; dz-run stops the run at run.duration_s\n\
      \    wait_for_commander: true   # realtime: tick only once a controller is connected\n\
      \    min_subscribers: 1        # dz-run sets 2 when it records (controller +\
      \ recorder)\n    realtime_priority: 50      # realtime executable: SCHED_FIFO\
      \ (0 = normal), see dz_plant/rt.py\n    # True dead-zone of the amplifier input:\
      \ paper 002 section 4.2 identified values.\n    deadzone.m_p: 36.65        \
      \  # N m/V\n    deadzone.b_p: 0.082          # V\n    deadzone.m_n: 38.54  \
      \        # N m/V\n    deadzone.b_n: -0.063         # V\n    deadzone.m_p_amp:\
      \ 0.0        # no time variation on the PMSM\n    deadzone.b_p_amp: 0.0\n  \
      \  deadzone.m_n_amp: 0.0\n    deadzone.b_n_amp: 0.0\n    deadzone.omega: 1.0\
      \          # rad/s (unused while all amplitudes are 0)\n    deadzone.phase:\
      \ 0.0          # rad\n    initial_state: [0.0, 0.0]    # theta (rad), omega\
      \ (rad/s): at rest at x_d(0) = 0\n    physics.inertia: 0.045       # J (kg m^2),\
      \ paper 002 section 4.2\n    physics.damping: 2.16        # B (N m s/rad), paper\
      \ 002 section 4.2\n    # T_un and T_d: the paper gives no values; ours are documented\
      \ in dz_plant/models/pmsm.py.\n    physics.friction_enabled: true\n    physics.coulomb_friction:\
      \ 0.2          # N m\n    physics.static_friction: 0.3           # N m\n   \
      \ physics.stribeck_velocity: 0.05        # rad/s\n    physics.friction_smoothing_velocity:\
      \ 0.01  # rad/s, keeps the ODE non-stiff at 2 kHz\n    physics.cogging_enabled:\
      \ true\n    physics.cogging_amplitude: 0.03        # N m\n    physics.cogging_periods:\
      \ 36.0          # per revolution\n    physics.disturbance_enabled: true\n  \
      \  physics.disturbance_offset: 0.02       # N m\n    physics.disturbance_amplitude:\
      \ 0.05    # N m\n    physics.disturbance_frequency_hz: 0.5  # Hz\n    # Rig\
      \ sensors: PCI-1716 16-bit +-10 V DAC, ECN 113 + IK220 encoder (2^23 counts/rev),\n\
      \    # AKC-17 torque sensor noise (used by identification).\n    sensors.dac_min_v:\
      \ -10.0\n    sensors.dac_max_v: 10.0\n    sensors.dac_bits: 16\n    sensors.encoder_counts_per_rev:\
      \ 8388608\n    sensors.linear_quantum_m: 1.0e-06\n    sensors.torque_noise_std:\
      \ 0.02         # N m\n    sensors.seed: 0\ncontroller:\n  ros__parameters:\n\
      \    # Paper 002 AFRC + smooth inverse (C4). C1-C4 differ only in `controller`\
      \ and `inverse`:\n    # C1 afrc+none, C2 afrc+nonsmooth, C3 arc+smooth, C4 afrc+smooth\
      \ (dz-run reproduce).\n    controller: afrc\n    inverse: smooth\n    # k_dz:\
      \ the paper gives none. 100 1/(N m) keeps the smooth inverse's compensation\
      \ error\n    # B_u = max|DZ(SI(u)) - u| at 0.14 N m (at u = 0.14 N m), under\
      \ a third of the uncertainty\n    # bound gains.b_d it is part of (eq. 27);\
      \ k_dz = 10 gives 0.43 N m, 1000 gives 0.04 N m but\n    # a 0.01 N m transition,\
      \ below the effort noise: a non-smooth inverse in all but name.\n    k_dz: 100.0\n\
      \    model: pmsm\n    regulated_joint: 0\n    command_timeout_s: 0.5\n    realtime_priority:\
      \ 0       # executable: normal scheduling: it busy-polls (busy_poll_s), and\
      \ a\n                               # FIFO busy-poller starves the recorder\
      \ on 2 cores (measured)\n    busy_poll_s: 0.002        # executable: poll between\
      \ 2 kHz states (one core) for latency\n    # Inverse estimates = the identified\
      \ values (paper 002 section 4.2), equal to the plant truth.\n    deadzone.m_p:\
      \ 36.65          # N m/V\n    deadzone.b_p: 0.082          # V\n    deadzone.m_n:\
      \ 38.54          # N m/V\n    deadzone.b_n: -0.063         # V\n    # x_d =\
      \ 0.27 + 0.1 sin(0.8 pi t - pi/2) + 0.09 sin(pi t - pi/2) + 0.08 sin(1.2 pi\
      \ t - pi/2)\n    reference.kind: multisine\n    reference.offset: 0.27     \
      \                                                   # rad\n    reference.amplitudes:\
      \ [0.1, 0.09, 0.08]                                       # rad\n    reference.frequencies:\
      \ [2.5132741228718345, 3.141592653589793, 3.7699111843077517]  # rad/s\n   \
      \ reference.phases: [-1.5707963267948966, -1.5707963267948966, -1.5707963267948966]\
      \  # rad\n    # Printed values of paper 002 section 4.3, eqs. 43-46.\n    gains.k_z:\
      \ 1000.0            # 1/s\n    gains.k_a: 0.5               # N m s/rad\n  \
      \  gains.gamma: [0.1, 3.5, 0.2]\n    gains.theta_min: [0.02, 1.0, -0.1]   #\
      \ erratum: the paper prints the third bounds swapped\n    gains.theta_max: [0.06,\
      \ 3.0, 0.1]\n    gains.theta_0: [0.04, 1.5, 0.0]\n    gains.beta_f: 0.5\n  \
      \  gains.k_f: 5.0\n    gains.gamma_f: 1.0\n    gains.lambda_0: 1.5         \
      \ # also lambda_hat(0): the paper gives no initial value\n    gains.eps: 1.0\
      \               # N m; the paper writes u_r = -0.25 h_r^2 z\n    gains.b_d:\
      \ 0.5               # N m; not printed: friction 0.3 + cogging 0.03 + T_d 0.07\
      \ + margin\n    gains.effort_limit: 0.0      # N m, off: the paper has none;\
      \ the +-10 V DAC saturates anyway\n    # Not in the paper; needed for stability\
      \ at 2 kHz. Printed law = 0.0 (no cap): it diverges\n    # within 0.2 s here,\
      \ since h_r^2 grows with (k_z e')^2 and pushes the gain past the discrete\n\
      \    # limit (~76 N m s/rad for theta_hat_1 = 0.06). 40 keeps half of it as\
      \ margin.\n    gains.robust_gain_limit: 40.0  # N m s/rad; printed gains: --set\
      \ gains.robust_gain_limit=0.0\nrun:\n  ros__parameters:\n    duration_s: 10.0\
      \             # s of sim time per run (the paper's figures show ~10 s)\nidentify:\n\
      \  ros__parameters:\n    # Blocked-rotor staircase of paper 002 section 4.2\
      \ (the paper gives no sweep settings).\n    # Levels are k * step_v within [v_min,\
      \ v_max], up then down, `repeats` times: 61 levels,\n    # 243 steps, 17.18\
      \ s of sim time with these values. The band is 0.145 V wide, so +-0.3 V\n  \
      \  # gives 22/24 levels on the active branches (torque up to 7.7/8.9 N m, rotor\
      \ blocked).\n    sweep.v_min: -0.3            # V\n    sweep.v_max: 0.3    \
      \         # V\n    # 32 LSB of the 16-bit +-10 V DAC (10/1024 V): every level\
      \ is an exact DAC code, so the\n    # fit sees the voltage the amplifier got\
      \ (a 10 mV step would be off by up to 0.15 mV).\n    sweep.step_v: 0.009765625\
      \    # V\n    # The simulated amplifier has no current-loop lag; 20 ms covers\
      \ a realtime loop's transport\n    # delay (40 samples) with margin. The averaged\
      \ 50 ms (100 samples) bring the 0.02 N m\n    # sensor noise to 2 mN m per step.\n\
      \    sweep.settle_s: 0.02         # s, discarded at the start of each step\n\
      \    sweep.hold_s: 0.05           # s, averaged\n    sweep.repeats: 2      \
      \       # up-down cycles\n    sweep.zero_s: 0.05           # s of 0 V before\
      \ and after, so the rotor is released at rest\n    output: ''              \
      \     # '' = log only; dz-identify --output PATH writes the file\n    controller_node:\
      \ controller  # section written to the output file\n    joint: ''          \
      \          # '' = the plant's only joint (pmsm: motor)\n    lock_service: plant/lock_rotor\n\
      \    service_timeout_s: 10.0      # s\n    state_timeout_s: 5.0         # s\n\
      \    confidence: 0.95             # asymptotic covariance, Student-t\n    min_branch_points:\
      \ 3         # distinct levels beyond each breakpoint\n    outlier_threshold:\
      \ 4.0       # robust (MAD) sigmas; points beyond are trimmed\n"
    dz_servo.recorder: "bag: bags/reference/pmsm\ntopics:\n  /clock:\n    type: rosgraph_msgs/msg/Clock\n\
      \    received: 3881\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 1\n  /controller/analysis:\n    type: sensor_msgs/msg/JointState\n\
      \    received: 4000\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 1\n  /diagnostics:\n    type: diagnostic_msgs/msg/DiagnosticArray\n\
      \    received: 2\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates: 0\n\
      \    resets: 0\n    publishers: 2\n  /drive/command:\n    type: sensor_msgs/msg/JointState\n\
      \    received: 4000\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 1\n  /joint_states:\n    type: sensor_msgs/msg/JointState\n\
      \    received: 4001\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 1\n  /parameter_events:\n    type: rcl_interfaces/msg/ParameterEvent\n\
      \    received: 78\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 4\nnot_discovered: []\nsequence_gaps: 0\n\
      stamp_gaps: 0\n"
  ros_distro: jazzy
