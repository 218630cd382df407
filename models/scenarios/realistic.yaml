# Realistic sensors and a controller with model errors: 30 Hz
# stereo with pixel noise, datasheet IMU noise and bias walk, encoder noise,
# a controller model 5 % heavier with 5 % more friction, 1 kHz control.
# Gains differ from the paper's where noise demands it:
# - controller k_c = [1200, 1200, 1200, 300], k_d = 50, gamma = 150,
#   k_theta = 0.25: the paper's k_d = 5 (zeta ~ 0.1) amplifies estimate
#   noise, and with k_c = 300 the 5 % model errors leave 0.36 deg RMS
#   attitude error (0.16 deg without them); a 4x stiffer attitude loop
#   (omega_n ~ 49 rad/s, zeta ~ 0.5; position omega_n ~ 17 rad/s) brings it
#   to ~0.24 deg. k_theta is halved so that the theta loop's fast rate
#   k_theta (2k + gamma) = 640 1/s stays well inside RK2's stability region
#   on the 1 ms grid. delta = gap*/2 follows from these gains;
# - engage when the observer's landmark residual is below 5 mm (not 1 cm):
#   engaging at ~1 s with the estimate still 1-2 cm off threw the wrist to
#   1.3x its speed limit with the stiffer gains;
# - observer landmark_weight = 0.5: the estimate follows each frame's
#   depth noise less (docs/observer.md);
# - friction compensation with the plant's own tanh width (0.02 rad/s):
#   with encoder velocity noise of 1e-3 rad/s it does not chatter (torque
#   noise F_C sigma_v / eps ~ 65 N m on lift/tilt, ~1 % of the holding
#   torque), while a wider tanh (0.05) under-compensates Coulomb friction at
#   low speed by up to ~500 N m and doubles the tracking error.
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
# The controller's model is 5 % heavier, with 5 % more friction, than the
# arm (drake_vio/loop.py; docs/controller.md, "Model errors and feedback").
loop:
  calibration:
    model_errors: {mass_error: 0.05, friction_error: 0.05}
# The 1 kHz zero-order hold fixes a 1 ms step grid anyway (error control
# only shrank steps below 1 ms on the friction's stiffness near zero
# velocity, 3.5x the steps for no accuracy gain). On that grid,
# semi-explicit Euler (1 derivative evaluation per step) stays as close to
# a reference (RK3, accuracy 1e-6, steps <= 1 ms) as RK2 (2 per step) does:
# tracking RMS 2.91 mm / 0.212 deg and RK2's 2.87 mm / 0.232 deg against
# the reference's 2.85 mm / 0.224 deg, observer 4.58 / 4.59 / 4.56 mm; the
# sensor noise, not the integrator, sets these figures (docs/performance.md).
# With IMU samples as interval means (imu.sampling: mean, now the default):
# 2.95 mm / 0.218 deg, RK2 2.91 / 0.236, the reference 2.91 / 0.229;
# observer 4.64 / 4.62 / 4.62 mm.
simulator:
  integration_scheme: semi_explicit_euler
  max_step_size: 0.001
  use_error_control: false
  accuracy: 1.0e-5
