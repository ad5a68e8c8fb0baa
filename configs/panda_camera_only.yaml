# Panda (fingers locked): the indirect adaptive cascade on an example-robot-data arm.
#
# What is KNOWN: the arm's kinematics (URDF), so the camera-only parameterization applies
# (docs/math.md §2(i)): the controller adapts only the camera, a_perp = beta [fa_x R[0], fa_y R[1]]
# (6 numbers) and a_z = beta R[2] (3 numbers).
# What is ADAPTED: the camera (rotation, focal length, beta) through a_perp and a_z, and the
# 43 base inertial parameters of the arm (Slotine-Li, regressor: base).
# What is WRONG at t = 0 (stated by meaning under `prior:`, so vservo computes the vectors in
# this run's own parameterization and basis, the same on every machine): the prior camera is
# the true one rotated by 45 deg about the world axis (0.3, 1, 0.2) through its optical centre,
# with a focal length 20 % too long and beta = 1/(r sqrt(pi) f_prior) from the known sphere
# radius r (so beta fa and hence |a_perp| are right, and the focal error shows as
# |a_z0| = beta / 1.2). The inertial prior is 1.25 x the nominal (= true) base parameters: every
# link 25 % too heavy.
#
# Eye-to-hand camera 1.49 m from the target, looking at the target's initial position
# (rotation: look_at), so the target stays near the image centre over the whole reference;
# the reference moves the centroid by ~±45 px and the area by ±15 % (depth ±7 %).
# Gains were tuned for this scene, honestly: with the paper's values (K_k 2, gamma_perp ~0.6)
# the image error creeps at 1-2 px for 20 s, even with computed torque in place of Slotine-Li
# (so it is the kinematic loop's adaptation that is slow, not the dynamic loop). K_k 5, K_o 8,
# gamma_perp 3 and gamma_z 2e-5 (small because a_c ~ 205 px enters as a_c^3/2) give
# RMS |e_xy| ~0.4 px and |e_a| ~0.1 px over the last 5 s of the 20 s run; the estimates converge
# only partly (no persistent excitation). Checked by tests/test_arm_configs.py, and for margin
# (the same verdict under 1e-6 perturbations of q0 and the priors) by tests/test_robustness.py.
name: panda_camera_only
description: >-
  Panda (fingers locked), eye-to-hand camera: indirect adaptive IBVS (camera-only parameterization,
  prior camera rotated by 45 deg and focal 20 % off) in cascade with base-parameter Slotine-Li.

robot:
  source: panda
  target_frame: panda_hand
  target_offset: [0, 0, 0.1]   # sphere centre in the panda_hand frame [m]
  locked_joints: [panda_finger_joint1, panda_finger_joint2]   # fingers fixed (neutral)
  q0: [0, -0.4, 0, -2.2, 0, 1.9, 0.8]
  v0: [0, 0, 0, 0, 0, 0, 0]
  # K_D below is per joint: the wrist links are light (M's smallest eigenvalue ~0.006 kg m^2),
  # and 10 N m s/rad there would put a pole near the RK4 1 ms stability limit.

camera:
  focal: [600.0, 600.0]          # px
  principal_point: [0.0, 0.0]
  image_bounds: [[-320.0, 320.0], [-240.0, 240.0]]
  position: [1.7539, 0.4, 1.0521]     # target(q0) + [1.3, 0.4, 0.6] [m]
  rotation: {look_at: target}   # the optical axis through the target at q0

target:
  radius: 0.02                   # m

reference:                       # starts at the initial features: p_d(0) = p_v(0)
  offset: initial
  terms:
    - amplitude: [30, 30, 30.7]
      omega: [0.5, 0.5, 0.3]
      phase: [0.0, 1.6, 0.0]
    - amplitude: [15, -15, 0]
      omega: [0.8, 0.8, 0.0]
      phase: [0.0, 0.0, 0.0]

kinematic_loop:
  type: indirect_adaptive_ibvs
  prior:                         # the true camera turned 45 deg about the world axis (0.3, 1, 0.2)
    rotate: {axis: [0.3, 1, 0.2], angle: 45, frame: world}   # through its optical centre,
    focal_scale: 1.2             # a focal length 20 % too long,
    beta: radius                 # and beta from the known sphere radius and that focal
  params:
    parameterization: camera_only
    K_k: 5.0
    K_o: 8.0
    gamma_perp: 3.0
    gamma_z: 2.0e-5

dynamic_loop:
  type: slotine_li
  prior: {from: nominal, scale: 1.25}   # every link 25 % too heavy
  params:
    regressor: base              # 43 identifiable combinations of the inertial parameters
    K_D: [10, 10, 10, 10, 2, 2, 1]
    gamma_d: 0.5

simulation:
  duration: 20.0
  integrator: adaptive       # error-controlled dopri5 (rtol 1e-5); or: rk4 with dt: 0.001,
                             # the same figures to 1e-3 px, 5-10x slower
  record_dt: 0.01
  metrics_window: 5.0
