"""What the runner measures: one sensor per feature type, continuous or one frame at a time.

A sensor stands between the **plant** and the kinematic loop. The runner asks it, at a joint
state ``(θ, θ̇)`` of the plant:

* :meth:`~SphereSensor.measure` — the true features ``s`` (and, for the sphere, the area rate
  ``ȧ_c``) that a continuous-time run feeds the loop at every evaluation;
* :meth:`~SphereSensor.capture` — one camera frame at ``t``: the true features, then the
  tracker's errors (noise, outliers, quantization) drawn from the run's seeded generator; the
  sampled-data run (:mod:`vservo.simulation.sampled`) delays and holds it;
* :meth:`~SphereSensor.visibility` — None while the target is imaged, else why not;
* :meth:`~SphereSensor.kinematic_input` — the loop's input built from a measurement;
* :meth:`~SphereSensor.signals` — the recorded true-feature signals and errors.

:class:`SphereSensor` is the paper's sphere: ``[x_c, y_c, a_c]`` by law (7) or the exact
projection, optionally rendered and measured by image moments (:mod:`vservo.simulation.sensing`).
:class:`PointSensor` is a planar point target (:class:`~vservo.model.scene.PointScene`): ``2N``
pixel coordinates, each point with its own noise. The sensing options a feature type has no
meaning for (an area's noise for points) are refused with a
:class:`~vservo.simulation.sensing.SensingError`
naming the option.

Random draws per frame, in a fixed order so runs with different noise levels share them:
sphere, five standard normals and one uniform; points, ``2N`` normals (noise), ``N`` uniforms
and ``2N`` normals (outliers, point by point).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from vservo.controllers.base import ControllerContext, FeatureInput
from vservo.model.camera import WORLD_FRAME, Camera, CameraError, SphereTarget
from vservo.model.robot import Robot
from vservo.model.scene import PointScene
from vservo.simulation.sensing import (
    SensingError,
    SensingOptions,
    blob_features,
    exact_sphere_features,
    render_sphere,
)

__all__ = ["RESERVED", "RESERVED_POINTS", "Frame", "PointSensor", "SphereSensor"]

RESERVED = ("t", "q", "v", "p", "p_v", "p_d", "e_xy", "e_a", "u", "u_dot", "tau")
"""The runner's own signal names for a sphere target."""
RESERVED_POINTS = ("t", "q", "v", "s", "s_d", "e_s", "u", "u_dot", "tau")
"""The runner's own signal names for an image-point target."""


class Frame:
    """One camera frame as the controller sees it: features ``s`` captured at ``t`` [s] and,
    for the sphere, the area rate ``a_dot`` [px²/s] (None for points)."""

    __slots__ = ("a_dot", "s", "t")

    def __init__(self, t: float, s: np.ndarray, a_dot: float | None) -> None:
        self.t, self.s, self.a_dot = t, s, a_dot


class SphereSensor:
    """The sphere's features ``[x_c, y_c, a_c]`` [px, px, px²] (module docs).

    Parameters
    ----------
    plant : Robot
        The true robot (its target frame carries the sphere).
    camera : Camera
    target : SphereTarget
        Gives β (law 7) and the radius (exact projection, rendering).
    options : SensingOptions
    data : pinocchio.Data
        The plant's scratch data (shared with the runner: one kinematics pass per call).
    """

    kind: ClassVar[str] = "sphere"
    reserved: ClassVar[tuple[str, ...]] = RESERVED

    def __init__(
        self,
        plant: Robot,
        camera: Camera,
        target: SphereTarget,
        options: SensingOptions,
        data: pin.Data,
    ) -> None:
        self.plant, self.camera, self.options, self.data = plant, camera, options, data
        self.frame_id = None if camera.frame == WORLD_FRAME else plant.frame_id(camera.frame)
        self.beta = target.beta_for(camera)
        self.radius = target.radius_for(camera)
        self._exact = options.projection == "exact"
        if options.image_pipeline and camera.image_bounds is None:
            raise SensingError(
                "needs camera.image_bounds (the image size to render into)", "image_pipeline"
            )

    def true_features(self, p_b: np.ndarray, p_b_dot: np.ndarray) -> tuple[np.ndarray, float]:
        """Noise-free ``([x, y, a], ȧ)`` of the projection model at the target's position
        ``p_b`` [m] and velocity [m/s]; CameraError if not imaged."""
        if self._exact:
            return exact_sphere_features(self.camera, p_b, p_b_dot, self.radius)
        return self.camera.measure(p_b, p_b_dot, self.beta)

    def kinematics(self, q: np.ndarray, v: np.ndarray):
        """The plant's target position and velocity in the camera's frame (the world, or the
        robot frame a mounted camera rides)."""
        return self.plant.target_kinematics(q, v, self.data, frame_id=self.frame_id)

    def measure(self, q: np.ndarray, v: np.ndarray):
        """``(s, ȧ_c, target kinematics)`` of the plant at ``(q, v)``."""
        kin = self.kinematics(q, v)
        s, a_dot = self.true_features(kin.p, kin.p_dot)
        return s, a_dot, kin

    def visibility(self, q: np.ndarray, v: np.ndarray) -> str | None:
        """None when the sphere's centre is imaged at ``q``, else why not."""
        return self.camera.visibility(self.kinematics(q, v).p)

    def context(self, nominal: Robot, q0: np.ndarray, v0: np.ndarray) -> ControllerContext:
        """What the controllers are configured with: the nominal robot, the features at ``q0``
        under law (7) (the tracker's first frame, whatever the projection) and the frame the
        camera is fixed in."""
        kin = self.kinematics(q0, v0)
        return ControllerContext(
            nominal,
            initial_features=self.camera.measure(kin.p, kin.p_dot, self.beta)[0],
            camera_frame=self.camera.frame,
        )

    @staticmethod
    def kinematic_input(q, v, s, a_dot, reference) -> FeatureInput:
        """The loop's input from features ``s``, the measured area rate ``a_dot`` [px²/s] and
        the reference ``(s_d, ṡ_d, s̈_d)``."""
        return FeatureInput(q, v, s, *reference, np.array((np.nan, np.nan, a_dot)))

    @staticmethod
    def signals(kin, s: np.ndarray, s_d: np.ndarray) -> dict[str, Any]:
        """The recorded true features and errors: ``p`` [m], ``p_v``, ``p_d``, ``e_xy``,
        ``e_a``."""
        return {"p": kin.p, "p_v": s, "p_d": s_d, "e_xy": s[:2] - s_d[:2], "e_a": s[2] - s_d[2]}

    def true_signals(self, q, v, s_d) -> tuple[dict[str, Any], bool]:
        """:meth:`signals` at a state where the target may not be imaged (then the features
        are NaN), and whether it is."""
        kin = self.kinematics(q, v)
        visible = self.camera.visibility(kin.p) is None
        try:
            s = self.true_features(kin.p, kin.p_dot)[0] if visible else None
        except CameraError:
            s = None
        if s is None:
            s = np.full(3, np.nan)
        return self.signals(kin, s, s_d), visible

    @staticmethod
    def measured_signals(frame: Frame, a_dot: float) -> dict[str, Any]:
        """What the controller used: ``p_m`` and the area rate ``a_dot_m`` (filtered or not)."""
        return {"p_m": frame.s, "a_dot_m": a_dot}

    def capture(
        self, t: float, q: np.ndarray, v: np.ndarray, rng: np.random.Generator | None
    ) -> Frame | None:
        """The frame taken at ``t`` of the plant at ``(q, v)``; None when the target is not
        visible in it."""
        opt = self.options
        kin = self.kinematics(q, v)
        if self.camera.visibility(kin.p) is not None:
            return None
        try:
            p, a_dot = self.true_features(kin.p, kin.p_dot)
        except CameraError:
            return None
        if opt.image_pipeline:
            rendered = render_sphere(self.camera, kin.p, self.radius, opt.supersample)
            blob = None if rendered is None else blob_features(*rendered)
            if blob is None:
                return None
            p = blob
        else:
            p = p.copy()
        if rng is not None:
            z = rng.standard_normal(5)
            u = rng.random()
            p[0] += opt.pixel_noise * z[0]
            p[1] += opt.pixel_noise * z[1]
            p[2] *= 1.0 + opt.area_noise * z[2]
            if u < opt.outlier_probability:
                p[0] += opt.outlier_scale * z[3]
                p[1] += opt.outlier_scale * z[4]
        if opt.quantize:
            g = opt.quantize
            p[:2] = np.round(p[:2] / g) * g
            p[2] = np.round(p[2] / (g * g)) * (g * g)
        return Frame(t, p, a_dot)


class PointSensor:
    """A planar target's image points ``[u_0, v_0, u_1, ...]`` [px] (module docs).

    Parameters
    ----------
    scene : PointScene
        The plant's scene (mounts on the true robot, true intrinsics).
    options : SensingOptions
        Frame timing, per-point noise (``pixel_noise`` on each coordinate), outliers (each
        point independently), quantization; the sphere's area and projection options are
        refused.
    data : pinocchio.Data
    """

    kind: ClassVar[str] = "points"
    reserved: ClassVar[tuple[str, ...]] = RESERVED_POINTS
    _SPHERE_ONLY: ClassVar[tuple[tuple[str, Any], ...]] = (
        ("area_noise", 0.0),
        ("projection", "law7"),
        ("image_pipeline", False),
        ("area_rate", "measured"),
    )

    def __init__(self, scene: PointScene, options: SensingOptions, data: pin.Data) -> None:
        for key, off in self._SPHERE_ONLY:
            if getattr(options, key) != off:
                raise SensingError(
                    "is for the sphere target only (an image-point target has no area)", key
                )
        pixel = ("pixel_noise", "outlier_probability", "quantize")
        units = set(scene.features.units)
        for key in pixel:
            if getattr(options, key) and units != {"px"}:
                raise SensingError(
                    f"is pixel noise; the feature model {type(scene.features).__name__} gives "
                    f"features in {', '.join(sorted(units))}",
                    "outliers" if key == "outlier_probability" else key,
                )
        self.scene, self.options, self.data = scene, options, data
        self.size = scene.size  # 2N coordinates

    def measure(self, q: np.ndarray, v: np.ndarray):
        """``(s, None, None)``: the plant's features at ``(q, v)`` (no area rate)."""
        return self.scene.measure(q, v, self.data).s, None, None

    def visibility(self, q: np.ndarray, v: np.ndarray) -> str | None:
        """None when every point is in front of the camera and inside the image, else why."""
        return self.scene.visibility(q, self.data)

    def context(self, nominal: Robot, q0: np.ndarray, v0: np.ndarray) -> ControllerContext:
        """The nominal robot, the features at ``q0``, the scene on the nominal robot, ``q0``."""
        s0 = self.scene.measure(q0, v0, self.data).s
        return ControllerContext(nominal, initial_features=s0, scene=self.scene.on(nominal), q0=q0)

    @staticmethod
    def kinematic_input(q, v, s, a_dot, reference) -> FeatureInput:
        """The loop's input from features ``s`` and the reference ``(s_d, ṡ_d, s̈_d)`` (no
        rate measured)."""
        return FeatureInput(q, v, s, *reference)

    def signals(self, kin, s: np.ndarray, s_d: np.ndarray) -> dict[str, Any]:
        """The recorded features ``s``, the desired ``s_d`` and the model's error ``e_s``
        (:meth:`~vservo.model.features.FeatureModel.error`; ``s − s_d`` [px] for points)."""
        return {"s": s, "s_d": s_d, "e_s": self.scene.features.error(s, s_d)}

    def true_signals(self, q, v, s_d) -> tuple[dict[str, Any], bool]:
        """:meth:`signals` where the points may not all be imaged (then NaN), and whether
        they are."""
        visible = self.visibility(q, v) is None
        s = self.scene.measure(q, v, self.data).s if visible else np.full(self.size, np.nan)
        return self.signals(None, s, s_d), visible

    @staticmethod
    def measured_signals(frame: Frame, a_dot: float | None) -> dict[str, Any]:
        """What the controller used: ``s_m`` [px]."""
        return {"s_m": frame.s}

    def capture(
        self, t: float, q: np.ndarray, v: np.ndarray, rng: np.random.Generator | None
    ) -> Frame | None:
        """The frame taken at ``t``; None unless every point is imaged."""
        if self.visibility(q, v) is not None:
            return None
        s = self.scene.measure(q, v, self.data).s.copy()
        opt = self.options
        if rng is not None:
            n = self.size
            s += opt.pixel_noise * rng.standard_normal(n)
            hit = np.repeat(rng.random(n // 2) < opt.outlier_probability, 2)
            s += np.where(hit, opt.outlier_scale * rng.standard_normal(n), 0.0)
        if opt.quantize:
            s = np.round(s / opt.quantize) * opt.quantize
        return Frame(t, s, None)
