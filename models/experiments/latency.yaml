# Frame latency (docs/evidence.md, "Latency"): the realistic scenario
# with its frames delivered 0-120 ms after capture, stamped with their
# capture time (stereo.latency_s, docs/math.md §2.7), with the observer's
# IMU buffer (observer.replay_imu: true, the default) and without it
# (the frame moved to the present by extrapolating the IMU at constant
# omega, a from its arrival). 8 s runs (engagement, then the first side
# of the square), 3 seeds, the shipped initial estimate.
#   drake-vio compare latency --out DIR --jobs 1
scenario: realistic
overrides: {duration: 8.0}
seeds: 3
seed: 5
success:
  joints.peak_speed_fraction: {max: 1.0}
  torque.peak_demand_fraction: {max: 1.0}
methods:
  imu_buffer: {}
  no_buffer:
    observer: {replay_imu: false}
# The report's claim (docs/compare.md, "The headline"): what the IMU
# buffer saves in the estimate at each latency.
headline:
  method: imu_buffer
  against: no_buffer
  metric: estimate_position
conditions:
  L0: {group: latency, level: 0, overrides: {stereo: {latency_s: 0.0}}}
  L20: {group: latency, level: 20, overrides: {stereo: {latency_s: 0.02}}}
  L40: {group: latency, level: 40, overrides: {stereo: {latency_s: 0.04}}}
  L60: {group: latency, level: 60, overrides: {stereo: {latency_s: 0.06}}}
  L80: {group: latency, level: 80, overrides: {stereo: {latency_s: 0.08}}}
  L100: {group: latency, level: 100,
         overrides: {stereo: {latency_s: 0.10}}}
  L120: {group: latency, level: 120,
         overrides: {stereo: {latency_s: 0.12}}}
