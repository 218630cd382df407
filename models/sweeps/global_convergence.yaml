# Global convergence of the paper's closed loop (docs/sweep.md): the
# initial attitude estimate uniform on SO(3), the initial position estimate
# in a ±1 m box around the paper's, 8 s each. A sample succeeds when its
# status is ok and every bound below holds (a null = never: fails).
scenario: paper
overrides: {duration: 8.0}
samples: 1000
seed: 1
vary:
  observer.initial_rpy_deg: {uniform_so3: {}}
  observer.initial_position:
    uniform_box: {center: [3.6, 0.0, 1.0], half_width: [1.0, 1.0, 1.0]}
  seed: {integers: [0, 1000000]}
success:
  observer.attitude_converged_s: {max: 1.0}
  observer.position_converged_s: {max: 3.0}
  torque.peak_demand_fraction: {max: 1.0}
  joints.peak_speed_fraction: {max: 1.0}
  tracking.rms_position_error_m: {max: 1.0e-4}
  tracking.engaged_estimation_error_deg: {max: 1.0}
  tracking.engaged_estimation_error_m: {max: 0.01}
