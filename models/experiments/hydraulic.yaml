# The paper's argument on the machine it names (docs/compare.md,
# docs/evidence.md "The flexible jib"): visual-inertial feedback against
# proprioceptive control when the arm bends where no encoder sees it.
#   drake-vio compare models/experiments/hydraulic.yaml --out DIR --jobs 2
# Realistic sensors throughout. Conditions: the torque-driven rigid arm
# (realistic), the hydraulic rigid arm (hydraulic), both with realistic's
# gains; the hydraulic arm with the jib's first mode at the assumed 4 Hz,
# 2 % damping (docs/arm.md §5), and the same with 1 % link-length errors
# (random sign per offset and seed), both with the jib's gains (&jib:
# realistic's gains ring on a 4 Hz mode, docs/evidence.md "The margin"; an
# attitude loop 5x softer, k_c = 48 (omega_n 9.8 rad/s, 0.4 of the mode),
# a position stiffness k4 = 100 (10 rad/s) and integral action, k_I =
# k_I,R = 2 1/s, for the offsets a soft loop leaves, docs/controller.md
# "Integral action"; the same for every method, the joint-space baseline
# taking k4 and k_d as its PD and k4 k_I as its integral gain). Every cell draws the same 10
# seeds and, per seed, the same signs. The varied field keeps its old
# spelling (controller.model_errors.*, now loop.calibration.model_errors.*;
# both are read): it names runs.csv's columns, which stay as they were.
# The fair encoder baseline (docs/arm.md §7): proprioceptive_compensated,
# the encoders plus the jib's load-dependent deflection from the tilt
# cylinder's pressures, as crane makers ship it; on a rigid arm it is
# proprioceptive, so it enters the jib conditions only. Payloads 0 (the
# jib conditions) and 500 kg at the tool (hydraulic_flexible_500kg, the
# load weighed: loop.calibration.payload_known, which the joint hold
# needs: unweighed, 500 kg droops the held lift by ~0.37 rad before the
# controller engages, docs/arm.md §6).
scenario: hydraulic
seeds: 10
seed: 0
methods:                                          # (drake_vio/loop.py)
  vi_hybrid: {}                                   # the paper's scheme
  vi_invariant_ekf: {loop: {estimator: invariant_ekf}}  # VI + InEKF
  proprioceptive: {loop: {feedback: proprioceptive}}
  joint_space_ik: {loop: {controller_law: joint_space_ik}}  # IK + Drake's IDC
  proprioceptive_compensated: {loop: {feedback: proprioceptive_compensated}}
# The report's claim (docs/compare.md, "The headline"): the paper's scheme
# against the schemes that take the pose from the encoders, on each machine.
headline:
  method: vi_hybrid
  against: [proprioceptive, joint_space_ik, proprioceptive_compensated]
  metric: tracking_position
conditions:
# The level is the condition's index along one axis (the report's table
# shows it): 0 torque rigid, 1 hydraulic rigid, 2 + the flexible jib,
# 3 + 1 % link errors, 4 the flexible jib + 500 kg.
  torque_rigid:
    group: machine
    level: 0.0
    scenario: realistic
    methods: &rigid [vi_hybrid, vi_invariant_ekf, proprioceptive,
                     joint_space_ik]
  hydraulic_rigid:
    group: machine
    level: 1.0
    methods: *rigid
  # The jib at 4 Hz with every other joint held; with the oil columns the
  # coupled lift / tilt / jib modes are 2.2, 6.3 and 46 Hz (drake-vio
  # modes, docs/hydraulics.md section 10).
  hydraulic_flexible:
    group: machine
    level: 2.0
    overrides: &jib
      arm: {flexibility: {mode_hz: 4.0, damping_ratio: 0.02}}
      controller:
        k_c: [48.0, 48.0, 48.0, 100.0]
        k_d: 10.0
        gamma: 6.0
        integral: {k_i: 2.0, k_i_attitude: 2.0}
  hydraulic_flexible_link_1pct:
    group: machine
    level: 3.0
    overrides: *jib
    vary:
      controller.model_errors.link_length_fraction:
        {random_signs: {magnitude: 0.01, size: 6}}
  hydraulic_flexible_500kg:
    group: machine
    level: 4.0
    overrides:
      arm:
        flexibility: {mode_hz: 4.0, damping_ratio: 0.02}
        payload: {mass_kg: 500.0}
      loop: {calibration: {payload_known: true}}
      controller:
        k_c: [48.0, 48.0, 48.0, 100.0]
        k_d: 10.0
        gamma: 6.0
        integral: {k_i: 2.0, k_i_attitude: 2.0}
