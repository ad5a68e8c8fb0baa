"""Fixed pinhole camera watching a spherical target: image features and their Jacobian.

Model (paper Section 2.2, eq. 4-10; ``docs/math.md`` §1). The camera is fixed in the robot's
base frame with rotation ``R`` (base → camera) and optical centre ``p_bc``::

    p_cam = R (p_b − p_bc),   z_c = p_cam[2] > 0
    x_c = fα_x p_cam[0] / z_c + O_c[0],   y_c = fα_y p_cam[1] / z_c + O_c[1]
    a_c = (β z_c)^−2                      (eq. 7: sqrt(a_c) z_c = 1/β)

The image features are ``p_v = [x_c, y_c, a_c]`` (centroid in px, projected area in px²).
With ``K⊥ = diag(fα_x, fα_y) R[0:2]`` (2×3, px) and ``K_z = R[2]`` (3,), and ``J`` the 3×n
translational Jacobian of the target (``ṗ_b = J θ̇``), the feature Jacobian (eq. 10) is::

    J* = [ β a_c^½ (K⊥ J − (p_xy − O_c) K_z J) ]   (2×n)      ṗ_v = J* θ̇
         [ −2 β a_c^{3/2} K_z J               ]   (1×n)

and ``det J* = −2 β³ a_c^{5/2} fα_x fα_y det J`` for n = 3.

Units: positions in m, focal lengths ``fα = f·α`` and image coordinates in px, areas in px²,
``β`` in 1/(m·px) (so that ``β z_c`` is 1/px and ``a_c = (β z_c)^{-2}`` is px²).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "WORLD_FRAME",
    "Camera",
    "CameraError",
    "SphereTarget",
    "look_at_rotation",
    "rotation_from_sequence",
]

_ROTATION_TOL = 1e-9
_AXES = ("x", "y", "z")


class CameraError(ValueError):
    """A camera or target is invalid, or a point cannot be imaged; the message says why.

    ``key`` names the offending field (``"focal"``, ``"rotation"``, ``"image_bounds"``...)
    when there is one, so that config errors can point at it.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


def _cos_sin(angle: float, degrees: bool) -> tuple[float, float]:
    """cos and sin of an angle, exact for multiples of 90° when given in degrees."""
    if degrees and float(angle).is_integer() and int(angle) % 90 == 0:
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(angle) // 90 % 4]
    rad = math.radians(angle) if degrees else float(angle)
    return math.cos(rad), math.sin(rad)


def rotation_from_sequence(
    sequence: Iterable[tuple[str, float]], degrees: bool = True
) -> np.ndarray:
    """Rotation matrix composed from elementary rotations, left to right.

    Parameters
    ----------
    sequence : iterable of (axis, angle)
        Axis ``"x"``, ``"y"`` or ``"z"`` (case-insensitive) and angle, e.g.
        ``[("x", 180.0), ("z", 30.0)]`` gives ``R = R_x(180°) @ R_z(30°)``. Empty: identity.
    degrees : bool
        Angles in degrees (default; multiples of 90° are exact) or radians.

    Returns
    -------
    (3, 3) ndarray
        The product of the elementary (active, right-handed) rotations, e.g.
        ``R_x(a) = [[1, 0, 0], [0, cos a, -sin a], [0, sin a, cos a]]``.

    Raises
    ------
    CameraError
        An entry that is not an (axis, angle) pair, an unknown axis, or a non-finite angle.
    """
    R = np.eye(3)
    for index, entry in enumerate(sequence):
        try:
            axis, angle = entry
        except (TypeError, ValueError):
            raise CameraError(
                f"rotation sequence entry {index} must be an (axis, angle) pair, got {entry!r}"
            ) from None
        name = axis.lower() if isinstance(axis, str) else axis
        if name not in _AXES:
            raise CameraError(
                f"rotation sequence entry {index}: unknown axis {axis!r}; valid axes: x, y, z"
            )
        try:
            angle = float(angle)
        except (TypeError, ValueError):
            angle = math.nan
        if not math.isfinite(angle):
            raise CameraError(
                f"rotation sequence entry {index}: angle must be a finite number, got {entry[1]!r}"
            )
        c, s = _cos_sin(angle, degrees)
        i = _AXES.index(name)
        j, k = (i + 1) % 3, (i + 2) % 3
        elementary = np.eye(3)
        elementary[j, j] = elementary[k, k] = c
        elementary[j, k], elementary[k, j] = -s, s
        R = R @ elementary
    return R


def look_at_rotation(
    position: ArrayLike, target: ArrayLike, up: ArrayLike = (0, 0, 1)
) -> np.ndarray:
    """Rotation ``R`` (base → camera) of a camera at ``position`` looking at ``target``.

    The optical axis ``z_c`` points from ``position`` to ``target``; the image x axis is
    ``x_c = z_c × up`` (normalized) and ``y_c = z_c × x_c``, so ``up`` points toward negative
    image y (up in the picture). The rows of ``R`` are ``x_c, y_c, z_c`` in base coordinates.

    Raises
    ------
    CameraError
        ``position == target``, or the viewing direction is parallel to ``up``.
    """
    position = _float_array("position", position, (3,))
    z = _float_array("look-at target", target, (3,)) - position
    dist = float(np.linalg.norm(z))
    if dist == 0.0:
        raise CameraError("look_at: the camera position equals the target")
    z /= dist
    x = np.cross(z, _float_array("up", up, (3,)))
    norm = float(np.linalg.norm(x))
    if norm < 1e-9:
        raise CameraError("look_at: the viewing direction is parallel to 'up'; choose another up")
    x /= norm
    return np.vstack([x, np.cross(z, x), z])


def _float_array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise CameraError(
            f"camera {name} must be numeric with shape {shape}, got {value!r}", key=name
        ) from None
    if array.shape != shape:
        raise CameraError(
            f"camera {name} must have shape {shape}, got shape {array.shape}", key=name
        )
    if not np.all(np.isfinite(array)):
        raise CameraError(f"camera {name} must be finite, got {array.tolist()}", key=name)
    array.setflags(write=False)
    return array


WORLD_FRAME = "universe"
"""The name of the world (base) frame in every Pinocchio model."""


@dataclass(frozen=True, eq=False)
class Camera:
    """Pinhole camera fixed in the base frame, or in a frame of the robot (eye-in-hand).

    Parameters
    ----------
    focal : (2,) array_like
        ``[fα_x, fα_y]`` = focal length × pixel density per axis [px], > 0.
    principal_point : (2,) array_like
        ``O_c`` [px].
    rotation : (3, 3) array_like
        ``R``, base → camera: ``p_cam = R (p_b − p_bc)``. Must be a rotation (orthonormal,
        det +1, within 1e-9); build it with :func:`rotation_from_sequence`.
    position : (3,) array_like
        Optical centre ``p_bc`` in the base frame [m].
    image_bounds : (2, 2) array_like or None
        ``[[x_min, x_max], [y_min, y_max]]`` [px] for :meth:`visibility`; None = unbounded.
    frame : str
        The frame the camera is fixed in (default :data:`WORLD_FRAME`). On a robot frame F
        (eye-in-hand), ``rotation`` is F → camera, ``position`` the optical centre in F, and
        every "base frame" position given to the methods is the target relative to F, in F's
        coordinates (:meth:`~vservo.model.robot.Robot.target_kinematics` with ``frame_id``).

    Attributes
    ----------
    K_perp : (2, 3) ndarray
        ``K⊥ = diag(fα_x, fα_y) R[0:2]`` [px].
    K_z : (3,) ndarray
        ``K_z = R[2]``, the optical axis in the base frame.

    All arrays are read-only float copies; equality is identity (the fields are arrays).
    Methods that need the depth (:meth:`project`, :meth:`features`, :meth:`measure`,
    :meth:`feature_jacobian`) raise :class:`CameraError` when ``z_c <= 0`` (A3 of the paper);
    :meth:`visibility` reports it instead.
    """

    focal: np.ndarray
    principal_point: np.ndarray
    rotation: np.ndarray
    position: np.ndarray
    image_bounds: np.ndarray | None = None
    frame: str = WORLD_FRAME

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str) or not self.frame:
            raise CameraError(f"camera frame must be a frame name, got {self.frame!r}", key="frame")
        focal = _float_array("focal", self.focal, (2,))
        if np.any(focal <= 0.0):
            raise CameraError(
                f"camera focal (fα_x, fα_y) must be > 0 px, got {focal.tolist()}", key="focal"
            )
        rotation = _float_array("rotation", self.rotation, (3, 3))
        orthonormality = np.max(np.abs(rotation.T @ rotation - np.eye(3)))
        det = np.linalg.det(rotation)
        if orthonormality > _ROTATION_TOL or abs(det - 1.0) > _ROTATION_TOL:
            raise CameraError(
                f"camera rotation is not a rotation matrix (max |RᵀR − I| = {orthonormality:.2e}, "
                f"det R = {det:.12g}; tolerance {_ROTATION_TOL:g}); build it with "
                "rotation_from_sequence, e.g. [('x', 180), ('z', 0)]",
                key="rotation",
            )
        bounds = self.image_bounds
        if bounds is not None:
            bounds = _float_array("image_bounds", bounds, (2, 2))
            for axis, (low, high) in zip("xy", bounds, strict=True):
                if not low < high:
                    raise CameraError(
                        f"camera image_bounds: {axis}_min = {low:g} px must be < "
                        f"{axis}_max = {high:g} px",
                        key="image_bounds",
                    )
        principal_point = _float_array("principal_point", self.principal_point, (2,))
        position = _float_array("position", self.position, (3,))
        K_perp = focal[:, None] * rotation[:2]
        K_perp.setflags(write=False)
        K_z = rotation[2]
        for name, value in (
            ("focal", focal),
            ("principal_point", principal_point),
            ("rotation", rotation),
            ("position", position),
            ("image_bounds", bounds),
            ("K_perp", K_perp),
            ("K_z", K_z),
            # Python floats for the scalar hot path (measure)
            ("_r", tuple(rotation.ravel().tolist())),
            ("_c", tuple(position.tolist())),
            ("_f", tuple(focal.tolist()) + tuple(principal_point.tolist())),
        ):
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ projection
    def _camera_point(self, p_b: ArrayLike) -> tuple[float, float, float]:
        x, y, z = np.asarray(p_b, dtype=float).tolist()
        cx, cy, cz = self._c
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._r
        dx, dy, dz = x - cx, y - cy, z - cz
        return (
            r00 * dx + r01 * dy + r02 * dz,
            r10 * dx + r11 * dy + r12 * dz,
            r20 * dx + r21 * dy + r22 * dz,
        )

    def _image_point(self, p_b: ArrayLike) -> tuple[float, float, float]:
        """(x_c [px], y_c [px], z_c [m]); CameraError if z_c <= 0."""
        X, Y, z = self._camera_point(p_b)
        if not z > 0.0:
            raise CameraError(
                f"target behind the camera (z_c = {z:.4g} m): the features need z_c > 0"
            )
        fx, fy, ox, oy = self._f
        return fx * X / z + ox, fy * Y / z + oy, z

    def project(self, p_b: ArrayLike) -> tuple[np.ndarray, float]:
        """Image centroid and depth of a base-frame point (eq. 4).

        Parameters
        ----------
        p_b : (3,) array_like
            Target position in the base frame [m].

        Returns
        -------
        p_xy : (2,) ndarray
            ``[x_c, y_c]`` [px].
        z_c : float
            Depth along the optical axis [m], > 0.
        """
        x_c, y_c, z = self._image_point(p_b)
        return np.array((x_c, y_c)), z

    def features(self, p_b: ArrayLike, beta: float) -> np.ndarray:
        """Image features ``p_v = [x_c, y_c, a_c]`` [px, px, px²], ``a_c = (β z_c)^{-2}`` (eq. 7).

        Parameters
        ----------
        p_b : (3,) array_like
            Target position in the base frame [m].
        beta : float
            Depth-to-area constant β [1/(m·px)] (see :class:`SphereTarget`).
        """
        x_c, y_c, z = self._image_point(p_b)
        return np.array((x_c, y_c, (beta * z) ** -2))

    def measure(
        self, p_b: np.ndarray, p_b_dot: np.ndarray, beta: float
    ) -> tuple[np.ndarray, float]:
        """Features and the measured area rate, for the simulation's right-hand side.

        ``ȧ_c = −2 β a_c^{3/2} ż_c = −2 β a_c^{3/2} K_z ṗ_b`` (eq. 8), which the controller may
        use (Remark 4 of the paper); the centroid rate is not measured.

        Parameters
        ----------
        p_b, p_b_dot : (3,) ndarray
            Target position [m] and velocity [m/s] in the base frame (float ndarrays: this is
            the hot path, ≈ 1 µs, so inputs are not converted).
        beta : float
            Depth-to-area constant β [1/(m·px)].

        Returns
        -------
        p_v : (3,) ndarray
            ``[x_c, y_c, a_c]`` [px, px, px²].
        a_dot : float
            ``ȧ_c`` [px²/s].
        """
        x, y, z = p_b.tolist()
        vx, vy, vz = p_b_dot.tolist()
        cx, cy, cz = self._c
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._r
        fx, fy, ox, oy = self._f
        dx, dy, dz = x - cx, y - cy, z - cz
        zc = r20 * dx + r21 * dy + r22 * dz
        if not zc > 0.0:
            self._image_point(p_b)  # raises the behind-the-camera error
        inv_bz = 1.0 / (beta * zc)  # = sqrt(a_c)
        a = inv_bz * inv_bz
        a_dot = -2.0 * beta * a * inv_bz * (r20 * vx + r21 * vy + r22 * vz)
        return (
            np.array(
                (
                    fx * (r00 * dx + r01 * dy + r02 * dz) / zc + ox,
                    fy * (r10 * dx + r11 * dy + r12 * dz) / zc + oy,
                    a,
                )
            ),
            a_dot,
        )

    def feature_jacobian(self, p_b: ArrayLike, J: np.ndarray, beta: float) -> np.ndarray:
        """True feature Jacobian ``J*`` (3×n) of eq. (10), ``ṗ_v = J* θ̇``.

        Parameters
        ----------
        p_b : (3,) array_like
            Target position in the base frame [m].
        J : (3, n) ndarray
            Translational Jacobian of the target, ``ṗ_b = J θ̇`` [m/rad].
        beta : float
            Depth-to-area constant β [1/(m·px)].

        Returns
        -------
        (3, n) ndarray
            Rows ``β a^{1/2} (K⊥ J − (p_xy − O_c) K_z J)`` [px/rad] and
            ``−2 β a^{3/2} K_z J`` [px²/rad], with ``β a^{1/2} = 1/z_c``.
        """
        x_c, y_c, z = self._image_point(p_b)
        J = np.asarray(J, dtype=float)
        kzJ = self.K_z @ J
        ox, oy = self.principal_point
        rows = np.empty((3, J.shape[1]))
        rows[:2] = self.K_perp @ J
        rows[0] -= (x_c - ox) * kzJ
        rows[1] -= (y_c - oy) * kzJ
        rows[:2] /= z
        rows[2] = (-2.0 / (beta * beta * z**3)) * kzJ
        return rows

    def visibility(self, p_b: ArrayLike) -> str | None:
        """Whether the target centre is imaged: None if visible, else a readable reason.

        Parameters
        ----------
        p_b : (3,) array_like
            Target position in the base frame [m].

        Returns
        -------
        str or None
            ``"target behind the camera (z_c = -0.12 m)"`` if ``z_c <= 0``,
            ``"target outside the image (x_c = 812.3 px, y_c = 4.0 px; bounds x [0, 640] px,
            y [0, 480] px)"`` if the centroid leaves :attr:`image_bounds`, else None.
        """
        X, Y, z = self._camera_point(p_b)
        if not z > 0.0:
            return f"target behind the camera (z_c = {z:.2f} m)"
        if self.image_bounds is None:
            return None
        fx, fy, ox, oy = self._f
        x_c, y_c = fx * X / z + ox, fy * Y / z + oy
        (x_min, x_max), (y_min, y_max) = self.image_bounds.tolist()
        if x_min <= x_c <= x_max and y_min <= y_c <= y_max:
            return None
        return (
            f"target outside the image (x_c = {x_c:.1f} px, y_c = {y_c:.1f} px; bounds "
            f"x [{x_min:g}, {x_max:g}] px, y [{y_min:g}, {y_max:g}] px)"
        )


@dataclass(frozen=True)
class SphereTarget:
    """Spherical target, given by its radius or directly by β (exactly one, > 0).

    For a small sphere on the optical axis the projected disc has radius ``fα r_s / z_c`` [px],
    so ``a_c = π fα_x fα_y r_s² / z_c²`` and eq. (7) holds with
    ``β = 1 / (r_s sqrt(π fα_x fα_y))``. β = 0.1 with fα = 581.816 px gives r_s ≈ 9.70 mm.

    Parameters
    ----------
    radius : float, optional
        Sphere radius r_s [m].
    beta : float, optional
        Depth-to-area constant β [1/(m·px)].
    """

    radius: float | None = None
    beta: float | None = None

    def __post_init__(self) -> None:
        if (self.radius is None) == (self.beta is None):
            raise CameraError(
                "sphere target: give exactly one of radius [m] or beta [1/(m·px)], got "
                f"radius={self.radius!r}, beta={self.beta!r}"
            )
        name = "radius" if self.beta is None else "beta"
        value = getattr(self, name)
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if not (math.isfinite(number) and number > 0.0):
            raise CameraError(f"sphere target: {name} must be a finite number > 0, got {value!r}")
        object.__setattr__(self, name, number)

    def beta_for(self, camera: Camera) -> float:
        """β [1/(m·px)] for this camera: given, or ``1 / (r_s sqrt(π fα_x fα_y))``."""
        if self.beta is not None:
            return self.beta
        fx, fy = camera.focal
        return 1.0 / (self.radius * math.sqrt(math.pi * fx * fy))

    def radius_for(self, camera: Camera) -> float:
        """r_s [m] for this camera: given, or ``1 / (β sqrt(π fα_x fα_y))``."""
        if self.radius is not None:
            return self.radius
        fx, fy = camera.focal
        return 1.0 / (self.beta * math.sqrt(math.pi * fx * fy))
