# Sphere and image points side by side on the UR5, eye-to-hand and eye-in-hand, all in cascade
# with the same adaptive dynamic loop (Slotine-Li, base parameters, every link's prior 25 %
# too heavy) from ur5_camera_only.yaml:
#
# - the sphere with the paper's scheme (indirect adaptive IBVS: uncalibrated camera, tracking
#   a moving reference in centroid and area) — the base, unchanged;
# - four points of a 10 cm square, classical IBVS (calibrated, interaction matrix at the
#   current features, model depths), regulating to the image seen at the base's q0 from a
#   start 0.1-0.2 rad away: the square on the tool watched by a fixed camera (eye-to-hand), or
#   on the floor watched by a camera on the flange (eye-in-hand);
# - the eye-in-hand points with the uncalibrated adaptive scheme (adaptive_point_ibvs: wrong
#   intrinsics and hand-eye rotation, as ur5_eye_in_hand_points.yaml);
# - the sphere eye-in-hand with the paper's scheme on the hand frame (hand-eye rotation and
#   focal wrong, as ur5_eye_in_hand_sphere.yaml; its dynamic loop has K_D 30, see there).
#
# The tasks differ (tracking vs regulation), so compare like with like: the point variants
# against each other, and the table's error columns per feature (sphere: e_xy and e_a; points:
# the RMS point error). Run: vservo compare compare_features.yaml
name: compare_features
description: >-
  UR5: the sphere with indirect adaptive IBVS (eye-to-hand and eye-in-hand), four image
  points with classical IBVS (eye-to-hand and eye-in-hand) and with uncalibrated adaptive
  IBVS (eye-in-hand), all in cascade with adaptive Slotine-Li.
base: ur5_camera_only.yaml

variants:
  sphere, eye-to-hand, indirect adaptive: {}

  points, eye-to-hand, classical IBVS:
    robot: {q0: [0.1, -1.28, 1.7, -1.87, -1.67, 0.2]}
    camera:
      __replace__: true
      focal: [600.0, 600.0]
      principal_point: [320.0, 240.0]
      image_bounds: [[0, 640], [0, 480]]
      rotation: [[x, 180]]
      position: [0.6, 0.1, 0.9]
    target:
      __replace__: true
      type: points
      square: 0.1
      mount: {frame: tool0, rotation: [[x, 180]], offset: [0.0, 0.0, 0.1]}
    reference:
      __replace__: true
      type: set_point
      configuration: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]
    kinematic_loop: {type: point_ibvs, params: {K_k: 1.0}}

  points, eye-in-hand, classical IBVS:
    robot: {q0: [0.1, -1.28, 1.7, -1.87, -1.67, 0.2]}
    camera:
      __replace__: true
      focal: [600.0, 600.0]
      principal_point: [320.0, 240.0]
      image_bounds: [[0, 640], [0, 480]]
      mount: {frame: tool0, rotation: [[z, 0]], position: [0.0, 0.0, 0.05]}
    target:
      __replace__: true
      type: points
      square: 0.1
      mount: {frame: universe, rotation: [[x, 180]], offset: [0.61, 0.11, -0.3]}
    reference:
      __replace__: true
      type: set_point
      configuration: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]
    kinematic_loop: {type: point_ibvs, params: {K_k: 1.0}}

  points, eye-in-hand, adaptive (uncalibrated):   # = ur5_eye_in_hand_points.yaml
    robot: {q0: [0.1, -1.28, 1.7, -1.87, -1.67, 0.2]}
    camera:
      __replace__: true
      focal: [600.0, 600.0]
      principal_point: [320.0, 240.0]
      image_bounds: [[0, 640], [0, 480]]
      mount: {frame: tool0, rotation: [[z, 0]], position: [0.0, 0.0, 0.05]}
    target:
      __replace__: true
      type: points
      square: 0.1
      mount: {frame: universe, rotation: [[x, 180]], offset: [0.61, 0.11, -0.3]}
    reference:
      __replace__: true
      type: set_point
      configuration: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]
    kinematic_loop:
      type: adaptive_point_ibvs
      params:                    # intrinsics and hand-eye rotation wrong
        focal: [720.0, 690.0]
        principal_point: [300.0, 255.0]
        rotation: [[z, 15], [x, 5]]
        position: [0.0, 0.0, 0.03]
        K_k: 3.0

  sphere, eye-in-hand, indirect adaptive:   # = ur5_eye_in_hand_sphere.yaml
    robot:
      target_frame: universe
      target_offset: [0.61, 0.11, -0.3]
      q0: [0.05, -1.25, 1.65, -1.92, -1.62, 0.1]
    camera:
      __replace__: true
      focal: [600.0, 600.0]
      principal_point: [0.0, 0.0]
      image_bounds: [[-320.0, 320.0], [-240.0, 240.0]]
      mount: {frame: tool0, rotation: [[z, 0]], position: [0.0, 0.0, 0.05]}
    target: {radius: 0.01}
    reference:
      __replace__: true
      offset: initial
      terms:
        - {amplitude: [30, 30, 40], omega: [0.5, 0.5, 0.3], phase: [0.0, 1.6, 0.0]}
    kinematic_loop:
      prior:
        __replace__: true
        rotate: {axis: [0.3, 1, 0.2], angle: 15, frame: camera}
        focal_scale: 1.2
        beta: radius
      params: {gamma_z: 1.0e-6}
    dynamic_loop: {params: {K_D: 30.0}}
