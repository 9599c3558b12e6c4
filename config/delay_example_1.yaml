# Scenario: paper 001, example 1 (eq. 38), SPEC section 4. Nonlinear time-delay plant with an
# unmeasured state eta, a time-varying dead-zone input and the backstepping robust stabilizer
# with bound-based overcompensation (eq. 39). Everything is dimensionless ("V" = units of v).
# Pass the whole file with --ros-args --params-file config/delay_example_1.yaml.
/**/plant:
  ros__parameters:
    model: delay_example_1
    rate_hz: 2000.0              # the rig's 2 kHz loop; at 10 kHz the run differs by < 2.2e-3
    clock_mode: lockstep         # reproducible default
    substeps: 1                  # RK4 at 0.5 ms: substeps 4 changes the run by < 1e-11
    command_timeout_s: 0.05      # realtime watchdog: torque-off after 100 missed samples
    lockstep_timeout_s: 5.0
    duration_s: 0.0              # run until shut down; dz-run stops the run at run.duration_s
    # Realtime (dz_plant/rt.py): the plant streams from its start, torque off until a fresh
    # command; dz-run makes the run's sample 0 with plant/reset (wait_for_reset).
    wait_for_commander: false    # true: tick only once a controller is connected
    wait_for_reset: false        # dz-run sets true: duration_s counts from plant/reset
    min_subscribers: 1           # with wait_for_commander: joint_states subscribers to wait for
    max_command_age: 4           # apply only answers to the last 4 states (2 ms at 2 kHz): a
                                 # command older than that harms more than 0 V does
    # Placement of the executable: plant and controller share one CPU under SCHED_FIFO, every
    # DDS thread above its loop (measured design; figures in docs/RELIABILITY.md).
    realtime_priority: 80        # tick thread (lowest of the loop); on the loop link too: above
                                 # the controller (86) it faulted 5 of 9 30 s runs (RELIABILITY.md)
    dds_priority: 84             # every other thread of the plant process
    cpu: -1                      # the last CPU, shared with the controller (-2 = no pinning)
    spin_margin_us: 20.0         # sleep to 20 us before each deadline, then spin (us of CPU)
    keep_awake: true             # hold /dev/cpu_dma_latency at 0: the CPU polls, never idles
    record_ring: ''               # realtime: dz-run's ring of the states (it sets it)
    loop_link: ''                 # realtime: dz-run's pipes to the controller (it sets them)
    commander: ''                # the drive/command node that may own the drive ('' = first
                                 # come; dz-run names its controller, a manual setup sets
                                 # controller): dz_plant/ros/commander.py
    joint_prefix: ''
    # True dead-zone, paper 001 notation m = 1, b_r(t) = 0.4 + 0.1 sin t, b_l(t) = 0.4 - 0.1 sin t,
    # converted at the boundary (SPEC 1): b_p(t) = b_r(t), b_n(t) = -b_l(t) = -0.4 + 0.1 sin t.
    deadzone.m_p: 1.0
    deadzone.b_p: 0.4
    deadzone.m_n: 1.0
    deadzone.b_n: -0.4
    deadzone.m_p_amp: 0.0
    deadzone.b_p_amp: 0.1        # + 0.1 sin t on b_r
    deadzone.m_n_amp: 0.0
    deadzone.b_n_amp: 0.1        # b_l = 0.4 - 0.1 sin t, so b_n = -b_l moves by + 0.1 sin t
    deadzone.omega: 1.0          # rad/s: the papers' sin(t)
    deadzone.phase: 0.0          # rad
    initial_state: [2.0, 0.5, -2.0]   # eta(0), x1(0), x2(0), paper 001 section 4
    physics.delay_s: 0.2              # tau (s), eq. 38; constant initial history x(t) = x(0), t < 0
    physics.disturbance_amplitude: 0.3  # the 0.3 sin t of the x2 equation
    # The paper has no DAC. Ours keeps the rig's 16 bits but widens the range: the command peaks
    # at |v| = 12.19 at t = 0 (alpha_2(0) = -11.69 minus b_l_max); +-20 leaves 64 % margin with
    # an LSB of 6.1e-4. (With the rig's +-10 the command saturates until t = 0.23 s; the run
    # still converges to the same final state.)
    sensors.dac_min_v: -20.0
    sensors.dac_max_v: 20.0
    sensors.dac_bits: 16
    # x1, x2 are joints of kind 'state': the encoder does not quantize them (exact states, as in
    # the paper, which assumes them measured); the counts only matter for revolute joints.
    sensors.encoder_counts_per_rev: 8388608
    sensors.linear_quantum_m: 1.0e-06
    sensors.torque_noise_std: 0.0   # no torque sensor in paper 001; the effort is reported exactly
    sensors.seed: 0
/**/controller:
  ros__parameters:
    controller: backstepping
    # Eq. 39 overcompensates with the Assumption 2 bounds: v = alpha/m_min + b_r_max (alpha > 0),
    # 0, alpha/m_min - b_l_max (alpha < 0). That is the non-smooth inverse with the estimates set
    # to the bounds, so the inverse is configured here rather than coded in the controller.
    inverse: nonsmooth
    k_dz: 100.0                  # unused (smooth inverse only)
    model: delay_example_1       # nominal model: fixes the order n = 2 the gains must have
    regulated_joint: 0           # x1
    joint_prefix: ''             # the plant's joint_prefix (dz-run passes the plant's on)
    command_timeout_s: 0.5
    clock_mode: lockstep         # dz-run sets the plant's: realtime reads the newest state only
    following_error_limit: 5.0   # state units: 10x the initial error 0.5 (the paper's examples converge
                                 # from there); beyond it the loop is diverging
    capture_timeout_s: 5.0       # s: a loop that never captures the reference faults after this
                                 # (realtime captured 0.5-2.3 s after its first state, measured)
    busy_poll_s: 0.002           # lockstep executable: poll between states; realtime always blocks
    realtime_priority: 85        # realtime executable: loop thread, above the plant's threads
    dds_priority: 90             # realtime executable: every other thread of the controller
    record_ring_command: ''       # realtime: dz-run's ring of the commands (it sets it)
    record_ring_analysis: ''      # realtime: dz-run's ring of controller/analysis
    loop_link: ''                 # realtime: dz-run's pipes to the plant (it sets them)
    cpu: -1                      # realtime executable: the plant's CPU (-2 = no pinning)
    deadzone.m_p: 1.0            # m_min (m_r = m_l = 1, constant)
    deadzone.b_p: 0.5            # b_r_max = sup(0.4 + 0.1 sin t), the paper's bar b_r = 0.5
    deadzone.m_n: 1.0            # m_min
    deadzone.b_n: -0.5           # -b_l_max, bar b_l = 0.5
    reference.kind: setpoint     # stabilization of the origin
    reference.offset: 0.0
    # Unused with a set point; kept non-empty because ROS cannot type an empty list parameter.
    reference.amplitudes: [0.1, 0.09, 0.08]
    reference.frequencies: [2.5132741228718345, 3.141592653589793, 3.7699111843077517]
    reference.phases: [-1.5707963267948966, -1.5707963267948966, -1.5707963267948966]
    # alpha_1 = -9 x1^(5/3), alpha_2 = -15 (x2 + 9 x1^(5/3))^(7/5): eps = 1, 5/3, 7/3.
    gains.g: [9.0, 15.0]
    gains.theta: 0.6666666666666666   # Theta = 2/3
/**/run:
  ros__parameters:
    duration_s: 10.0             # the paper's figures span 10 s

# The sections are written /**/NODE: (rcl's reading), so they apply to the node in any
# namespace (-r __ns:=/axis1 included); a bare plant: would be /plant only.
