# UR5, camera on the hand (eye-in-hand), four points of a 10 cm square on the floor:
# classical image-based visual servoing (the baseline every visual-servoing user knows).
#
# The task is the textbook one: bring the image of the square to the image seen at a desired
# pose ("teach by showing": reference.configuration), from a pose 0.1-0.2 rad away in every
# joint (the square starts ~150 px RMS off its goal). The controller is calibrated (it believes
# the true intrinsics, hand-eye pose and target), uses the interaction matrix at the current
# features with the model's depths, and drives an ideal velocity-controlled arm
# (velocity_servo). Then e = s - s* decays as exp(-K_k t) and every point moves on a straight
# image line (checked by tests/test_point_ibvs.py): after 8 s the RMS point error is ~0.05 px.
name: ur5_eye_in_hand_point_ibvs
description: >-
  UR5, eye-in-hand camera, four image points: classical IBVS (current interaction matrix,
  model depths) on an ideal velocity-controlled arm.

robot:
  source: ur5
  target_frame: tool0            # (the sphere's frame; unused by an image-point target)
  q0: [0.1, -1.28, 1.7, -1.87, -1.67, 0.2]

camera:
  focal: [600.0, 600.0]          # px
  principal_point: [320.0, 240.0]
  image_bounds: [[0, 640], [0, 480]]
  mount:                         # the camera on the flange, 5 cm out along its axis
    frame: tool0
    rotation: [[z, 0]]           # tool0 -> camera: the optical axis is tool0's z
    position: [0.0, 0.0, 0.05]   # optical centre in tool0 [m]

target:
  type: points
  square: 0.1                    # side [m]: corners (+-5 cm, +-5 cm, 0) in the target frame
  mount:
    frame: universe              # fixed in the world, 30 cm below the base
    rotation: [[x, 180]]         # facing up, toward the camera
    offset: [0.61, 0.11, -0.3]

reference:
  type: set_point
  configuration: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]   # the image seen here is the goal

kinematic_loop:
  type: point_ibvs
  params:
    K_k: 1.0                     # 1/s
    interaction: current
    depth: model

dynamic_loop:
  type: velocity_servo

simulation:
  duration: 8.0
  integrator: adaptive
  metrics_window: 1.0
