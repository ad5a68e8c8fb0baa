# an RK4 step of 1e-12 s (3e13 steps)
# The paper's Section 4 experiment, as reconstructed in docs/paper-scenario.md:
# a 3R arm (robots/paper_3r.urdf) watched by a fixed camera 1 m above the shoulder, looking
# down; the controller starts with a camera prior rotated by 120 degrees.
name: paper_3r
description: >-
  Indirect adaptive IBVS (observer + projection) in cascade with Slotine-Li adaptive
  torque control on the paper's 3R arm; camera above the arm, prior rotated by 120 deg.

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

dynamic_loop:
  type: slotine_li
  basis:                                    # the paper's 6 parameters (checked at load)
    a_d0: [I_z1, "m2*lc2^2+I2+m3*l2^2", "m3*lc3^2+I3", "m3*l2*lc3", "g*(m2*lc2+m3*l2)", "g*m3*lc3"]
  params:
    regressor: paper_3r                     # the paper's 6 parameters
    a_d0: [0.166, 0.302, 0.011, 0.0114, 10.36, 0.4136]
    K_D: 2.0
    gamma_d: 1.0

simulation:
  duration: 30.0
  dt: 1.0e-12
  integrator: rk4       # error-controlled dopri5 (rtol 1e-5); or: rk4 with dt: 0.001,
                             # the same figures to 1e-3 px, 5-10x slower
  record_dt: 0.01
  metrics_window: 10.0
