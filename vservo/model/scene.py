"""An image-point scene: a planar point target seen by a mounted camera, on one robot.

:class:`PointScene` joins a :class:`~vservo.model.mounts.View` (where the camera and the target
are: world-fixed or on robot frames, so eye-to-hand and eye-in-hand alike) and an
:class:`~vservo.model.features.ImagePoints` feature model (the camera's intrinsics and the target's
points). At a joint state ``(θ, θ̇)`` it gives the features and their joint Jacobian::

    s = s(P(θ)),   ṡ = (∂s/∂P) Ṗ,   J_s(θ) = ∂s/∂θ = L(P) T(θ)

with ``P`` the target's points in the camera frame, ``L`` the interaction matrix and ``T``
the relative camera twist Jacobian (:mod:`vservo.model.mounts`). The runner measures the plant's
scene; a controller gets the same scene on the **nominal** robot (:meth:`on`), its belief.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from vservo.model.camera import CameraError, _float_array
from vservo.model.features import FeatureModel
from vservo.model.mounts import CameraMount, TargetMount, View
from vservo.model.robot import Robot

__all__ = ["PointMeasurement", "PointScene"]


@dataclass(frozen=True)
class PointMeasurement:
    """The scene at one joint state.

    Attributes
    ----------
    s : (2N,) ndarray
        Features ``[u_0, v_0, u_1, ...]`` [px].
    s_dot : (2N,) ndarray
        Their true rate [px/s] (the simulation's; a controller is never given it).
    P : (N, 3) ndarray
        The points in the camera frame [m].
    jacobian : (2N, n) ndarray or None
        ``J_s`` [px/rad], when asked.
    twist : (6, n) ndarray or None
        ``T``, when asked.
    """

    s: np.ndarray
    s_dot: np.ndarray
    P: np.ndarray
    jacobian: np.ndarray | None = None
    twist: np.ndarray | None = None


class PointScene:
    """A planar point target seen by a mounted camera (module docs).

    Parameters
    ----------
    robot : Robot
        The robot carrying the mounts.
    camera : CameraMount
    target : TargetMount
    features : FeatureModel
        The target's points and the camera's intrinsics (:class:`ImagePoints`, or a plugin
        model of :data:`~vservo.model.features.FEATURE_MODELS`).
    image_bounds : (2, 2) array_like or None
        ``[[u_min, u_max], [v_min, v_max]]`` [px]: a point leaving them ends the run.
    """

    def __init__(
        self,
        robot: Robot,
        camera: CameraMount,
        target: TargetMount,
        features: FeatureModel,
        image_bounds=None,
    ) -> None:
        self.robot = robot
        self.camera, self.target, self.features = camera, target, features
        self.image_bounds = (
            None if image_bounds is None else _float_array("image_bounds", image_bounds, (2, 2))
        )
        self.view = View(robot, camera, target, features.points)
        self.size = features.size

    def on(self, robot: Robot) -> PointScene:
        """The same mounts, target and camera on another model of the arm (the nominal one)."""
        return PointScene(robot, self.camera, self.target, self.features, self.image_bounds)

    def measure(
        self, q: np.ndarray, v: np.ndarray, data: pin.Data, *, jacobian: bool = False
    ) -> PointMeasurement:
        """:class:`PointMeasurement` at ``(q, v)`` (raises CameraError behind the camera)."""
        kin = self.view.kinematics(q, v, data, jacobian=jacobian)
        G = self.features.point_jacobian(kin.P)
        s = self.features.measure(kin.P)
        J = None if kin.dP_dq is None else G @ kin.dP_dq
        return PointMeasurement(s, G @ kin.P_dot.ravel(), kin.P, J, kin.twist)

    def features_at(self, q: np.ndarray) -> np.ndarray:
        """The features at a configuration ``q`` [px] (e.g. the desired image of a pose)."""
        q = np.asarray(q, float)
        return self.measure(q, np.zeros(self.robot.n), self.robot.new_data()).s

    def visibility(self, q: np.ndarray, data: pin.Data) -> str | None:
        """None when every point is in front of the camera and inside the bounds, else why."""
        kin = self.view.kinematics(q, np.zeros(self.robot.n), data)
        return self.features.visibility(kin.P, self.image_bounds)

    def check_visible(self, q: np.ndarray, what: str) -> None:
        """Raise CameraError naming ``what`` (e.g. "initial configuration") if not visible."""
        reason = self.visibility(np.asarray(q, float), self.robot.new_data())
        if reason is not None:
            raise CameraError(f"{what}: {reason}")
