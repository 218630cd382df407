# realistic_convergence.yaml with both hybrid blocks in their sampled
# forms (drake_vio/loop.py: the observer's exact step at the IMU's 200 Hz,
# the controller's law as one update at its 1 kHz): the same draws, the
# same bounds, so that the two sweeps compare the forms sample by sample
# (docs/performance.md, "Sampled forms").
scenario: realistic
overrides:
  duration: 8.0
  loop: {observer_form: sampled, controller_form: sampled}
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
