rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1732777840
  starting_time:
    nanoseconds_since_epoch: 1797063629784638109
  message_count: 16057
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
    message_count: 62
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
    message_count: 3992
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
  - furuta_0.mcap
  files:
  - path: furuta_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797063629784638109
    duration:
      nanoseconds: 1732777840
    message_count: 16057
  custom_data:
    dz_servo.recorder_parameters: 'bag_name: furuta

      chunk_interval_s: 0.5

      chunk_size: 1048576

      compression: zstd

      drain_max: 256

      duration_s: 0.0

      output_dir: bags/reference

      param_files:

      - /tmp/dz-run-gj0y9i5f/run_params.yaml

      - /work/main/config/furuta.yaml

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
    dz_servo.params.run_params.yaml: "plant:\n  ros__parameters:\n    model: furuta\n\
      \    rate_hz: 2000.0\n    clock_mode: lockstep\n    substeps: 1\n    command_timeout_s:\
      \ 0.05\n    lockstep_timeout_s: 5.0\n    joint_prefix: ''\n    duration_s: 2.0\n\
      \    wait_for_commander: true\n    min_subscribers: 1\n    realtime_priority:\
      \ 50\n    deadzone.m_p: 5.0\n    deadzone.b_p: 0.1\n    deadzone.m_n: 4.5\n\
      \    deadzone.b_n: -0.08\n    deadzone.m_p_amp: 0.0\n    deadzone.b_p_amp: 0.0\n\
      \    deadzone.m_n_amp: 0.0\n    deadzone.b_n_amp: 0.0\n    deadzone.omega: 1.0\n\
      \    deadzone.phase: 0.0\n    initial_state:\n    - 0.0\n    - 0.1\n    - 0.0\n\
      \    - 0.0\n    physics.arm_inertia: 0.5\n    physics.pendulum_inertia: 0.5\n\
      \    physics.pendulum_mass: 0.24\n    physics.arm_mass: 0.34\n    physics.arm_length:\
      \ 0.293\n    physics.pendulum_length: 0.28\n    physics.gravity: 9.81\n    physics.arm_damping:\
      \ 0.0\n    physics.pendulum_damping: 0.0\n    sensors.dac_min_v: -10.0\n   \
      \ sensors.dac_max_v: 10.0\n    sensors.dac_bits: 16\n    sensors.encoder_counts_per_rev:\
      \ 8388608\n    sensors.linear_quantum_m: 1.0e-06\n    sensors.torque_noise_std:\
      \ 0.02\n    sensors.seed: 0\ncontroller:\n  ros__parameters:\n    controller:\
      \ pddz\n    inverse: nonsmooth\n    k_dz: 100.0\n    model: furuta\n    regulated_joint:\
      \ 1\n    command_timeout_s: 0.5\n    realtime_priority: 0\n    busy_poll_s:\
      \ 0.002\n    deadzone.m_p: 5.0\n    deadzone.b_p: 0.1\n    deadzone.m_n: 4.5\n\
      \    deadzone.b_n: -0.08\n    reference.kind: setpoint\n    reference.offset:\
      \ 0.0\n    reference.amplitudes:\n    - 0.1\n    - 0.09\n    - 0.08\n    reference.frequencies:\n\
      \    - 2.5132741228718345\n    - 3.141592653589793\n    - 3.7699111843077517\n\
      \    reference.phases:\n    - -1.5707963267948966\n    - -1.5707963267948966\n\
      \    - -1.5707963267948966\n    gains.k_p: 200.0\n    gains.k_d: 20.0\n    gains.k_sign:\
      \ 0.01\n"
    dz_servo.params.furuta.yaml: "# Scenario: Furuta pendulum of paper 000 (Rubio\
      \ et al. 2013, section 5.2, Example 2),\n# SPEC section 3.\n# One section per\
      \ node; pass the whole file with --ros-args --params-file config/furuta.yaml.\n\
      #\n# The paper gives no dead-zone, initial state, set point, sample rate or\
      \ integrator; the choices\n# below are ours and each is explained next to its\
      \ value. Sign convention of the pendulum angle:\n# positive opposite to the\
      \ actuated coordinate (m12 = -(...) cos theta), see\n# dz_plant/models/pendulum.py;\
      \ in it the printed gains stabilize the upright pendulum.\nplant:\n  ros__parameters:\n\
      \    model: furuta\n    rate_hz: 2000.0              # not in the paper; the\
      \ rig rate of paper 002 (same drive stack)\n    clock_mode: lockstep       \
      \  # reproducible default; dz-run --clock-mode realtime for wall clock\n   \
      \ substeps: 1                  # RK4 at 0.5 ms resolves closed-loop poles of\
      \ a few rad/s\n    command_timeout_s: 0.05      # realtime watchdog: torque-off\
      \ after 100 missed samples\n    lockstep_timeout_s: 5.0      # lockstep: a state\
      \ unanswered this long is an error, not a hang\n    joint_prefix: ''\n    duration_s:\
      \ 0.0              # run until shut down; dz-run stops the run at run.duration_s\n\
      \    wait_for_commander: true   # realtime: tick only once a controller is connected\n\
      \    min_subscribers: 1        # dz-run sets 2 when it records (controller +\
      \ recorder)\n    realtime_priority: 50      # realtime executable: SCHED_FIFO\
      \ (0 = normal), see dz_plant/rt.py\n    # True dead-zone of the amplifier (not\
      \ in the paper). v stays a voltage: an amplifier gain of\n    # about 5 N m/V\
      \ maps the +-10 V DAC to +-50 N m, covering the printed gains' largest demand\n\
      \    # (PD: K_p * 0.1 rad = 40 N m at t = 0, i.e. v = -9 V), so the rig's DAC\
      \ limits are kept and\n    # nothing saturates. Asymmetric like the PMSM's (m_n/m_p\
      \ and b_n/b_p differ by ~10-20 %); the\n    # band b_p - b_n = 0.18 V hides\
      \ up to m_p b_p = 0.5 N m, the P action of 2.5 mrad at K_p = 200:\n    # small\
      \ against the 0.1 rad transient but the whole story near the upright equilibrium.\n\
      \    deadzone.m_p: 5.0            # N m/V\n    deadzone.b_p: 0.1           \
      \ # V\n    deadzone.m_n: 4.5            # N m/V\n    deadzone.b_n: -0.08   \
      \       # V\n    deadzone.m_p_amp: 0.0        # static dead-zone, as in paper\
      \ 000\n    deadzone.b_p_amp: 0.0\n    deadzone.m_n_amp: 0.0\n    deadzone.b_n_amp:\
      \ 0.0\n    deadzone.omega: 1.0          # rad/s (unused while all amplitudes\
      \ are 0)\n    deadzone.phase: 0.0          # rad\n    # theta0 (rad), theta1\
      \ (rad) and their rates. At rest, pendulum tilted 0.1 rad:\n    # the paper's\
      \ Figs. 6b/7 (11b/12) show the angle error starting near 0.1 rad and staying\
      \ in\n    # -0.1..0.15 rad.\n    # The law does not feed back x11, which drifts\
      \ (~ -10 m cart, -14 rad arm in 10 s; the\n    # paper's Figs. 6a/11a show +10..15,\
      \ the sign flip being our mirrored angle axis).\n    initial_state: [0.0, 0.1,\
      \ 0.0, 0.0]\n    # Paper 000 section 5.2, Example 2 values.\n    physics.arm_inertia:\
      \ 0.5                # I0 (kg m^2)\n    physics.pendulum_inertia: 0.5      \
      \     # J1 (kg m^2)\n    physics.pendulum_mass: 0.24             # m1 (kg)\n\
      \    physics.arm_mass: 0.34                  # m2 (kg); not in the printed M\
      \ (part of I0): unused\n    physics.arm_length: 0.293               # L0 (m)\n\
      \    physics.pendulum_length: 0.28           # l1 (m)\n    physics.gravity:\
      \ 9.81                   # g (m/s^2)\n    physics.arm_damping: 0.0         \
      \       # N m s/rad; the paper models no friction\n    physics.pendulum_damping:\
      \ 0.0           # N m s/rad; the paper models no friction\n    # The rig's sensors\
      \ (paper 002): 16-bit +-10 V DAC, 2^23 counts/rev encoders, 1 um linear\n  \
      \  # encoder for a prismatic joint; velocity by differencing. Noise on the effort\
      \ reading only\n    # (the controllers do not read it).\n    sensors.dac_min_v:\
      \ -10.0\n    sensors.dac_max_v: 10.0\n    sensors.dac_bits: 16\n    sensors.encoder_counts_per_rev:\
      \ 8388608\n    sensors.linear_quantum_m: 1.0e-06\n    sensors.torque_noise_std:\
      \ 0.02         # N m\n    sensors.seed: 0\ncontroller:\n  ros__parameters:\n\
      \    controller: pddz             # paper 000 eqs. 17-18; the baseline is pd_gravity,\
      \ inverse none,\n                                 # gains.k_p 400, gains.k_d\
      \ 20 (drop gains.k_sign)\n    inverse: nonsmooth           # eq. 17\n    k_dz:\
      \ 100.0                  # 1/N m; only used by the smooth inverse\n    model:\
      \ furuta           # nominal model for n_hat_1 = n_1 (Lemma 2), exact parameters\n\
      \    regulated_joint: 1           # the pendulum angle x12 (arm (rad), pendulum\
      \ (rad))\n    command_timeout_s: 0.5\n    realtime_priority: 0       # executable:\
      \ normal scheduling: it busy-polls (busy_poll_s), and a\n                  \
      \             # FIFO busy-poller starves the recorder on 2 cores (measured)\n\
      \    busy_poll_s: 0.002        # executable: poll between 2 kHz states (one\
      \ core) for latency\n    # Dead-zone estimates of the inverse: exact, as the\
      \ paper assumes (\"defined as in (2)\").\n    deadzone.m_p: 5.0            #\
      \ N m/V\n    deadzone.b_p: 0.1            # V\n    deadzone.m_n: 4.5       \
      \     # N m/V\n    deadzone.b_n: -0.08          # V\n    reference.kind: setpoint\
      \     # regulation, x_d2 = 0 (paper 000 section 4, Remark 4)\n    reference.offset:\
      \ 0.0        # rad: the upright pendulum (Figs. 6b/11b \"Desired\")\n    # Unused\
      \ by a set point; kept so every declared parameter is listed.\n    reference.amplitudes:\
      \ [0.1, 0.09, 0.08]\n    reference.frequencies: [2.5132741228718345, 3.141592653589793,\
      \ 3.7699111843077517]\n    reference.phases: [-1.5707963267948966, -1.5707963267948966,\
      \ -1.5707963267948966]\n    gains.k_p: 200.0             # N m/rad, paper 000\
      \ section 5\n    gains.k_d: 20.0              # N m s/rad\n    gains.k_sign:\
      \ 0.01           # N m: K >= bound of n_hat_1 - n_1 (0 with the exact model)\n\
      run:\n  ros__parameters:\n    duration_s: 10.0             # the paper's figures\
      \ and RMSE horizon T = 10 s\n"
    dz_servo.recorder: "bag: bags/reference/furuta\ntopics:\n  /clock:\n    type:\
      \ rosgraph_msgs/msg/Clock\n    received: 3992\n    sequence_gaps: 0\n    stamp_gaps:\
      \ 0\n    duplicates: 0\n    resets: 0\n    publishers: 1\n  /controller/analysis:\n\
      \    type: sensor_msgs/msg/JointState\n    received: 4000\n    sequence_gaps:\
      \ 0\n    stamp_gaps: 0\n    duplicates: 0\n    resets: 0\n    publishers: 1\n\
      \  /diagnostics:\n    type: diagnostic_msgs/msg/DiagnosticArray\n    received:\
      \ 2\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates: 0\n    resets:\
      \ 0\n    publishers: 2\n  /drive/command:\n    type: sensor_msgs/msg/JointState\n\
      \    received: 4000\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 1\n  /joint_states:\n    type: sensor_msgs/msg/JointState\n\
      \    received: 4001\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 1\n  /parameter_events:\n    type: rcl_interfaces/msg/ParameterEvent\n\
      \    received: 62\n    sequence_gaps: 0\n    stamp_gaps: 0\n    duplicates:\
      \ 0\n    resets: 0\n    publishers: 4\nnot_discovered: []\nsequence_gaps: 0\n\
      stamp_gaps: 0\n"
  ros_distro: jazzy
