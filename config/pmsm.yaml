# Scenario: direct-drive PMSM servo of paper 002 (Wang & Wang, IJCAS 2016), SPEC section 2.
# One section per node; pass the whole file with --ros-args --params-file config/pmsm.yaml.
plant:
  ros__parameters:
    model: pmsm
    rate_hz: 2000.0              # fs = 2 kHz, the rig's control loop (paper 002 section 4.1)
    clock_mode: lockstep         # reproducible default; dz-run --clock-mode realtime for wall clock
    substeps: 1                  # RK4 at 0.5 ms is accurate here (friction tanh slope ~670 1/s)
    command_timeout_s: 0.05      # realtime watchdog: torque-off after 100 missed samples
    lockstep_timeout_s: 5.0      # lockstep: a state unanswered this long is an error, not a hang
    joint_prefix: ''
    duration_s: 0.0              # run until shut down; dz-run stops the run at run.duration_s
    # True dead-zone of the amplifier input: paper 002 section 4.2 identified values.
    deadzone.m_p: 36.65          # N m/V
    deadzone.b_p: 0.082          # V
    deadzone.m_n: 38.54          # N m/V
    deadzone.b_n: -0.063         # V
    deadzone.m_p_amp: 0.0        # no time variation on the PMSM
    deadzone.b_p_amp: 0.0
    deadzone.m_n_amp: 0.0
    deadzone.b_n_amp: 0.0
    deadzone.omega: 1.0          # rad/s (unused while all amplitudes are 0)
    deadzone.phase: 0.0          # rad
    initial_state: [0.0, 0.0]    # theta (rad), omega (rad/s): at rest at x_d(0) = 0
    physics.inertia: 0.045       # J (kg m^2), paper 002 section 4.2
    physics.damping: 2.16        # B (N m s/rad), paper 002 section 4.2
    # T_un and T_d: the paper gives no values; ours are documented in dz_plant/models/pmsm.py.
    physics.friction_enabled: true
    physics.coulomb_friction: 0.2          # N m
    physics.static_friction: 0.3           # N m
    physics.stribeck_velocity: 0.05        # rad/s
    physics.friction_smoothing_velocity: 0.01  # rad/s, keeps the ODE non-stiff at 2 kHz
    physics.cogging_enabled: true
    physics.cogging_amplitude: 0.03        # N m
    physics.cogging_periods: 36.0          # per revolution
    physics.disturbance_enabled: true
    physics.disturbance_offset: 0.02       # N m
    physics.disturbance_amplitude: 0.05    # N m
    physics.disturbance_frequency_hz: 0.5  # Hz
    # Rig sensors: PCI-1716 16-bit +-10 V DAC, ECN 113 + IK220 encoder (2^23 counts/rev),
    # AKC-17 torque sensor noise (used by identification).
    sensors.dac_min_v: -10.0
    sensors.dac_max_v: 10.0
    sensors.dac_bits: 16
    sensors.encoder_counts_per_rev: 8388608
    sensors.linear_quantum_m: 1.0e-06
    sensors.torque_noise_std: 0.02         # N m
    sensors.seed: 0
