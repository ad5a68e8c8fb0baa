"""Image feature models: features of a rigid target as functions of its camera-frame points.

A feature model (``docs/math.md`` §7) maps the 3-D positions of the target's points **in the
camera frame** to a feature vector ``s`` (m,). It does not know how the camera or the target
are mounted: whoever places them supplies the camera-frame points ``P`` and their velocities.

Conventions
-----------
* Camera frame: origin at the optical centre, ``z`` along the optical axis (into the scene),
  ``x`` right and ``y`` down in the image; metres.
* ``P`` is an (N, 3) array, row ``i`` = ``[X_i, Y_i, Z_i]`` of the model's point ``i``; its
  target-frame coordinates are row ``i`` of :attr:`FeatureModel.points`.
* ``vec(P)`` is row-major: ``[X_0, Y_0, Z_0, X_1, ...]``, so that
  ``ṡ = point_jacobian(P) @ vec(Ṗ)`` for any motion of the points.
* Camera twist ``ξ = [v_c; ω_c]``: the camera's linear velocity [m/s] (of its optical centre)
  and angular velocity [rad/s], both expressed in the current camera frame. A static target's
  points then move, in the camera frame, as ``Ṗ_i = −v_c − ω_c × P_i`` (:func:`rigid_motion_map`),
  and the interaction matrix ``L`` (m×6) is defined by ``ṡ = L ξ``, i.e.
  ``L = point_jacobian(P) @ rigid_motion_map(P)``; each model gives ``L`` in closed form.
* Pinhole intrinsics ``fα_x, fα_y`` (focal length × pixel density) and principal point
  ``O = (O_x, O_y)`` [px]: point ``i`` is imaged at
  ``(u_i, v_i) = (fα_x X_i/Z_i + O_x, fα_y Y_i/Z_i + O_y)`` [px].

Models
------
* :class:`SphereFeatures` — ``s = [x_c, y_c, a_c]`` of a sphere (law (7) of the paper), the
  features of :class:`vservo.model.camera.Camera` in the camera frame.
* :class:`ImagePoints` — ``s = [u_0, v_0, u_1, v_1, ...]`` of N ≥ 4 coplanar points.

A point target's model is a plug-in family, :data:`FEATURE_MODELS` (entry-point group
``vservo.feature_models``): ``target: {type: points, features: name}`` in YAML (default
``image_points``) builds ``Class(points, focal, principal_point, **options)``. A model's
:attr:`FeatureModel.kind` names what it gives; a kinematic loop consumes one kind (its
``features``), and a cascade pairing others is refused. The image-point sensor applies pixel
noise, outliers and quantization only to models whose features are all in px.

Methods that need the depths (:meth:`~FeatureModel.image_points`, ``measure``,
``point_jacobian``, ``interaction_matrix``) raise :class:`~vservo.model.camera.CameraError` when a
point has ``Z <= 0``, as :class:`~vservo.model.camera.Camera` does; :meth:`FeatureModel.visibility`
reports it instead.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from vservo.model.camera import Camera, CameraError, SphereTarget, _float_array
from vservo.plugins import Registry

__all__ = [
    "FEATURE_MODELS",
    "FeatureModel",
    "ImagePoints",
    "SphereFeatures",
    "rigid_motion_map",
    "square_corners",
]

_PLANE_TOL = 1e-9


def rigid_motion_map(P: ArrayLike) -> np.ndarray:
    """Map from the camera twist to the velocities of static points in the camera frame.

    For a camera moving with twist ``ξ = [v_c; ω_c]`` (both in the camera frame) in front of a
    static target, ``Ṗ_i = −v_c − ω_c × P_i = [−I₃, [P_i]×] ξ``, with ``[p]×`` the
    cross-product matrix (``[p]× w = p × w``).

    Parameters
    ----------
    P : (N, 3) array_like
        Camera-frame points [m].

    Returns
    -------
    (3N, 6) ndarray
        ``G`` with ``vec(Ṗ) = G ξ`` (row-major ``vec``); the linear columns are
        dimensionless, the angular ones in m/rad.
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise CameraError(f"camera-frame points must have shape (N, 3), got shape {P.shape}")
    X, Y, Z = P.T
    G = np.zeros((P.shape[0], 3, 6))
    G[:, [0, 1, 2], [0, 1, 2]] = -1.0
    G[:, 0, 4], G[:, 0, 5] = -Z, Y
    G[:, 1, 3], G[:, 1, 5] = Z, -X
    G[:, 2, 3], G[:, 2, 4] = -Y, X
    return G.reshape(-1, 6)


class FeatureModel(ABC):
    """Image features ``s`` (m,) of a rigid target, a function of its camera-frame points.

    Subclasses provide :meth:`measure`, :meth:`point_jacobian` and :meth:`interaction_matrix`
    (closed form); the base class validates the intrinsics, checks the shape of ``P`` and
    provides the depths, the pinhole image of every point and :meth:`visibility`.

    Parameters
    ----------
    points : (N, 3) array_like
        The model's points in the target frame [m].
    names : sequence of str
        One name per feature (m).
    units : sequence of str
        One unit per feature, e.g. ``"px"``, ``"px²"``.
    focal : (2,) array_like
        ``[fα_x, fα_y]`` [px], > 0.
    principal_point : (2,) array_like
        ``[O_x, O_y]`` [px].

    Attributes
    ----------
    kind : str
        What the features are (class attribute): ``"points"`` (pixel coordinates of points,
        what the point loops consume), ``"sphere"``, or a plugin's own name; a kinematic loop
        consumes one kind.
    points : (N, 3) ndarray
        Target-frame points [m] (read-only).
    names, units : tuple of str
    size : int
        Number of features m.
    focal, principal_point : (2,) ndarray
        Intrinsics [px] (read-only).
    """

    kind: ClassVar[str] = ""

    def __init__(
        self,
        points: ArrayLike,
        names: Sequence[str],
        units: Sequence[str],
        focal: ArrayLike,
        principal_point: ArrayLike,
    ) -> None:
        self._set_intrinsics(focal, principal_point)
        points = np.array(points, dtype=float)
        points.setflags(write=False)
        self.points = points
        self.names = tuple(names)
        self.units = tuple(units)
        self.size = len(self.names)

    def _set_intrinsics(self, focal: ArrayLike, principal_point: ArrayLike) -> None:
        focal = _float_array("focal", focal, (2,))
        if np.any(focal <= 0.0):
            raise CameraError(
                f"camera focal (fα_x, fα_y) must be > 0 px, got {focal.tolist()}", key="focal"
            )
        self.focal = focal
        self.principal_point = _float_array("principal_point", principal_point, (2,))

    def with_intrinsics(self, focal: ArrayLike, principal_point: ArrayLike) -> FeatureModel:
        """The same model through other intrinsics ``focal``, ``principal_point`` [px] (e.g.
        what a controller believes the camera is)."""
        other = copy.copy(self)
        other._set_intrinsics(focal, principal_point)
        return other

    # ------------------------------------------------------------------ helpers
    def _label(self, i: int) -> str:
        """How messages name point ``i``."""
        return f"point {i}"

    def _camera_points(self, P: ArrayLike) -> np.ndarray:
        """``P`` as an (N, 3) float array; CameraError on a wrong shape."""
        P = np.asarray(P, dtype=float)
        if P.shape != self.points.shape:
            raise CameraError(
                f"{type(self).__name__}: camera-frame points must have shape "
                f"{self.points.shape}, got shape {P.shape}"
            )
        return P

    def _imaged(self, P: ArrayLike) -> np.ndarray:
        """``P`` checked for shape and ``Z > 0`` (CameraError naming the first bad point)."""
        P = self._camera_points(P)
        in_front = P[:, 2] > 0.0
        if not in_front.all():
            i = int(np.argmin(in_front))
            raise CameraError(
                f"{self._label(i)} behind the camera (Z = {P[i, 2]:.4g} m): the features need Z > 0"
            )
        return P

    # ------------------------------------------------------------------ geometry
    def depths(self, P: ArrayLike) -> np.ndarray:
        """Depths ``Z_i`` [m] of the points along the optical axis (N,), e.g. for IBVS.

        Parameters
        ----------
        P : (N, 3) array_like
            Camera-frame points [m].
        """
        return self._camera_points(P)[:, 2].copy()

    def image_points(self, P: ArrayLike) -> np.ndarray:
        """Pinhole images ``(u_i, v_i) = (fα_x X_i/Z_i + O_x, fα_y Y_i/Z_i + O_y)`` [px], (N, 2).

        Parameters
        ----------
        P : (N, 3) array_like
            Camera-frame points [m], all with ``Z > 0``.
        """
        P = self._imaged(P)
        return P[:, :2] / P[:, 2:] * self.focal + self.principal_point

    def visibility(
        self, P: ArrayLike, image_bounds: ArrayLike | None = None, min_depth: float = 0.0
    ) -> str | None:
        """None if every point is imaged, else a readable reason for the first one that is not.

        The semantics of :meth:`vservo.model.camera.Camera.visibility`, point by point (in index
        order): a point is imaged if ``Z > min_depth`` and, when bounds are given, its image
        ``(u, v)`` lies in them (bounds included).

        Parameters
        ----------
        P : (N, 3) array_like
            Camera-frame points [m].
        image_bounds : (2, 2) array_like or None
            ``[[x_min, x_max], [y_min, y_max]]`` [px], as :attr:`Camera.image_bounds`; None =
            unbounded image.
        min_depth : float
            Smallest accepted depth [m], ≥ 0 (default 0: only ``Z <= 0`` is refused).

        Returns
        -------
        str or None
            ``"point 2 behind the camera (Z = -0.12 m)"``,
            ``"point 2 too close to the camera (Z = 0.004 m <= min_depth = 0.01 m)"``,
            ``"point 1 outside the image (x = 812.3 px, y = 4.0 px; bounds x [0, 640] px,
            y [0, 480] px)"`` (:class:`SphereFeatures` says ``"target"``), or None.

        Raises
        ------
        CameraError
            ``P`` of the wrong shape, invalid bounds (shape, non-finite, min ≥ max) or a
            negative or non-finite ``min_depth``.
        """
        P = self._camera_points(P)
        if not (math.isfinite(min_depth) and min_depth >= 0.0):
            raise CameraError(f"visibility: min_depth must be finite and >= 0 m, got {min_depth!r}")
        bounds = None if image_bounds is None else _checked_bounds(image_bounds)
        fx, fy = self.focal.tolist()
        ox, oy = self.principal_point.tolist()
        for i, (X, Y, Z) in enumerate(P.tolist()):
            if not Z > 0.0:
                return f"{self._label(i)} behind the camera (Z = {Z:.3g} m)"
            if not Z > min_depth:
                return (
                    f"{self._label(i)} too close to the camera "
                    f"(Z = {Z:.3g} m <= min_depth = {min_depth:g} m)"
                )
            if bounds is None:
                continue
            x, y = fx * X / Z + ox, fy * Y / Z + oy
            (x_min, x_max), (y_min, y_max) = bounds
            if not (x_min <= x <= x_max and y_min <= y <= y_max):
                return (
                    f"{self._label(i)} outside the image (x = {x:.1f} px, y = {y:.1f} px; "
                    f"bounds x [{x_min:g}, {x_max:g}] px, y [{y_min:g}, {y_max:g}] px)"
                )
        return None

    # ------------------------------------------------------------------ the model
    def error(self, s: np.ndarray, s_d: np.ndarray) -> np.ndarray:
        """The feature error ``e`` (m,) a loop drives to zero: ``s − s_d`` here; a model whose
        features wrap (an angle) overrides it."""
        return s - s_d

    @abstractmethod
    def measure(self, P: ArrayLike) -> np.ndarray:
        """Features ``s`` (m,) of the camera-frame points ``P`` (N, 3) [m], in :attr:`units`."""

    @abstractmethod
    def point_jacobian(self, P: ArrayLike) -> np.ndarray:
        """``∂s/∂vec(P)`` (m, 3N), so that ``ṡ = point_jacobian(P) @ vec(Ṗ)``; units per m."""

    @abstractmethod
    def interaction_matrix(self, P: ArrayLike) -> np.ndarray:
        """Interaction matrix ``L`` (m, 6), ``ṡ = L [v_c; ω_c]`` for a static target.

        Equal to ``point_jacobian(P) @ rigid_motion_map(P)``; columns in units per m
        (linear) and per rad (angular).
        """


def _checked_bounds(image_bounds: ArrayLike) -> list[list[float]]:
    """``[[x_min, x_max], [y_min, y_max]]`` validated as :class:`Camera` does."""
    bounds = _float_array("image_bounds", image_bounds, (2, 2))
    for axis, (low, high) in zip("xy", bounds, strict=True):
        if not low < high:
            raise CameraError(
                f"camera image_bounds: {axis}_min = {low:g} px must be < {axis}_max = {high:g} px",
                key="image_bounds",
            )
    return bounds.tolist()


class SphereFeatures(FeatureModel):
    """Centroid and area ``s = [x_c, y_c, a_c]`` [px, px, px²] of a sphere (law (7)).

    The single model point is the sphere's centre, the origin of the target frame. With its
    camera-frame position ``(X, Y, Z)``::

        x_c = fα_x X/Z + O_x,   y_c = fα_y Y/Z + O_y,   a_c = (β Z)^−2

    exactly :meth:`Camera.measure <vservo.model.camera.Camera.measure>` in camera coordinates.

    Parameters
    ----------
    focal : (2,) array_like
        ``[fα_x, fα_y]`` [px], > 0.
    principal_point : (2,) array_like
        ``[O_x, O_y]`` [px].
    beta : float
        Depth-to-area constant β [1/(m·px)], > 0 (:meth:`SphereTarget.beta_for`).
    """

    kind = "sphere"

    def __init__(self, focal: ArrayLike, principal_point: ArrayLike, beta: float) -> None:
        super().__init__(
            np.zeros((1, 3)), ("x", "y", "a"), ("px", "px", "px²"), focal, principal_point
        )
        try:
            number = float(beta)
        except (TypeError, ValueError):
            number = math.nan
        if not (math.isfinite(number) and number > 0.0):
            raise CameraError(f"sphere features: beta must be a finite number > 0, got {beta!r}")
        self.beta = number

    @classmethod
    def from_camera(cls, camera: Camera, target: SphereTarget) -> SphereFeatures:
        """The features a :class:`Camera` measures of a :class:`SphereTarget`."""
        return cls(camera.focal, camera.principal_point, target.beta_for(camera))

    def _label(self, i: int) -> str:
        return "target"

    def measure(self, P: ArrayLike) -> np.ndarray:
        """``[x_c, y_c, a_c]`` [px, px, px²] of the centre ``P = [[X, Y, Z]]`` [m], ``Z > 0``."""
        ((X, Y, Z),) = self._imaged(P).tolist()
        fx, fy = self.focal.tolist()
        ox, oy = self.principal_point.tolist()
        return np.array((fx * X / Z + ox, fy * Y / Z + oy, (self.beta * Z) ** -2))

    def point_jacobian(self, P: ArrayLike) -> np.ndarray:
        """``∂s/∂(X, Y, Z)`` (3, 3) [px/m, px/m, px²/m]::

            [[fα_x/Z, 0,      −fα_x X/Z²],
             [0,      fα_y/Z, −fα_y Y/Z²],
             [0,      0,      −2 a_c/Z  ]]

        The last row gives ``ȧ_c = −2 β a_c^{3/2} Ż`` (eq. 8), with ``β a_c^½ = 1/Z``.
        """
        ((X, Y, Z),) = self._imaged(P).tolist()
        fx, fy = self.focal.tolist()
        a = (self.beta * Z) ** -2
        return np.array(
            (
                (fx / Z, 0.0, -fx * X / Z**2),
                (0.0, fy / Z, -fy * Y / Z**2),
                (0.0, 0.0, -2.0 * a / Z),
            )
        )

    def interaction_matrix(self, P: ArrayLike) -> np.ndarray:
        """``L`` (3, 6) with ``ṡ = L [v_c; ω_c]``; ``x = X/Z``, ``y = Y/Z`` normalized::

            [[−fα_x/Z, 0,       fα_x x/Z,  fα_x xy,       −fα_x (1 + x²), fα_x y],
             [0,       −fα_y/Z, fα_y y/Z,  fα_y (1 + y²), −fα_y xy,       −fα_y x],
             [0,       0,       2 a_c/Z,   2 a_c y,       −2 a_c x,        0]]

        Units: px/m, px²/m (linear columns), px/rad, px²/rad (angular columns). The area row
        follows from ``ȧ_c = −2 a_c Ż/Z`` and ``Ż = −v_z − ω_x Y + ω_y X``.
        """
        ((X, Y, Z),) = self._imaged(P).tolist()
        fx, fy = self.focal.tolist()
        x, y = X / Z, Y / Z
        a2 = 2.0 * (self.beta * Z) ** -2
        return np.array(
            (
                (-fx / Z, 0.0, fx * x / Z, fx * x * y, -fx * (1.0 + x * x), fx * y),
                (0.0, -fy / Z, fy * y / Z, fy * (1.0 + y * y), -fy * x * y, -fy * x),
                (0.0, 0.0, a2 / Z, a2 * y, -a2 * x, 0.0),
            )
        )


class ImagePoints(FeatureModel):
    """Pixel coordinates ``s = [u_0, v_0, u_1, v_1, ...]`` [px] of N ≥ 4 coplanar points.

    ``u_i = fα_x X_i/Z_i + O_x``, ``v_i = fα_y Y_i/Z_i + O_y`` (pinhole projection, exact for
    points).

    Parameters
    ----------
    points : (N, 3) array_like
        The target's points in its frame [m]: finite, N ≥ 4, pairwise distinct, coplanar and
        not all collinear. Distances are judged relative to the target's extent ``r`` (the
        largest distance of a point from the points' centroid): every point within
        ``1e-9 r`` of the least-squares plane, some point farther than ``1e-9 r`` from the
        least-squares line, no two points closer than ``1e-9 r``.
    focal : (2,) array_like
        ``[fα_x, fα_y]`` [px], > 0.
    principal_point : (2,) array_like
        ``[O_x, O_y]`` [px].

    Raises
    ------
    CameraError
        (a ValueError) saying which condition fails, with ``key="points"``.
    """

    kind = "points"

    def __init__(self, points: ArrayLike, focal: ArrayLike, principal_point: ArrayLike) -> None:
        points = _planar_points(points)
        names = tuple(f"{axis}{i}" for i in range(len(points)) for axis in "uv")
        super().__init__(points, names, ("px",) * len(names), focal, principal_point)

    @classmethod
    def square(cls, side: float, focal: ArrayLike, principal_point: ArrayLike) -> ImagePoints:
        """Corners of a square of ``side`` [m] centred on the target origin, in its z = 0 plane.

        Order ``(−h, −h), (h, −h), (h, h), (−h, h)`` with ``h = side/2``: seen by a camera
        whose axes are parallel to the target's, top-left, top-right, bottom-right,
        bottom-left in the image.
        """
        return cls(square_corners(side), focal, principal_point)

    def measure(self, P: ArrayLike) -> np.ndarray:
        """``[u_0, v_0, u_1, v_1, ...]`` [px] of the camera-frame points ``P`` (N, 3) [m]."""
        return self.image_points(P).ravel()

    def point_jacobian(self, P: ArrayLike) -> np.ndarray:
        """``∂s/∂vec(P)`` (2N, 3N) [px/m], block-diagonal with blocks, for point i::

        [[fα_x/Z_i, 0,        −fα_x X_i/Z_i²],
         [0,        fα_y/Z_i, −fα_y Y_i/Z_i²]]
        """
        P = self._imaged(P)
        n = len(P)
        fx, fy = self.focal.tolist()
        X, Y, Z = P.T
        J = np.zeros((n, 2, n, 3))
        i = np.arange(n)
        J[i, 0, i, 0] = fx / Z
        J[i, 0, i, 2] = -fx * X / Z**2
        J[i, 1, i, 1] = fy / Z
        J[i, 1, i, 2] = -fy * Y / Z**2
        return J.reshape(2 * n, 3 * n)

    def interaction_matrix(self, P: ArrayLike) -> np.ndarray:
        """``L`` (2N, 6) with ``ṡ = L [v_c; ω_c]``; the rows of point i, with ``x = X_i/Z_i``,
        ``y = Y_i/Z_i``, are::

            fα_x [−1/Z_i, 0,      x/Z_i, xy,     −(1 + x²), y ]
            fα_y [0,      −1/Z_i, y/Z_i, 1 + y², −xy,       −x]

        Units: px/m (linear columns), px/rad (angular columns).
        """
        P = self._imaged(P)
        fx, fy = self.focal.tolist()
        inv_z = 1.0 / P[:, 2]
        x, y = P[:, 0] * inv_z, P[:, 1] * inv_z
        zero = np.zeros_like(x)
        L = np.empty((len(P), 2, 6))
        L[:, 0] = fx * np.column_stack((-inv_z, zero, x * inv_z, x * y, -(1.0 + x * x), y))
        L[:, 1] = fy * np.column_stack((zero, -inv_z, y * inv_z, 1.0 + y * y, -x * y, -x))
        return L.reshape(-1, 6)


def _planar_points(points: ArrayLike, minimum: int = 4) -> np.ndarray:
    """Validated (N, 3) target points of :class:`ImagePoints` (see its docstring), at least
    ``minimum`` of them."""
    try:
        array = np.array(points, dtype=float)
    except (TypeError, ValueError):
        raise CameraError(
            f"image points: points must be numeric with shape (N, 3), got {points!r}", key="points"
        ) from None
    if array.ndim != 2 or array.shape[1] != 3:
        raise CameraError(
            f"image points: points must have shape (N, 3), got shape {array.shape}", key="points"
        )
    n = len(array)
    if n < minimum:
        raise CameraError(
            f"image points: need N >= {minimum} points (fewer leave the pose ambiguous), "
            f"got {n}",
            key="points",
        )
    if not np.all(np.isfinite(array)):
        bad = int(np.argmin(np.isfinite(array).all(axis=1)))
        raise CameraError(
            f"image points: point {bad} is not finite: {array[bad].tolist()}", key="points"
        )
    centred = array - array.mean(axis=0)
    extent = float(np.linalg.norm(centred, axis=1).max())
    tol = _PLANE_TOL * extent
    gaps = np.linalg.norm(array[:, None] - array[None], axis=2) + np.diag(np.full(n, np.inf))
    i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
    if not gaps[i, j] > tol:
        raise CameraError(
            f"image points: points {min(i, j)} and {max(i, j)} coincide "
            f"(distance {gaps[i, j]:.3g} m)",
            key="points",
        )
    _, _, axes = np.linalg.svd(centred)
    off_plane = np.abs(centred @ axes[2])
    k = int(np.argmax(off_plane))
    if off_plane[k] > tol:
        raise CameraError(
            f"image points: the points are not coplanar: point {k} is {off_plane[k]:.3g} m from "
            f"their best-fit plane (tolerance 1e-9 × extent {extent:.3g} m)",
            key="points",
        )
    off_line = np.linalg.norm(centred - np.outer(centred @ axes[0], axes[0]), axis=1)
    if not off_line.max() > tol:
        raise CameraError(
            f"image points: all {n} points are collinear (farthest {off_line.max():.3g} m from "
            f"their best-fit line; tolerance 1e-9 × extent {extent:.3g} m)",
            key="points",
        )
    return array


def square_corners(side: float) -> list[list[float]]:
    """The corners [m] of a square of ``side`` [m] centred on the target origin in its z = 0
    plane, in the order of :meth:`ImagePoints.square`."""
    try:
        h = float(side) / 2.0
    except (TypeError, ValueError):
        h = math.nan
    if not (math.isfinite(h) and h > 0.0):
        raise CameraError(f"square target: side must be a finite number > 0 m, got {side!r}")
    return [[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]]


FEATURE_MODELS: Registry[FeatureModel] = Registry(
    "feature model", FeatureModel, "vservo.feature_models"
)
"""The point-target feature models: ``image_points`` (:class:`ImagePoints`), plugins; members
are built as ``Class(points, focal, principal_point, **options)``."""
FEATURE_MODELS.register("image_points", ImagePoints)
