# outlier probability 2
# expect-key: sensing.outliers.probability
name: paper_3r
description: Indirect adaptive IBVS (observer + projection) in cascade with Slotine-Li
  adaptive torque control on the paper's 3R arm; camera above the arm, prior rotated
  by 120 deg.
robot:
  source: paper_3r
  target_frame: target
  q0:
  - 0.0
  - -0.7853981633974483
  - 1.5707963267948966
  v0:
  - 0.0
  - 0.0
  - 0.0
camera:
  focal:
  - 581.816
  - 581.816
  principal_point:
  - 0.0
  - 0.0
  position:
  - 0.0
  - 0.0
  - 1.0
  rotation:
  - - x
    - 180.0
  - - z
    - 0.0
target:
  beta: 0.1
reference:
  offset:
  - 210.0
  - -60.0
  - 95.0
  terms:
  - amplitude:
    - 30.0
    - 30.0
    - 3.0
    omega:
    - 0.6283185307179586
    - 0.6283185307179586
    - 0.1
    phase:
    - 0.0
    - 1.6
    - 0.0
  - amplitude:
    - 30.0
    - 30.0
    - 0.0
    omega:
    - 0.9424777960769379
    - 0.9424777960769379
    - 0.0
    phase:
    - 0.0
    - 1.6
    - 0.0
kinematic_loop:
  type: indirect_adaptive_ibvs
  params:
    parameterization:
      type: paper_3r
      placement: above
    a_perp0:
    - -5.67
    - -4.35
    - 9.82
    - 7.53
    a_z0:
    - 0.027
    - 0.021
    p_xyo0:
    - 210.0
    - 0.0
    K_k: 2.0
    K_o: 4.0
    gamma_perp:
    - 0.6
    - 0.6
    - 0.2
    - 0.2
    gamma_z:
    - 3.0e-06
    - 6.0e-06
    bounds_perp:
    - 2.0
    - 28.28
    bounds_z:
    - 0.03
    - 0.13
    projection: euclidean
    az_law: corrected
dynamic_loop:
  type: slotine_li
  params:
    regressor: paper_3r
    a_d0:
    - 0.166
    - 0.302
    - 0.011
    - 0.0114
    - 10.36
    - 0.4136
    K_D: 2.0
    gamma_d: 1.0
simulation:
  duration: 0.2
  integrator: rk4
  dt: 0.001
  record_dt: 0.01
  metrics_window: 10.0
sensing:
  frame_rate: 100
  outliers:
    probability: 2.0
    scale: 10
