# The estimators a user would pick (docs/compare.md), from random initial
# estimates (R̂(0) uniform on SO(3), p̂(0) within ±1 m), on ideal (`paper`)
# and realistic sensors; 8 s runs (engagement, then the first side).
#   drake-vio compare models/experiments/estimators.yaml --out DIR
# The table's convergence columns (attitude within 1°, position within
# 1 cm, for good) and each cell's summary.png (their ECDFs) compare them.
# The invariant EKF's P(0) states what its user knows of a random start:
# attitude 90° (1σ; nothing a linearized filter can say more), position
# 0.6 m (the ±1 m box). It runs with and without IMU bias states.
# A run succeeds when it ends ok and the estimate has converged (attitude
# within 1° and position within 1 cm, for good) within the 8 s.
scenario: paper
overrides: {duration: 8.0}
seeds: 20
seed: 1
success:
  observer.attitude_converged_s: {max: 8.0}
  observer.position_converged_s: {max: 8.0}
methods:                  # the estimator: loop.estimator (drake_vio/loop.py)
  hybrid: {}
  flow_only: {loop: {estimator: flow_only}}
  hybrid_kabsch: {observer: {initialization: kabsch}}
  invariant_ekf:
    loop: {estimator: invariant_ekf}
    observer:
      ekf: &p0 {attitude_sigma_deg: 90.0, position_sigma_m: 0.6}
  invariant_ekf_kabsch:
    loop: {estimator: invariant_ekf}
    observer: {ekf: *p0, initialization: kabsch}
  invariant_ekf_bias:
    loop: {estimator: invariant_ekf}
    observer:
      ekf: {attitude_sigma_deg: 90.0, position_sigma_m: 0.6,
            bias_states: true}
# The report's claim (docs/compare.md, "The headline"): how long the
# hybrid observer takes to bring 90 % of the random starts within 1°,
# beside its flow alone and the invariant EKF (both from the given start:
# a Kabsch start is within 1° from its first frame).
headline:
  method: hybrid
  against: [flow_only, invariant_ekf]
  metric: attitude_converged
  statistic: p90
conditions:
  ideal:
    group: sensors
    level: 0
    vary: &random_start
      observer.initial_rpy_deg: {uniform_so3: {}}
      observer.initial_position:
        uniform_box: {center: [3.6, 0.0, 1.0], half_width: [1.0, 1.0, 1.0]}
  realistic:
    group: sensors
    level: 1
    scenario: realistic
    vary: *random_start
