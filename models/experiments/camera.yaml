# The camera behind the VI advantage (issue 29; docs/camera.md): the
# hydraulic arm's visual-inertial hybrid scheme against the encoders'
# schemes, with three camera models x two latencies x two machines.
#   drake-vio compare models/experiments/camera.yaml --out DIR --jobs 1
# Camera models (the figure's level): 0 projected points (visibility:
# point, today's sensor), 1 projected tags (visibility: tag: whole tag in
# both images, unhidden by the arm), 2 rendered and detected tags
# (stereo.model: rendered). All three see the same 640x480, 15 Hz camera
# (focal 350 px: realistic's field of view) and the same twelve ground
# tags (realistic_rendered's layout: realistic's six leave a rendered
# camera without landmarks from t = 5 s); the projected models' pixel and
# disparity noise are the rendered model's assumed 0.15 / 0.2 px. Groups:
# the rigid hydraulic arm and the 4 Hz jib (with hydraulic.yaml's jib
# gains), each at latency 0 and 60 ms (stereo.latency_s).
# The encoders' schemes are the plain encoders, the joint-space baseline
# and, on the jib, the encoders with the sag compensated from the tilt
# pressures (proprioceptive_compensated, docs/arm.md §7; on a rigid arm it
# is the plain encoders, so the rigid conditions leave it out).
# A rendered hydraulic run costs about 3x a projected one: 3 seeds.
scenario: hydraulic
seeds: 3
seed: 0
overrides:
  # The camera every condition shares (conditions set its model).
  stereo:
    rate_hz: 15.0
    width_px: 640
    height_px: 480
    focal_px: 350.0
    principal_point_px: [320.0, 240.0]
    pixel_noise_px: 0.15
    disparity_noise_px: 0.2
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
methods:
  vi_hybrid: {}
  proprioceptive: {loop: {feedback: proprioceptive}}
  joint_space_ik: {loop: {controller_law: joint_space_ik}}
  proprioceptive_compensated: {loop: {feedback: proprioceptive_compensated}}
# The report's claim (docs/compare.md, "The headline"): the paper's scheme
# against the schemes that take the pose from the encoders, for each
# camera model, latency and machine.
headline:
  method: vi_hybrid
  against: [proprioceptive, joint_space_ik, proprioceptive_compensated]
  metric: tracking_position
conditions:
  rigid_point_0ms:
    methods: &rigid [vi_hybrid, proprioceptive, joint_space_ik]
    group: rigid, latency 0 ms
    level: 0.0
    overrides:
      stereo: {model: projected, visibility: point, latency_s: 0.0}
  rigid_tag_0ms:
    methods: *rigid
    group: rigid, latency 0 ms
    level: 1.0
    overrides:
      stereo: {model: projected, visibility: tag, latency_s: 0.0}
  rigid_rendered_0ms:
    methods: *rigid
    group: rigid, latency 0 ms
    level: 2.0
    overrides:
      stereo:
        {model: rendered, visibility: tag, latency_s: 0.0,
         image_noise: {grey_sigma: 3.0, blur_px: 0.8}}
  rigid_point_60ms:
    methods: *rigid
    group: rigid, latency 60 ms
    level: 0.0
    overrides:
      stereo: {model: projected, visibility: point, latency_s: 0.06}
  rigid_tag_60ms:
    methods: *rigid
    group: rigid, latency 60 ms
    level: 1.0
    overrides:
      stereo: {model: projected, visibility: tag, latency_s: 0.06}
  rigid_rendered_60ms:
    methods: *rigid
    group: rigid, latency 60 ms
    level: 2.0
    overrides:
      stereo:
        {model: rendered, visibility: tag, latency_s: 0.06,
         image_noise: {grey_sigma: 3.0, blur_px: 0.8}}
  jib_point_0ms:
    group: jib, latency 0 ms
    level: 0.0
    overrides:
      stereo: {model: projected, visibility: point, latency_s: 0.0}
      arm: {flexibility: {mode_hz: 4.0, damping_ratio: 0.02}}
      controller:
        k_c: [48.0, 48.0, 48.0, 100.0]
        k_d: 10.0
        gamma: 6.0
        integral: {k_i: 2.0, k_i_attitude: 2.0}
  jib_tag_0ms:
    group: jib, latency 0 ms
    level: 1.0
    overrides:
      stereo: {model: projected, visibility: tag, latency_s: 0.0}
      arm: {flexibility: {mode_hz: 4.0, damping_ratio: 0.02}}
      controller:
        k_c: [48.0, 48.0, 48.0, 100.0]
        k_d: 10.0
        gamma: 6.0
        integral: {k_i: 2.0, k_i_attitude: 2.0}
  jib_rendered_0ms:
    group: jib, latency 0 ms
    level: 2.0
    overrides:
      stereo:
        {model: rendered, visibility: tag, latency_s: 0.0,
         image_noise: {grey_sigma: 3.0, blur_px: 0.8}}
      arm: {flexibility: {mode_hz: 4.0, damping_ratio: 0.02}}
      controller:
        k_c: [48.0, 48.0, 48.0, 100.0]
        k_d: 10.0
        gamma: 6.0
        integral: {k_i: 2.0, k_i_attitude: 2.0}
  jib_point_60ms:
    group: jib, latency 60 ms
    level: 0.0
    overrides:
      stereo: {model: projected, visibility: point, latency_s: 0.06}
      arm: {flexibility: {mode_hz: 4.0, damping_ratio: 0.02}}
      controller:
        k_c: [48.0, 48.0, 48.0, 100.0]
        k_d: 10.0
        gamma: 6.0
        integral: {k_i: 2.0, k_i_attitude: 2.0}
  jib_tag_60ms:
    group: jib, latency 60 ms
    level: 1.0
    overrides:
      stereo: {model: projected, visibility: tag, latency_s: 0.06}
      arm: {flexibility: {mode_hz: 4.0, damping_ratio: 0.02}}
      controller:
        k_c: [48.0, 48.0, 48.0, 100.0]
        k_d: 10.0
        gamma: 6.0
        integral: {k_i: 2.0, k_i_attitude: 2.0}
  jib_rendered_60ms:
    group: jib, latency 60 ms
    level: 2.0
    overrides:
      stereo:
        {model: rendered, visibility: tag, latency_s: 0.06,
         image_noise: {grey_sigma: 3.0, blur_px: 0.8}}
      arm: {flexibility: {mode_hz: 4.0, damping_ratio: 0.02}}
      controller:
        k_c: [48.0, 48.0, 48.0, 100.0]
        k_d: 10.0
        gamma: 6.0
        integral: {k_i: 2.0, k_i_attitude: 2.0}
