# Scenario: two PMSM drives (config/pmsm.yaml's, paper 002) as two axes, in the namespaces
# axis1 and axis2. `dz-run two_axes` runs one closed loop per namespace, concurrently, each with
# its own bag and summary in the run folder (bags/two_axes-<UTC>/axis1/, axis2/); the folder's
# summary.json holds both and the worst exit code. Each axis's topics are under its namespace
# (/axis1/joint_states, /axis1/drive/command...) and so is its clock (/axis1/clock: one lockstep
# plant per clock, see dz_control/ros/axes.py).
#
# The nodes read this file as ROS does: `/**/plant:` applies to a plant in any namespace (and to
# /plant), then `/axis1/plant:` to the one in axis1 only, later sections overriding earlier ones.
# So the shared values are written once, and each axis's section holds what differs. By hand:
#   dz-plant --ros-args -r __ns:=/axis1 --params-file config/two_axes.yaml
#   dz-controller --ros-args -r __ns:=/axis1 -r /clock:=/axis1/clock \
#       --params-file config/two_axes.yaml
# (and `dz-run two_axes --namespace axis2` runs axis2 alone).
/**/plant:
  ros__parameters:
    model: pmsm
    rate_hz: 2000.0              # fs = 2 kHz, the rig's control loop (paper 002 section 4.1)
    clock_mode: lockstep         # reproducible default; dz-run --clock-mode realtime for wall clock
    substeps: 1                  # RK4 at 0.5 ms is accurate here (friction tanh slope ~670 1/s)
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
/**/controller:
  ros__parameters:
    # Paper 002 AFRC + smooth inverse (C4). C1-C4 differ only in `controller` and `inverse`:
    # C1 afrc+none, C2 afrc+nonsmooth, C3 arc+smooth, C4 afrc+smooth (dz-run reproduce).
    controller: afrc
    inverse: smooth
    # k_dz: the paper gives none. 100 1/(N m) keeps the smooth inverse's compensation error
    # B_u = max|DZ(SI(u)) - u| at 0.14 N m (at u = 0.14 N m), under a third of the uncertainty
    # bound gains.b_d it is part of (eq. 27); k_dz = 10 gives 0.43 N m, 1000 gives 0.04 N m but
    # a 0.01 N m transition, below the effort noise: a non-smooth inverse in all but name.
    k_dz: 100.0
    model: pmsm
    regulated_joint: 0
    joint_prefix: ''             # the plant's joint_prefix (dz-run passes the plant's on)
    command_timeout_s: 0.5
    clock_mode: lockstep         # dz-run sets the plant's: realtime reads the newest state only
    following_error_limit: 0.05  # rad: 400x the worst max |e| of the paper runs (7.4e-5 C4,
                                 # 1.2e-4 C1); a realtime loop that cannot keep up faults
                                 # within ms instead of diverging (it reached ~100 rad before)
    capture_timeout_s: 5.0       # s: a loop that never captures the reference faults after this
                                 # (realtime captured 0.5-2.3 s after its first state, measured)
    busy_poll_s: 0.002           # lockstep executable: poll between states; realtime always blocks
    realtime_priority: 85        # realtime executable: loop thread, above the plant's threads
    dds_priority: 90             # realtime executable: every other thread of the controller
    record_ring_command: ''       # realtime: dz-run's ring of the commands (it sets it)
    record_ring_analysis: ''      # realtime: dz-run's ring of controller/analysis
    loop_link: ''                 # realtime: dz-run's pipes to the plant (it sets them)
    cpu: -1                      # realtime executable: the plant's CPU (-2 = no pinning)
    # Inverse estimates = the identified values (paper 002 section 4.2), equal to the plant truth.
    deadzone.m_p: 36.65          # N m/V
    deadzone.b_p: 0.082          # V
    deadzone.m_n: 38.54          # N m/V
    deadzone.b_n: -0.063         # V
    # x_d = 0.27 + 0.1 sin(0.8 pi t - pi/2) + 0.09 sin(pi t - pi/2) + 0.08 sin(1.2 pi t - pi/2)
    reference.kind: multisine
    reference.offset: 0.27                                                        # rad
    reference.amplitudes: [0.1, 0.09, 0.08]                                       # rad
    reference.frequencies: [2.5132741228718345, 3.141592653589793, 3.7699111843077517]  # rad/s
    reference.phases: [-1.5707963267948966, -1.5707963267948966, -1.5707963267948966]  # rad
    # Printed values of paper 002 section 4.3, eqs. 43-46.
    gains.k_z: 1000.0            # 1/s
    gains.k_a: 0.5               # N m s/rad
    gains.gamma: [0.1, 3.5, 0.2]
    gains.theta_min: [0.02, 1.0, -0.1]   # erratum: the paper prints the third bounds swapped
    gains.theta_max: [0.06, 3.0, 0.1]
    gains.theta_0: [0.04, 1.5, 0.0]
    gains.beta_f: 0.5
    gains.k_f: 5.0
    gains.gamma_f: 1.0
    gains.lambda_0: 1.5          # also lambda_hat(0): the paper gives no initial value
    gains.eps: 1.0               # N m; the paper writes u_r = -0.25 h_r^2 z
    gains.b_d: 0.5               # N m; not printed: friction 0.3 + cogging 0.03 + T_d 0.07 + margin
    gains.effort_limit: 0.0      # N m, off: the paper has none; the +-10 V DAC saturates anyway
    # Not in the paper; needed for stability at 2 kHz. Printed law = 0.0 (no cap): it diverges
    # within 0.2 s here, since h_r^2 grows with (k_z e')^2 and pushes the gain past the discrete
    # limit (~76 N m s/rad for theta_hat_1 = 0.06). 40 keeps half of it as margin.
    gains.robust_gain_limit: 40.0  # N m s/rad; printed gains: --set gains.robust_gain_limit=0.0
    # Not in the paper either: lambda_hat's leakage bounds it only at lambda_0 + psi_f z^2 /
    # gamma_f, so a loop that ran late for a while (realtime, processes unplaced) wound it from
    # 1.5 to 97,000 in 2.2 s: u -7.5e5 N m, +-10 V chatter, |e| under the fault limit. 10 keeps
    # the gain on z at most 0.5 + 40 + 10 (psi_f <= 1), two thirds of the ~76 limit; nominal
    # runs stay at 1.50-1.51, so no paper figure changes. Paper's law: 0.0 (no cap).
    gains.fuzzy_gain_limit: 10.0   # unitless; see dz_control/controllers/adaptive.py
/**/run:
  ros__parameters:
    duration_s: 10.0             # s of sim time per run (the paper's figures show ~10 s)
/**/identify:
  ros__parameters:
    # Blocked-rotor staircase of paper 002 section 4.2 (the paper gives no sweep settings).
    # Levels are k * step_v within [v_min, v_max], up then down, `repeats` times: 61 levels,
    # 243 steps, 17.18 s of sim time with these values. The band is 0.145 V wide, so +-0.3 V
    # gives 22/24 levels on the active branches (torque up to 7.7/8.9 N m, rotor blocked).
    sweep.v_min: -0.3            # V
    sweep.v_max: 0.3             # V
    # 32 LSB of the 16-bit +-10 V DAC (10/1024 V): every level is an exact DAC code, so the
    # fit sees the voltage the amplifier got (a 10 mV step would be off by up to 0.15 mV).
    sweep.step_v: 0.009765625    # V
    # The simulated amplifier has no current-loop lag; 20 ms covers a realtime loop's transport
    # delay (40 samples) with margin. The averaged 50 ms (100 samples) bring the 0.02 N m
    # sensor noise to 2 mN m per step.
    sweep.settle_s: 0.02         # s, discarded at the start of each step
    sweep.hold_s: 0.05           # s, averaged
    sweep.repeats: 2             # up-down cycles
    sweep.zero_s: 0.05           # s of 0 V before and after, so the rotor is released at rest
    output: ''                   # '' = log only; dz-identify --output PATH writes the file
    controller_node: controller  # section written to the output file
    joint: ''                    # '' = the plant's only joint (pmsm: motor)
    lock_service: plant/lock_rotor
    service_timeout_s: 10.0      # s
    state_timeout_s: 5.0         # s
    confidence: 0.95             # asymptotic covariance, Student-t
    min_branch_points: 3         # distinct levels beyond each breakpoint
    outlier_threshold: 4.0       # robust (MAD) sigmas; points beyond are trimmed

# ---- The axes. A namespace is an axis when a section names its plant (/axisN/plant:). ----
# axis1: config/pmsm.yaml as it is (its figures are a `dz-run pmsm` run's).
/axis1/plant:
  ros__parameters:
    sensors.seed: 0              # the torque-sensor noise of pmsm.yaml
# axis2: half the motion and a wider dead-zone, so the two bags differ at a glance.
/axis2/plant:
  ros__parameters:
    sensors.seed: 1              # its own torque-sensor noise
    deadzone.b_p: 0.12           # V (axis1: 0.082)
    deadzone.b_n: -0.1           # V (axis1: -0.063)
/axis2/controller:
  ros__parameters:
    deadzone.b_p: 0.12           # V: the inverse's estimates = this drive's dead-zone
    deadzone.b_n: -0.1           # V
    # x_d = 0.135 + 0.05 sin(0.8 pi t - pi/2) + 0.045 sin(pi t - pi/2) + 0.04 sin(1.2 pi t - pi/2):
    # half of axis1's, still x_d(0) = 0 (the rotor starts at rest there).
    reference.offset: 0.135                                                       # rad
    reference.amplitudes: [0.05, 0.045, 0.04]                                     # rad
