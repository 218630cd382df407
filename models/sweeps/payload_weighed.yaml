# A payload at the tool of the hydraulic machine (models/scenarios/
# hydraulic.yaml), 0-600 kg, unknown to the controller's model and weighed
# by the run itself at rest, from the lift and tilt pressures at the first
# encoder sample (loop.calibration.payload_weighed, docs/arm.md §6): the
# load's gravity is added to the torque demand, its inertia stays unknown
# to the law. 8 s: the hold, engagement and the first side of the square
# (lap window 3-8 s). Success is payload.yaml's.
#   drake-vio sweep models/sweeps/payload_weighed.yaml --out DIR --jobs 1
scenario: hydraulic
overrides:
  duration: 8.0
  loop: {calibration: {payload_weighed: true}}
samples: 16
seed: 5
vary:
  arm.payload.mass_kg: {uniform: [0.0, 600.0]}
  seed: {integers: [0, 1000000]}
success:
  tracking.rms_position_error_m: {max: 0.010}
  tracking.rms_attitude_error_deg: {max: 0.5}
  torque.peak_demand_fraction: {max: 1.0}
  joints.peak_speed_fraction: {max: 1.0}
  hydraulics.peak_force_demand_fraction.0: {max: 1.0}
  hydraulics.peak_force_demand_fraction.1: {max: 1.0}
  hydraulics.min_pressure_bar: {min: 1.0}
  hydraulics.peak_pressure_bar: {max: 220.0}
  hydraulics.spool_saturated_fraction: {max: 0.05}
  hydraulics.min_stroke_margin_m: {min: 0.010}
