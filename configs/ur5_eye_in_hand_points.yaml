# UR5, camera on the hand (eye-in-hand), four points of a 10 cm square on the floor, with an
# UNCALIBRATED camera: the adaptive depth-independent interaction-matrix scheme (Liu et al.,
# IEEE T-RO 2006, eye-in-hand form; docs/math.md §9) in cascade with adaptive Slotine-Li.
#
# What is KNOWN: the arm's kinematics (URDF) and the target's points in the world. What is
# WRONG at t = 0 and ADAPTED: the camera's intrinsics (focal 20 % / 15 % long, principal point
# 20 px / 15 px off) and its hand-eye pose (rotated 15 deg about the optical axis and 5 deg about
# x; centre 2 cm off), all inside the 3x4 matrix M = K [R_cf | -R_cf c_f] (11 estimated entries,
# m_34 fixed for the scale), and the arm's 36 base inertial parameters (every link 25 % heavy).
# The task is the scene of ur5_eye_in_hand_point_ibvs.yaml: the image seen at the desired
# configuration, from 0.1-0.2 rad away in every joint (147 px RMS point error).
#
# Measured (20 s, adaptive dopri5): 147 px -> 0.218 px RMS point error over the last 5 s, peak
# torques within the URDF limits (46 N m on the shoulder), the relative error of M from 1.03
# to 0.52: better, not exact (a set-point task does not excite every entry). K_k is the rate
# near the start of the preconditioned law; 2-5 converge too (0.26-0.07 px). With 4 points on 6
# joints the law's equilibrium set g = 0 contains e != 0 unless M is exact, so convergence is
# local (docs/math.md §9). Checked by tests/test_adaptive_point_ibvs.py and, for margin, by
# tests/test_robustness.py.
name: ur5_eye_in_hand_points
description: >-
  UR5, eye-in-hand uncalibrated camera (wrong intrinsics and hand-eye rotation), four image
  points: adaptive depth-independent IBVS in cascade with base-parameter Slotine-Li.

robot:
  source: ur5
  target_frame: tool0            # (the sphere's frame; unused by an image-point target)
  q0: [0.1, -1.28, 1.7, -1.87, -1.67, 0.2]

camera:                          # the TRUE camera
  focal: [600.0, 600.0]
  principal_point: [320.0, 240.0]
  image_bounds: [[0, 640], [0, 480]]
  mount: {frame: tool0, rotation: [[z, 0]], position: [0.0, 0.0, 0.05]}

target:
  type: points
  square: 0.1
  mount: {frame: universe, rotation: [[x, 180]], offset: [0.61, 0.11, -0.3]}

reference:
  type: set_point
  configuration: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]

kinematic_loop:
  type: adaptive_point_ibvs
  params:                        # the prior camera (what the controller starts from)
    focal: [720.0, 690.0]
    principal_point: [300.0, 255.0]
    rotation: [[z, 15], [x, 5]]  # hand -> camera
    position: [0.0, 0.0, 0.03]   # optical centre in tool0 [m]
    K_k: 3.0                     # 1/s: about the rate near the start (preconditioned, §9)
    gamma: 10.0                  # the balanced diagonal [10]*8 + [10 / (720 * 690)]*3
    K_p: 1.0

dynamic_loop:
  type: slotine_li
  prior: {from: nominal, scale: 1.25}
  params:
    regressor: base
    K_D: 10.0
    gamma_d: 0.5

simulation:
  duration: 20.0
  integrator: adaptive
  metrics_window: 5.0
