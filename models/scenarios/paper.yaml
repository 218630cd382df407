# The paper's scenario (Hashemi & Mattila 2023, §V; docs/arm.md §3):
# ideal sensors (continuous, noise-free), the paper's gains, the paper's
# initial estimate, an exact controller model. Fields not given here take
# the defaults of the blocks' own configs (drake_vio/scenario.py nests them),
# which are this scenario's values.
duration: 24.0          # 3 s start-up hold + 20 s lap + 1 s rest
seed: 0
landmarks:              # six points below the square, in the camera's view
  - [3.20, -0.50, 0.00]
  - [3.54, -0.45, 0.00]
  - [3.20, 0.55, 0.00]
  - [3.54, 0.50, 0.00]
  - [3.37, 0.25, 0.30]
  - [3.37, -0.20, 0.25]
trajectory:
  center: [3.25, 0.0, 1.0]
  side: 0.5
  plane: xz
  seconds_per_side: 5.0
  start_s: 3.0
  rpy_deg: [0.0, 90.0, 0.0]   # tool x-axis pointing to world -z
imu:
  ideal: true
stereo:
  ideal: true
  rate_hz: 0.0                # continuous, like the paper's observer
encoders:
  ideal: true
observer:
  initial_position: [3.6, 0.0, 1.0]   # the paper's "[3.6 1 0]" (y-up)
  initial_rpy_deg: [0.0, 0.0, 0.0]
  initial_velocity: [0.0, 0.0, 0.0]
  k_R: null                   # = |g|^2, the paper's value
  k_v1: 9.0                   # no effect (erratum E4)
  k_v2: 25.0
  k_p: 6.0
  landmark_weight: 1.0
controller:
  hybrid: true
  variant: corrected
  k_c: [300.0, 300.0, 300.0, 300.0]
  k_d: 5.0
  theta_bar: 0.3141592653589793   # pi/10
  gamma: 100.0
  k_theta: 0.1
  delta: null                 # gap*/2
  rate_hz: 0.0                # continuous, like the paper's law
  compensate_friction: true
  friction_compensation_epsilon: null   # exact model: the plant's own tanh
  startup: hold_until_observer_converged
  # Engage once the landmark residual has stayed below 2 mm for 0.25 s.
  # With these landmarks a residual r bounds the attitude error by
  # r / 0.19 m per rad (docs/controller.md, "Start-up"): 2 mm -> 0.6 deg.
  engage_residual_m: 0.002
  engage_dwell_s: 0.25
# The loop (drake_vio/loop.py): the paper's scheme, in its continuous
# forms, with an exact controller model and exact calibration.
loop:
  estimator: hybrid           # hybrid | flow_only | invariant_ekf
  observer_form: continuous
  controller_law: hybrid_task_space
  feedback: visual_inertial   # visual_inertial | proprioceptive
  controller_form: continuous
  calibration:
    model_errors:             # an exact model
      link_length_fraction: [0.0]
      joint_offset_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      mass_error: 0.0
      friction_error: 0.0
    extrinsic_error: {position_m: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
    landmark_map_error_m: 0.0
# The 100 Hz logging puts a step boundary every 10 ms anyway: fixed-step
# RK2 on that grid (2 derivative evaluations per step) gives the figures of
# error-controlled RK3 at accuracy 1e-4 (3.1 evaluations per step): tracking
# RMS 3.0e-6 m / 9.2e-6 deg against 2.6e-6 m / 9.0e-6 deg, the same
# convergence times (0.46 s, 0.78 s) and peaks, at 1.6x the speed
# (docs/performance.md).
simulator:
  integration_scheme: runge_kutta2
  max_step_size: 0.01
  use_error_control: false
  accuracy: 1.0e-4     # witness localization
