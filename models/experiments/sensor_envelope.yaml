# The sensor envelope (docs/evidence.md, "Sensor envelope"): the
# realistic scenario with its stereo pixel and disparity noise, camera
# frame rate and IMU rate crossed, {0.3, 0.5, 1.0, 2.0} px x {10, 15, 30}
# Hz x {100, 200, 1000} Hz, from random initial estimates (R(0) uniform
# on SO(3), p(0) within +-1 m) and sensor seeds; 8 s runs (engagement,
# then the first side). One method, the paper's scheme.
#   drake-vio compare sensor_envelope --out DIR
# A run succeeds when it ends ok (the controller engaged and was engaged
# at the end of the window: not_engaged otherwise) within the joint speed
# and torque limits.
scenario: realistic
overrides: {duration: 8.0}
seeds: 4
seed: 3
success:
  joints.peak_speed_fraction: {max: 1.0}
  torque.peak_demand_fraction: {max: 1.0}
methods:
  vi_hybrid: {}
# The report's claim (docs/compare.md, "The headline"): one method, so
# its range over the envelope: the 90th percentile of tracking error from
# the best sensors to the worst.
headline:
  method: vi_hybrid
  metric: tracking_position
  statistic: p90
conditions:
  px0.3_cam10_imu100:
    group: cam10_imu100
    level: 0.3
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 100.0}
    vary: &random_start
      observer.initial_rpy_deg: {uniform_so3: {}}
      observer.initial_position:
        uniform_box: {center: [3.6, 0.0, 1.0], half_width: [1.0, 1.0, 1.0]}
  px0.5_cam10_imu100:
    group: cam10_imu100
    level: 0.5
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px1.0_cam10_imu100:
    group: cam10_imu100
    level: 1.0
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px2.0_cam10_imu100:
    group: cam10_imu100
    level: 2.0
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px0.3_cam10_imu200:
    group: cam10_imu200
    level: 0.3
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px0.5_cam10_imu200:
    group: cam10_imu200
    level: 0.5
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px1.0_cam10_imu200:
    group: cam10_imu200
    level: 1.0
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px2.0_cam10_imu200:
    group: cam10_imu200
    level: 2.0
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px0.3_cam10_imu1000:
    group: cam10_imu1000
    level: 0.3
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px0.5_cam10_imu1000:
    group: cam10_imu1000
    level: 0.5
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px1.0_cam10_imu1000:
    group: cam10_imu1000
    level: 1.0
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px2.0_cam10_imu1000:
    group: cam10_imu1000
    level: 2.0
    overrides:
      stereo: {rate_hz: 10.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px0.3_cam15_imu100:
    group: cam15_imu100
    level: 0.3
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px0.5_cam15_imu100:
    group: cam15_imu100
    level: 0.5
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px1.0_cam15_imu100:
    group: cam15_imu100
    level: 1.0
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px2.0_cam15_imu100:
    group: cam15_imu100
    level: 2.0
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px0.3_cam15_imu200:
    group: cam15_imu200
    level: 0.3
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px0.5_cam15_imu200:
    group: cam15_imu200
    level: 0.5
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px1.0_cam15_imu200:
    group: cam15_imu200
    level: 1.0
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px2.0_cam15_imu200:
    group: cam15_imu200
    level: 2.0
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px0.3_cam15_imu1000:
    group: cam15_imu1000
    level: 0.3
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px0.5_cam15_imu1000:
    group: cam15_imu1000
    level: 0.5
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px1.0_cam15_imu1000:
    group: cam15_imu1000
    level: 1.0
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px2.0_cam15_imu1000:
    group: cam15_imu1000
    level: 2.0
    overrides:
      stereo: {rate_hz: 15.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px0.3_cam30_imu100:
    group: cam30_imu100
    level: 0.3
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px0.5_cam30_imu100:
    group: cam30_imu100
    level: 0.5
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px1.0_cam30_imu100:
    group: cam30_imu100
    level: 1.0
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px2.0_cam30_imu100:
    group: cam30_imu100
    level: 2.0
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 100.0}
    vary: *random_start
  px0.3_cam30_imu200:
    group: cam30_imu200
    level: 0.3
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px0.5_cam30_imu200:
    group: cam30_imu200
    level: 0.5
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px1.0_cam30_imu200:
    group: cam30_imu200
    level: 1.0
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px2.0_cam30_imu200:
    group: cam30_imu200
    level: 2.0
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 200.0}
    vary: *random_start
  px0.3_cam30_imu1000:
    group: cam30_imu1000
    level: 0.3
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 0.3, disparity_noise_px: 0.3}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px0.5_cam30_imu1000:
    group: cam30_imu1000
    level: 0.5
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 0.5, disparity_noise_px: 0.5}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px1.0_cam30_imu1000:
    group: cam30_imu1000
    level: 1.0
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 1.0, disparity_noise_px: 1.0}
      imu: {rate_hz: 1000.0}
    vary: *random_start
  px2.0_cam30_imu1000:
    group: cam30_imu1000
    level: 2.0
    overrides:
      stereo: {rate_hz: 30.0, pixel_noise_px: 2.0, disparity_noise_px: 2.0}
      imu: {rate_hz: 1000.0}
    vary: *random_start
