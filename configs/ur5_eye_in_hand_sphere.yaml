# UR5, camera on the hand (eye-in-hand), the paper's sphere target fixed in the world: the
# paper's indirect adaptive IBVS with an uncalibrated hand-eye rotation, in cascade with
# base-parameter Slotine-Li.
#
# The camera rides tool0, 5 cm out along its axis; it looks down at a 1 cm sphere 0.55 m below
# it on the table (the point of ur5_eye_in_hand_point_ibvs.yaml), ~450 px² in the image.
# The arm starts 0.05-0.1 rad away in every joint (the sphere ~68 px off centre), and the
# reference is the paper's kind: a sum of sines over centroid and area, from the first image.
# The features' Jacobian is J* = β a^½ (K⊥ − (p_xy − O) K_z) J_r with J_r the sphere's
# Jacobian relative to tool0 (docs/math.md §9): the camera_only parameterization adapts
# a_perp = β [fa_x R_cf[0], fa_y R_cf[1]] and a_z = β R_cf[2] with R_cf the hand-eye rotation.
# What is WRONG at t = 0 (by meaning under `prior:`): the hand-eye rotation is off by 15 deg
# about the camera axis (0.3, 1, 0.2), the focal length 20 % long and beta from it; every link
# 25 % heavy. Gains: ur5_camera_only.yaml's kinematic ones, gamma_z scaled for the area (it
# enters as a^(3/2)), and K_D 30: with K_D 10 (and a 2 cm sphere, ~1800 px²) a 0.2 s torque
# transient of 360 N·m exceeds the shoulder's effort limit. Measured (20 s): RMS |e_xy|
# 0.33 px and |e_a| 0.35 px² over the last 5 s, peak |τ| 35 N·m (gravity at t = 0).
name: ur5_eye_in_hand_sphere
description: >-
  UR5, eye-in-hand camera, sphere fixed in the world: indirect adaptive IBVS (camera_only
  on the hand frame, hand-eye rotation 15 deg and focal 20 % off) in cascade with
  base-parameter Slotine-Li.

robot:
  source: ur5
  target_frame: universe           # the sphere does not move: fixed in the world
  target_offset: [0.61, 0.11, -0.3]
  q0: [0.05, -1.25, 1.65, -1.92, -1.62, 0.1]

camera:
  focal: [600.0, 600.0]            # px
  principal_point: [0.0, 0.0]
  image_bounds: [[-320.0, 320.0], [-240.0, 240.0]]
  mount:
    frame: tool0                   # on the hand
    rotation: [[z, 0]]             # tool0 -> camera: the optical axis along the tool axis
    position: [0.0, 0.0, 0.05]     # optical centre in tool0 [m]

target:
  radius: 0.01                     # m

reference:                         # starts at the initial features
  offset: initial
  terms:
    - amplitude: [30, 30, 40]
      omega: [0.5, 0.5, 0.3]
      phase: [0.0, 1.6, 0.0]

kinematic_loop:
  type: indirect_adaptive_ibvs
  prior:                           # the true hand-eye rotation turned 15 deg about the camera's
    rotate: {axis: [0.3, 1, 0.2], angle: 15, frame: camera}   # axis (0.3, 1, 0.2),
    focal_scale: 1.2               # a focal length 20 % too long,
    beta: radius                   # and beta from the known radius and that focal
  params:
    parameterization: camera_only
    K_k: 5.0
    K_o: 8.0
    gamma_perp: 3.0
    gamma_z: 1.0e-6

dynamic_loop:
  type: slotine_li
  prior: {from: nominal, scale: 1.25}
  params:
    regressor: base
    K_D: 30.0
    gamma_d: 0.5

simulation:
  duration: 20.0
  integrator: adaptive
  record_dt: 0.01
  metrics_window: 5.0
