"""What the world and the task are: the arm, the camera, what it sees, and the models a
controller may know.

* :mod:`~vservo.model.robot` — a Pinocchio model and the target point on it;
* :mod:`~vservo.model.camera` — the pinhole camera and the sphere's features ``[x, y, a]``;
* :mod:`~vservo.model.features`, :mod:`~vservo.model.mounts`, :mod:`~vservo.model.scene` —
  feature models of camera-frame points, camera and target mounted on robot frames, and the
  image-point scene they make;
* :mod:`~vservo.model.kinematic_regressors`, :mod:`~vservo.model.dynamic_regressors`,
  :mod:`~vservo.model.basis` — the linear parameterizations the adaptive loops estimate;
* :mod:`~vservo.model.reference` — the desired features over time.
"""
