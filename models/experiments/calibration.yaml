# The paper's argument, measured (docs/compare.md): visual-inertial
# feedback against proprioceptive task-space control when the controller's
# model of the arm is miscalibrated, and what the VI scheme's own
# calibration (extrinsics, landmark map) costs it. Realistic sensors.
#   drake-vio compare models/experiments/calibration.yaml --out DIR
# Every cell draws the same 20 seeds and, per seed, the same random signs.
# The VI scheme's own calibration errors enter only the two VI methods
# (the proprioceptive loops do not read the estimate): those conditions
# name their methods, so 560 of the 4 x 8 x 20 runs are made.
# The varied fields keep their old spelling (controller.model_errors.*,
# observer.extrinsic_error.*, now under loop.calibration; both are read):
# a varied field's name is its runs.csv column, which stays as it was.
scenario: realistic
seeds: 20
seed: 0
methods:                                          # (drake_vio/loop.py)
  vi_hybrid: {}                                   # the paper's scheme
  vi_invariant_ekf: {loop: {estimator: invariant_ekf}}  # VI + InEKF
  proprioceptive: {loop: {feedback: proprioceptive}}
  joint_space_ik: {loop: {controller_law: joint_space_ik}}  # IK + Drake's IDC
# The report's claim (docs/compare.md, "The headline"): the paper's scheme
# against the two that take the pose from the encoders, per model error
# (the VI calibration conditions have no such cells, so no claim).
headline:
  method: vi_hybrid
  against: [proprioceptive, joint_space_ik]
  metric: tracking_position
conditions:
  exact:
    group: [link lengths, joint offsets, VI calibration]
    level: 0.0
  link_0.5pct:
    group: link lengths
    level: 0.5                                    # %
    vary:
      controller.model_errors.link_length_fraction:
        {random_signs: {magnitude: 0.005, size: 6}}
  link_1pct:
    group: link lengths
    level: 1.0
    vary:
      controller.model_errors.link_length_fraction:
        {random_signs: {magnitude: 0.01, size: 6}}
  link_2pct:
    group: link lengths
    level: 2.0
    vary:
      controller.model_errors.link_length_fraction:
        {random_signs: {magnitude: 0.02, size: 6}}
  joints_0.25deg:
    group: joint offsets
    level: 0.25                                   # degrees
    vary:
      controller.model_errors.joint_offset_deg:
        {random_signs: {magnitude: 0.25, size: 6}}
  joints_0.5deg:
    group: joint offsets
    level: 0.5
    vary:
      controller.model_errors.joint_offset_deg:
        {random_signs: {magnitude: 0.5, size: 6}}
  vi_extrinsic_1mm_0.1deg:
    group: VI calibration
    level: 1.0                                    # mm (and 0.1 deg)
    methods: [vi_hybrid, vi_invariant_ekf]
    vary:                                         # ±0.577 mm, ±0.0577 deg
      observer.extrinsic_error.position_m:        # per axis: norms 1 mm,
        {random_signs: {magnitude: 0.000577, size: 3}}   # 0.1 deg
      observer.extrinsic_error.rpy_deg:
        {random_signs: {magnitude: 0.0577, size: 3}}
  vi_map_2mm:
    group: VI calibration
    level: 2.0                                    # mm RMS per landmark
    methods: [vi_hybrid, vi_invariant_ekf]
    overrides: {loop: {calibration: {landmark_map_error_m: 0.002}}}
