# `realistic` seen through a rendered stereo camera (docs/camera.md):
# each landmark an AprilTag (tag36h11, 0.16 m black square) on a plate,
# two 640x480 cameras at 15 Hz rendered by Drake's RenderEngineVtk (EGL,
# headless) with the arm's own geometry in view, image noise (grey sigma 3
# levels, 0.8 px blur: a camera's sensor noise and optics [A]), AprilTag 3
# detection, left/right matching by id, triangulation of each tag centre.
# focal_px 350 keeps realistic's field of view (85 deg across) at half the
# width. pixel_noise_px / disparity_noise_px are the detector's assumed
# tag-centre and disparity noise, which set the landmark covariance only
# (docs/camera.md, "Detector accuracy").
# Everything else is realistic.yaml's.
duration: 24.0
seed: 0
# The layout: realistic's six landmarks are not what this camera sees (the
# gripper hides the top third of each image, and from the lap's low
# corners the view on the ground is 0.55 m deep): from t = 5 s fewer than
# 3 tags were decoded and the run ended lost_landmarks. Twelve ground tags
# on a 0.25 m x 0.30 m grid keep >= 6 whole and unhidden in both images
# at every point of the lap (docs/camera.md, "The layout it needs").
landmarks:
  - [3.15, -0.30, 0.00]
  - [3.15, 0.00, 0.00]
  - [3.15, 0.30, 0.00]
  - [3.40, -0.30, 0.00]
  - [3.40, 0.00, 0.00]
  - [3.40, 0.30, 0.00]
  - [3.65, -0.30, 0.00]
  - [3.65, 0.00, 0.00]
  - [3.65, 0.30, 0.00]
  - [3.90, -0.30, 0.00]
  - [3.90, 0.00, 0.00]
  - [3.90, 0.30, 0.00]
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
  model: rendered
  rate_hz: 15.0
  width_px: 640
  height_px: 480
  focal_px: 350.0
  principal_point_px: [320.0, 240.0]
  baseline_m: 0.12
  tag_size_m: 0.16
  visibility: tag
  # A frame reaches the observer 60 ms after its capture (exposure,
  # transfer, detection: 30-80 ms in a real pipeline [A], docs/camera.md),
  # stamped with its capture time (docs/math.md §2.7).
  latency_s: 0.06
  pixel_noise_px: 0.15
  disparity_noise_px: 0.2
  image_noise: {grey_sigma: 3.0, blur_px: 0.8}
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
