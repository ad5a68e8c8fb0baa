# A user-defined dynamic loop (examples/custom_controller.py registers "pd_gravity_integral")
# in cascade with the paper's kinematic loop on the paper's 3R arm and camera. The camera prior
# is rotated by 45 deg (a_perp0 = 0.8 * 15.127 * [cos, cos, sin, sin] 45 deg) rather than the
# paper's 120 deg: without a model-based feedforward, the 120 deg transient drives J*_hat
# close to singular (math.md §6).
#
# Run through the example script (which registers the class):
#     python examples/custom_controller.py
# For `vservo run`, name the class instead: `type: custom_controller:IntegralPDGravity` with
# examples/ on PYTHONPATH, or install it as an entry point of the group vservo.controllers.
name: custom_controller
description: >-
  PD + gravity + integral action (a user plugin) in cascade with indirect adaptive IBVS on the
  paper's 3R arm; camera prior rotated by 45 deg.

robot:
  source: paper_3r
  target_frame: target
  q0: [0.0, -0.7853981633974483, 1.5707963267948966]

camera:
  focal: [581.816, 581.816]
  principal_point: [0.0, 0.0]
  position: [0.0, 0.0, 1.0]
  rotation: [[x, 180.0], [z, 0.0]]

target:
  beta: 0.1

reference:
  offset: [210.0, -60.0, 95.0]
  terms:
    - amplitude: [30.0, 30.0, 3.0]
      omega: [0.6283185307179586, 0.6283185307179586, 0.1]
      phase: [0.0, 1.6, 0.0]
    - amplitude: [30.0, 30.0, 0.0]
      omega: [0.9424777960769379, 0.9424777960769379, 0.0]
      phase: [0.0, 1.6, 0.0]

kinematic_loop:
  type: indirect_adaptive_ibvs
  params:
    parameterization: {type: paper_3r, placement: above}
    a_perp0: [8.56, 8.56, 8.56, 8.56]
    a_z0: [0.027, 0.021]
    p_xyo0: [210.0, 0.0]
    K_k: 2.0
    K_o: 4.0
    gamma_perp: [0.6, 0.6, 0.2, 0.2]
    gamma_z: [3.0e-6, 6.0e-6]
    bounds_perp: [2.0, 28.28]
    bounds_z: [0.03, 0.13]

dynamic_loop:
  type: pd_gravity_integral        # registered by examples/custom_controller.py
  params:
    K_D: [5.0, 5.0, 0.5]           # per joint: link 3 is light (M's smallest eigenvalue ~0.01)
    K_I: 1.0

simulation:
  duration: 10.0
  integrator: rk4
  dt: 0.001
  record_dt: 0.01
  metrics_window: 2.0
