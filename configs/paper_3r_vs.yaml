# Unit-vector variable-structure IBVS (docs/math.md §5) on the paper's Section 4 scenario.
# Known: the arm's kinematics and that the camera looks along the vertical; nominal camera
# angle phi0 = 30 deg (true 0), f*alpha = 500 px (true 581.8), beta = 0.08 (true 0.1).
# Adapted: nothing; robustness comes from the modulation rho = rho0 + rho1 |nu_xy|. It needs
# cos(phi - phi0) > 0: with phi0: 120.0 (the paper's prior) it diverges.
name: paper_3r_vs
description: >-
  Unit-vector variable-structure IBVS (boundary layer epsilon, pre-rotation by the nominal
  camera angle, filtered centroid) in cascade with Slotine-Li on the paper's 3R arm.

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
  type: variable_structure_ibvs
  params:
    focal: 500.0             # nominal f*alpha [px] (true 581.816)
    beta: 0.08               # nominal beta (true 0.1)
    phi0: 30.0               # nominal camera angle [deg] (true 0)
    placement: above         # camera R = R_x(pi) R_z(phi), looking down
    k_xy: 1.0                # linear part [1/s]
    k_a: 2.0
    rho0: 10.0               # modulation rho = rho0 + rho1 |nu_xy| [px/s]
    rho1: 1.0
    epsilon: 0.5             # boundary layer of the unit vector [px]
    S_p: 1.0
    tau_f: 0.005             # centroid filter [s] (gives u-dot without image velocity)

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
  integrator: adaptive       # error-controlled dopri5 (rtol 1e-5); or: rk4 with dt: 0.001,
                             # the same figures to 1e-3 px, 5-10x slower
  record_dt: 0.01
  metrics_window: 10.0
