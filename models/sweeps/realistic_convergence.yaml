# Global convergence with realistic sensors (30 Hz noisy stereo, datasheet
# IMU, encoder noise, 5 % model errors, 1 kHz control): the same initial
# estimates as global_convergence.yaml plus the sensor seed. With noise the
# 1 cm settle time is the wrong test (single frames reach 1-2 cm of depth
# noise): the estimate RMS over the lap window (3-8 s) is bounded instead
# (100 samples: at most 1.49 mm with the gain schedule, 2.21 mm without).
scenario: realistic
overrides: {duration: 8.0}
samples: 200
seed: 2
vary:
  observer.initial_rpy_deg: {uniform_so3: {}}
  observer.initial_position:
    uniform_box: {center: [3.6, 0.0, 1.0], half_width: [1.0, 1.0, 1.0]}
  seed: {integers: [0, 1000000]}
success:
  observer.attitude_converged_s: {max: 2.0}
  observer.rms_position_error_m: {max: 0.01}
  tracking.rms_position_error_m: {max: 0.005}
  torque.peak_demand_fraction: {max: 1.0}
  joints.peak_speed_fraction: {max: 1.0}
  tracking.engaged_estimation_error_deg: {max: 1.0}
  tracking.engaged_estimation_error_m: {max: 0.01}
