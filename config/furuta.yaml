# Scenario: Furuta pendulum of paper 000 (Rubio et al. 2013, section 5.2, Example 2),
# SPEC section 3.
# One section per node; pass the whole file with --ros-args --params-file config/furuta.yaml.
#
# The paper gives no dead-zone, initial state, set point, sample rate or integrator; the choices
# below are ours and each is explained next to its value. Sign convention of the pendulum angle:
# positive opposite to the actuated coordinate (m12 = -(...) cos theta), see
# dz_plant/models/pendulum.py; in it the printed gains stabilize the upright pendulum.
/**/plant:
  ros__parameters:
    model: furuta
    rate_hz: 2000.0              # not in the paper; the rig rate of paper 002 (same drive stack)
    clock_mode: lockstep         # reproducible default; dz-run --clock-mode realtime for wall clock
    substeps: 1                  # RK4 at 0.5 ms resolves closed-loop poles of a few rad/s
    command_timeout_s: 0.05      # realtime watchdog: torque-off after 100 missed samples
    lockstep_timeout_s: 5.0      # lockstep: a state unanswered this long is an error, not a hang
    joint_prefix: ''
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
    # True dead-zone of the amplifier (not in the paper). v stays a voltage: an amplifier gain of
    # about 5 N m/V maps the +-10 V DAC to +-50 N m, covering the printed gains' largest demand
    # (PD: K_p * 0.1 rad = 40 N m at t = 0, i.e. v = -9 V), so the rig's DAC limits are kept and
    # nothing saturates. Asymmetric like the PMSM's (m_n/m_p and b_n/b_p differ by ~10-20 %); the
    # band b_p - b_n = 0.18 V hides up to m_p b_p = 0.5 N m, the P action of 2.5 mrad at K_p = 200:
    # small against the 0.1 rad transient but the whole story near the upright equilibrium.
    deadzone.m_p: 5.0            # N m/V
    deadzone.b_p: 0.1            # V
    deadzone.m_n: 4.5            # N m/V
    deadzone.b_n: -0.08          # V
    deadzone.m_p_amp: 0.0        # static dead-zone, as in paper 000
    deadzone.b_p_amp: 0.0
    deadzone.m_n_amp: 0.0
    deadzone.b_n_amp: 0.0
    deadzone.omega: 1.0          # rad/s (unused while all amplitudes are 0)
    deadzone.phase: 0.0          # rad
    # theta0 (rad), theta1 (rad) and their rates. At rest, pendulum tilted 0.1 rad:
    # the paper's Figs. 6b/7 (11b/12) show the angle error starting near 0.1 rad and staying in
    # -0.1..0.15 rad.
    # The law does not feed back x11, which drifts (~ -10 m cart, -14 rad arm in 10 s; the
    # paper's Figs. 6a/11a show +10..15, the sign flip being our mirrored angle axis).
    initial_state: [0.0, 0.1, 0.0, 0.0]
    # Paper 000 section 5.2, Example 2 values.
    physics.arm_inertia: 0.5                # I0 (kg m^2)
    physics.pendulum_inertia: 0.5           # J1 (kg m^2)
    physics.pendulum_mass: 0.24             # m1 (kg)
    physics.arm_mass: 0.34                  # m2 (kg); not in the printed M (part of I0): unused
    physics.arm_length: 0.293               # L0 (m)
    physics.pendulum_length: 0.28           # l1 (m)
    physics.gravity: 9.81                   # g (m/s^2)
    physics.arm_damping: 0.0                # N m s/rad; the paper models no friction
    physics.pendulum_damping: 0.0           # N m s/rad; the paper models no friction
    # The rig's sensors (paper 002): 16-bit +-10 V DAC, 2^23 counts/rev encoders, 1 um linear
    # encoder for a prismatic joint; velocity by differencing. Noise on the effort reading only
    # (the controllers do not read it).
    sensors.dac_min_v: -10.0
    sensors.dac_max_v: 10.0
    sensors.dac_bits: 16
    sensors.encoder_counts_per_rev: 8388608
    sensors.linear_quantum_m: 1.0e-06
    sensors.torque_noise_std: 0.02         # N m
    sensors.seed: 0
/**/controller:
  ros__parameters:
    controller: pddz             # paper 000 eqs. 17-18; the baseline is pd_gravity, inverse none,
                                 # gains.k_p 400, gains.k_d 20 (drop gains.k_sign)
    inverse: nonsmooth           # eq. 17
    k_dz: 100.0                  # 1/N m; only used by the smooth inverse
    model: furuta           # nominal model for n_hat_1 = n_1 (Lemma 2), exact parameters
    regulated_joint: 1           # the pendulum angle x12 (arm (rad), pendulum (rad))
    joint_prefix: ''             # the plant's joint_prefix (dz-run passes the plant's on)
    command_timeout_s: 0.5
    clock_mode: lockstep         # dz-run sets the plant's: realtime reads the newest state only
    following_error_limit: 1.0   # rad of the pendulum: 10x the initial error 0.1 rad; past 1 rad (57 deg) it
                                 # has fallen, and the drive faults
    capture_timeout_s: 5.0       # s: a loop that never captures the reference faults after this
                                 # (realtime captured 0.5-2.3 s after its first state, measured)
    busy_poll_s: 0.002           # lockstep executable: poll between states; realtime always blocks
    realtime_priority: 85        # realtime executable: loop thread, above the plant's threads
    dds_priority: 90             # realtime executable: every other thread of the controller
    record_ring_command: ''       # realtime: dz-run's ring of the commands (it sets it)
    record_ring_analysis: ''      # realtime: dz-run's ring of controller/analysis
    loop_link: ''                 # realtime: dz-run's pipes to the plant (it sets them)
    cpu: -1                      # realtime executable: the plant's CPU (-2 = no pinning)
    # Dead-zone estimates of the inverse: exact, as the paper assumes ("defined as in (2)").
    deadzone.m_p: 5.0            # N m/V
    deadzone.b_p: 0.1            # V
    deadzone.m_n: 4.5            # N m/V
    deadzone.b_n: -0.08          # V
    reference.kind: setpoint     # regulation, x_d2 = 0 (paper 000 section 4, Remark 4)
    reference.offset: 0.0        # rad: the upright pendulum (Figs. 6b/11b "Desired")
    # Unused by a set point; kept so every declared parameter is listed.
    reference.amplitudes: [0.1, 0.09, 0.08]
    reference.frequencies: [2.5132741228718345, 3.141592653589793, 3.7699111843077517]
    reference.phases: [-1.5707963267948966, -1.5707963267948966, -1.5707963267948966]
    gains.k_p: 200.0             # N m/rad, paper 000 section 5
    gains.k_d: 20.0              # N m s/rad
    gains.k_sign: 0.01           # N m: K >= bound of n_hat_1 - n_1 (0 with the exact model)
/**/run:
  ros__parameters:
    duration_s: 10.0             # the paper's figures and RMSE horizon T = 10 s

# The sections are written /**/NODE: (rcl's reading), so they apply to the node in any
# namespace (-r __ns:=/axis1 included); a bare plant: would be /plant only.
