# The realistic scenario (models/scenarios/realistic.yaml: its sensors,
# gains and model errors) on the hydraulic machine: lift and tilt driven
# by proportional valves and cylinders through their closed loops, with an
# actuator-level force loop; slew and wrist by rotary actuators with a
# 20 Hz torque lag (docs/hydraulics.md).
duration: 24.0
seed: 0
# Ten 0.16 m tags [A] in two staggered rows 0.09 m apart along x, two of
# them on 0.25 m posts, so that with stereo.visibility: tag (the whole tag
# inside both images, none hidden by the gripper) at least 4 are seen all
# along the lap; the camera's view slides from x = 3.05-3.45 to 3.55-3.9 m
# (docs/evidence.md, "Tag visibility and the layout").
landmarks:
  - [3.08, -0.25, 0.00]
  - [3.17, 0.25, 0.00]
  - [3.26, -0.25, 0.00]
  - [3.35, 0.25, 0.25]
  - [3.44, -0.25, 0.00]
  - [3.53, 0.25, 0.00]
  - [3.62, -0.25, 0.25]
  - [3.71, 0.25, 0.00]
  - [3.80, -0.25, 0.00]
  - [3.89, 0.25, 0.00]
trajectory:
  seconds_per_side: 5.0
  start_s: 3.0
imu:
  ideal: false
  rate_hz: 200.0
  gyro_noise_density: 1.75e-4
  accel_noise_density: 6.0e-4
  gyro_bias_random_walk: 2.0e-5
  accel_bias_random_walk: 3.0e-3
stereo:
  ideal: false
  rate_hz: 30.0
  focal_px: 700.0
  baseline_m: 0.12
  pixel_noise_px: 0.3
  disparity_noise_px: 0.3
  visibility: tag
  tag_size_m: 0.16
encoders:
  ideal: false
  rate_hz: 1000.0
  position_noise_rad: 1.0e-4
  velocity_noise_rad_s: 1.0e-3
observer:
  initial_position: [3.6, 0.0, 1.0]
  landmark_weight: 0.5
  # Once the landmark residual has stayed below 5 mm for 0.5 s, the
  # attitude gain drops from g^2 = 96 to 6 (docs/observer.md, "Gain
  # schedule"): seed 0, estimate RMS 4.64 -> 1.76 mm, 0.191 -> 0.058 deg,
  # tracking 2.95 -> 2.05 mm (k_R 8: 1.91 mm, 4: 1.61 mm, 3: 1.55 mm).
  schedule: {k_R: 6.0}
controller:
  k_c: [1200.0, 1200.0, 1200.0, 300.0]
  k_d: 50.0
  gamma: 150.0
  k_theta: 0.25
  engage_residual_m: 0.005
  rate_hz: 1000.0
  friction_compensation_epsilon: 0.02
  # Lift and tilt have no joint friction of their own here: it is the
  # cylinders', which the force loop compensates (actuation.force_loop).
  friction:
    coulomb: [500.0, 0.0, 0.0, 50.0, 50.0, 20.0]
    viscous: [200.0, 0.0, 0.0, 20.0, 20.0, 10.0]
# Valves, cylinders and rotary actuators (docs/hydraulics.md, every number
# there with its source). The force loop's bandwidth is 120 rad/s
# (docs/hydraulics.md §5): its phase margin over the 30 Hz spool and the
# 1 ms hold is ~30 deg. Measured on seed 0, 8 s (lap 3-8 s), force error
# RMS lift / tilt and tool tracking RMS:
#   60 rad/s:  24 / 18 kN, 15.9 mm / 2.95 deg (the outer loop rings, 6 Hz)
#   100 rad/s: 1.9 / 1.7 kN, 2.3 mm / 0.50 deg
#   120 rad/s: 0.69 / 0.58 kN, 2.0 mm / 0.32 deg
#   150 rad/s: 2.8 / 1.9 kN, 1.9 mm / 0.29 deg (the force loop rings at
#              21 Hz: phase margin ~14 deg)
# The gains stay realistic's. Rotary actuators at 20 Hz: a 10 Hz slew lag
# made the attitude loop ring (peak torque demand 7.7x the slew limit).
actuation:
  kind: hydraulic
# Both hybrid blocks in their sampled forms (drake_vio/loop.py): the
# observer's exact step at the IMU's 200 Hz, the controller's law as one
# update at its 1 kHz (docs/observer.md and docs/controller.md, "The
# sampled form"). Seed 0, 24 s, against the continuous forms: tracking
# 2.06 mm / 0.315 deg against 2.30 mm / 0.387 deg, estimate 1.77 / 1.78
# mm, 4-14 % less wall time.
loop:
  observer_form: sampled
  controller_form: sampled
  calibration:                # realistic's: 5 % heavier, 5 % more friction
    model_errors: {mass_error: 0.05, friction_error: 0.05}
# realistic's integrator: semi-explicit Euler on the 1 ms grid the 1 kHz
# hold fixes. Against RK3 with error control at 1e-6 (steps <= 0.5 ms),
# 12 s, seed 0: tracking 2.32 mm / 0.399 deg against 2.24 mm / 0.387 deg,
# force error 2958 against 2530 N (RK2: 2.24 mm / 0.375 deg, 2262 N;
# docs/hydraulics.md §6).
simulator:
  integration_scheme: semi_explicit_euler
  max_step_size: 0.001
  use_error_control: false
  accuracy: 1.0e-5
