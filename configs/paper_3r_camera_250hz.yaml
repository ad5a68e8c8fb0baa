# The paper's scenario (configs/paper_3r.yaml: the same arm, camera, 120 deg prior and gains)
# seen by a 250 Hz camera whose frames arrive one frame (4 ms) after capture, controlled at
# 1 kHz. Four options are on (docs/sampled-data.md):
#   structure: camera_angle     the kinematic estimates kept on the paper 3R's physical set
#                               (one camera angle for both links, link scales and depth
#                               parameters at least 0.9 x the prior's); with it alone the run
#                               converges (0.298 px), without it the three below are all
#                               needed (0.923 px, 75 N.m) and any one off diverges;
#   adaptation_bandwidth: 300   the Slotine-Li update bounded as in paper_3r_controller_1khz;
#   kinematic_lag: latency      the kinematic loop runs 4 ms in the past, on the encoders of
#                               that time, so its observer compares a frame with the joint
#                               motion of the same instant; its u is extrapolated by L u_dot;
#   frame_prediction: model     between frames, the frame is carried to the loop's time along
#                               the measured joint motion with the loop's own Jacobian.
#
#   vservo run paper_3r_camera_250hz.yaml
name: paper_3r_camera_250hz
description: >-
  The paper scenario (prior rotated by 120 deg, the paper's gains) with a 250 Hz camera and one
  frame of latency, a 1 kHz controller, the kinematic estimates kept on their physical set,
  the kinematic loop lagged to the frames' time, frames predicted between captures, and
  Slotine-Li with a bounded adaptation bandwidth.

robot:                       # the plant (truth)
  source: paper_3r           # robots/paper_3r.urdf
  target_frame: target       # sphere centre at the tip of link 3
  q0: [0.0, -0.7853981633974483, 1.5707963267948966]   # [0, -pi/4, pi/2] rad
  v0: [0.0, 0.0, 0.0]

camera:                      # the true camera: p_cam = R (p_b - p_bc)
  focal: [581.816, 581.816]  # f * alpha = 0.008 m * 72727 px/m
  principal_point: [0.0, 0.0]
  position: [0.0, 0.0, 1.0]  # 1 m above the shoulder
  rotation: [[x, 180.0], [z, 0.0]]   # R = R_x(pi) R_z(phi), true phi = 0

target:
  beta: 0.1                  # a_c = (beta z_c)^-2; radius = 1/(sqrt(pi) f alpha beta) = 9.70 mm

reference:                   # p_d(t) = offset + sum_k amplitude sin(omega t + phase)
  offset: [210.0, -60.0, 95.0]
  terms:
    - amplitude: [30.0, 30.0, 3.0]
      omega: [0.6283185307179586, 0.6283185307179586, 0.1]    # pi/5, pi/5, 0.1 rad/s
      phase: [0.0, 1.6, 0.0]
    - amplitude: [30.0, 30.0, 0.0]
      omega: [0.9424777960769379, 0.9424777960769379, 0.0]    # 1.5 pi/5 rad/s
      phase: [0.0, 1.6, 0.0]

kinematic_loop:
  type: indirect_adaptive_ibvs
  basis:                     # the paper's numbers below are in this basis (checked at load)
    a_perp0: ["beta*fa*l2*cos(phi)", "beta*fa*l3*cos(phi)", "beta*fa*l2*sin(phi)", "beta*fa*l3*sin(phi)"]
    a_z0: ["beta*l2", "beta*l3"]
  params:
    parameterization: {type: paper_3r, placement: above}   # 4 + 2 parameters
    a_perp0: [-5.67, -4.35, 9.82, 7.53]     # prior: phi_hat = 2 pi / 3
    a_z0: [0.027, 0.021]
    p_xyo0: [210.0, 0.0]
    K_k: 2.0
    K_o: 4.0
    gamma_perp: [0.6, 0.6, 0.2, 0.2]        # 0.2 blockdiag(3 I2, I2)
    gamma_z: [3.0e-6, 6.0e-6]               # 3e-6 diag(1, 2)
    bounds_perp: [2.0, 28.28]
    bounds_z: [0.03, 0.13]
    projection: euclidean
    az_law: corrected
    structure: {type: camera_angle, min_fraction: 0.9}   # the option (see above)

dynamic_loop:
  type: slotine_li
  basis:                                    # the paper's 6 parameters (checked at load)
    a_d0: [I_z1, "m2*lc2^2+I2+m3*l2^2", "m3*lc3^2+I3", "m3*l2*lc3", "g*(m2*lc2+m3*l2)", "g*m3*lc3"]
  params:
    regressor: paper_3r                     # the paper's 6 parameters
    a_d0: [0.166, 0.302, 0.011, 0.0114, 10.36, 0.4136]
    K_D: 2.0
    gamma_d: 1.0
    adaptation_bandwidth: 300.0          # rad/s: the sampled-data option (see above)

sensing:
  frame_rate: 250.0          # Hz
  latency_frames: 1          # each frame arrives 4 ms after it was taken

simulation:
  duration: 30.0
  integrator: adaptive       # the plant between controller ticks (dopri5, rtol 1e-5)
  record_dt: 0.01
  metrics_window: 10.0
  controller_rate: 1000.0    # Hz: the digital controller
  kinematic_lag: latency     # = the camera latency, 4 ms
  frame_prediction: model
