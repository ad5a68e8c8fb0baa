# UR5, camera on the hand (eye-in-hand), a 12 x 6 cm rectangle on the floor servoed by its
# image moments (Chaumette, IEEE T-RO 2004): the centroid, the area and the orientation of the
# imaged region, s = [x_g, y_g, a, alpha] [px, px, px², rad].
#
# The scene and the start are those of ur5_eye_in_hand_point_ibvs.yaml (teach by showing: the
# goal is the image seen at reference.configuration), the target a rectangle instead of a
# square (a square's orientation is undefined: its second moments are isotropic). The loop is
# classical IBVS on the feature model's own interaction matrix (feature_ibvs, calibrated, model
# depths), so e = s - s* decays as exp(-K_k t); four features steer four of the camera's six
# degrees of freedom (the two tilts stay free, as with these four moments in the literature).
#
#   vservo run ur5_eye_in_hand_moments.yaml
name: ur5_eye_in_hand_moments
description: >-
  UR5, eye-in-hand camera, a rectangle's image moments (centroid, area, orientation):
  classical IBVS on the moments' interaction matrix on an ideal velocity-controlled arm.

robot:
  source: ur5
  target_frame: tool0            # (the sphere's frame; unused by a point target)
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
  points:                        # the rectangle's corners, in order around it [m]
    - [-0.06, -0.03, 0.0]
    - [0.06, -0.03, 0.0]
    - [0.06, 0.03, 0.0]
    - [-0.06, 0.03, 0.0]
  features: moments
  mount:
    frame: universe              # fixed in the world, 30 cm below the base
    rotation: [[x, 180]]         # facing up, toward the camera
    offset: [0.61, 0.11, -0.3]

reference:
  type: set_point
  configuration: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]   # the image seen here is the goal

kinematic_loop:
  type: feature_ibvs
  params:
    K_k: 1.0                     # 1/s

dynamic_loop:
  type: velocity_servo

simulation:
  duration: 8.0
  integrator: adaptive
  metrics_window: 1.0
