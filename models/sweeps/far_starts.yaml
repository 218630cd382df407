# Engaging far from the path (docs/controller.md, "Start-up"): the arm
# starts with slew within ±8°, wrist_pitch within ±15° and tool_roll within
# ±60° of the path's first pose (joints: slew, lift, tilt, wrist_roll,
# wrist_pitch, tool_roll); the paper's initial estimate. Within the speed
# and effort limits, and tracking the lap to 0.1 mm. From a start that sees
# only 3 landmarks the observer converges in ~1.7 s and the transition to
# the path takes up to ~2 s, so the lap waits 5 s here (the paper scenario:
# 3 s) and the runs last 10 s. Many starts in this box see fewer than 3
# landmarks (slew 8° alone sees none): they end lost_landmarks, which is a
# success of the status, not of the start (docs/controller.md).
scenario: paper
overrides: {duration: 10.0, trajectory: {start_s: 5.0}}
samples: 200
seed: 3
vary:
  arm.initial_joint_offset_deg:
    uniform_box: {center: [0, 0, 0, 0, 0, 0],
                  half_width: [8, 0, 0, 0, 15, 60]}
success:
  joints.peak_speed_fraction: {max: 1.0}
  torque.peak_demand_fraction: {max: 1.0}
  tracking.rms_position_error_m: {max: 1.0e-4}
  tracking.engaged_estimation_error_deg: {max: 1.0}
  tracking.engaged_estimation_error_m: {max: 0.01}
