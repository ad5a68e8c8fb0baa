# UR5, fixed camera watching the hand (eye-to-hand), four points of a 10 cm square on the tool:
# classical image-based visual servoing, the eye-to-hand counterpart of
# ur5_eye_in_hand_point_ibvs.yaml.
#
# The camera hangs 0.9 m above the base looking down; the square rides the flange, 10 cm out,
# facing the camera (about 0.75 m away). The goal is the image seen at the desired joint
# configuration; the arm starts 0.1-0.2 rad away in every joint (~63 px RMS off). The calibrated
# controller uses the interaction matrix at the current features with the model's depths and
# the relative camera twist of an eye-to-hand mount (the target moves, the camera does not),
# and computed torque on the true model tracks its joint-velocity reference: e decays as
# exp(-K_k t) (tests/test_point_ibvs.py).
name: ur5_eye_to_hand_points
description: >-
  UR5, eye-to-hand camera, four image points on the tool: classical IBVS (current interaction
  matrix, model depths) in cascade with computed torque.

robot:
  source: ur5
  target_frame: tool0            # (the sphere's frame; unused by an image-point target)
  q0: [0.1, -1.28, 1.7, -1.87, -1.67, 0.2]

camera:
  focal: [600.0, 600.0]          # px
  principal_point: [320.0, 240.0]
  image_bounds: [[0, 640], [0, 480]]
  rotation: [[x, 180]]           # fixed in the world: world -> camera, looking down
  position: [0.6, 0.1, 0.9]      # optical centre [m]

target:
  type: points
  square: 0.1                    # side [m]
  mount:
    frame: tool0                 # on the flange
    rotation: [[x, 180]]         # target -> tool0: facing back up the tool axis, to the camera
    offset: [0.0, 0.0, 0.1]

reference:
  type: set_point
  configuration: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]

kinematic_loop:
  type: point_ibvs
  params:
    K_k: 1.0
    interaction: current
    depth: model

dynamic_loop:
  type: computed_torque
  params:
    K_v: 20.0                    # 1/s on the joint-velocity error

simulation:
  duration: 8.0
  integrator: adaptive
  metrics_window: 1.0
