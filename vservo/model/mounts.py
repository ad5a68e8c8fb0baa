"""Where the camera and the target are: fixed in the world or riding a robot frame.

A **mount** places an object (the camera, or the target) on a frame ``f`` of the robot's
Pinocchio model; the world (base) frame ``"universe"`` is a frame that never moves, so one
type covers eye-to-hand (camera on ``universe``, target on the hand), eye-in-hand (camera on
the hand, target on ``universe``) and the paper's scene (camera on ``universe``, the sphere on
the hand). With the frame's world pose ``(R_f, o_f)`` and spatial velocity ``(v_f, ω_f)``
(linear velocity of its origin and angular velocity, world axes):

* :class:`CameraMount` ``(frame, rotation R_cf, position c_f)`` — ``R_cf`` maps frame
  coordinates to camera coordinates and ``c_f`` is the optical centre in the frame, so
  ``p_cam = R_cf (p_f − c_f)`` (on ``universe`` exactly :class:`~vservo.model.camera.Camera`'s
  ``rotation`` and ``position``). In the world: ``R_c = R_cf R_fᵀ`` (world → camera),
  ``c = o_f + R_f c_f``, ``ċ = v_f + ω_f × (R_f c_f)``, ``ω_c = ω_f``.
* :class:`TargetMount` ``(frame, rotation R_ft, offset t_ft)`` — the target's own points
  ``P_i`` (target frame) sit at ``p_f = R_ft P_i + t_ft`` in the frame, so in the world
  ``p_i = o_f + R_f (R_ft P_i + t_ft)`` and ``ṗ_i = v_f + ω_f × (p_i − o_f)``.

:class:`View` joins a camera mount, a target mount and the target's points on one robot and
gives the points in the camera frame, their velocities and their joint Jacobian in one
Pinocchio pass::

    P_i = R_c (p_i − c)
    Ṗ_i = R_c (ṗ_i − ċ − ω_c × (p_i − c))
    ∂P_i/∂θ = R_c (J_i − J_c + [p_i − c]_× J_ω,c)

with ``J_i = J_v,t − [p_i − o_t]_× J_ω,t`` and ``J_c = J_v,f − [R_f c_f]_× J_ω,f`` from the
frames' world-aligned Jacobians. Equivalently, the relative motion is the twist of a camera in
front of a static target, ``Ṗ_i = −v_c − ω_c × P_i`` with (camera frame)::

    v_c = R_c (ċ − ṗ_o − (o_t − c) × ω_t),   ω_c = R_c (ω_c^w − ω_t)

(``ṗ_o``, ``ω_t`` the target frame's origin velocity and angular velocity), which is the
twist the classical interaction matrix multiplies: ``[v_c; ω_c] = T(θ) θ̇``. A feature model
(:mod:`vservo.model.features`) turns the points into image features: ``s = s(P)``,
``ṡ = (∂s/∂P) Ṗ``, ``J_s = (∂s/∂P)(∂P/∂θ) = L T``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from vservo.kernels import compiled as kernels
from vservo.model.camera import WORLD_FRAME, Camera, CameraError
from vservo.model.robot import Robot

__all__ = ["WORLD_FRAME", "CameraMount", "TargetMount", "View", "ViewKinematics"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_ROTATION_TOL = 1e-9


def _rotation(name: str, value: ArrayLike) -> np.ndarray:
    R = np.array(value, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise CameraError(f"{name} must be a finite 3×3 rotation matrix", key="rotation")
    error = np.max(np.abs(R.T @ R - np.eye(3)))
    if error > _ROTATION_TOL or abs(np.linalg.det(R) - 1.0) > _ROTATION_TOL:
        raise CameraError(
            f"{name} is not a rotation matrix (max |RᵀR − I| = {error:.2e}, det R = "
            f"{np.linalg.det(R):.12g}); build it with rotation_from_sequence",
            key="rotation",
        )
    R.setflags(write=False)
    return R


def _vector(name: str, value: ArrayLike, key: str) -> np.ndarray:
    v = np.array(value, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise CameraError(f"{name} must be 3 finite numbers [m], got {value!r}", key=key)
    v.setflags(write=False)
    return v


_skew = pin.skew
"""``[w]_×`` with ``[w]_× u = w × u`` (Pinocchio's: ≈ 0.7 µs, a numpy array built in Python ≈ 5)."""


@dataclass(frozen=True, eq=False)
class CameraMount:
    """The camera's pose on a robot frame (module docs): ``p_cam = R_cf (p_f − c_f)``.

    Parameters
    ----------
    frame : str
        A frame of the robot's model; ``"universe"`` (default) is the fixed world frame.
    rotation : (3, 3) array_like
        ``R_cf``, frame → camera (on ``universe``: :class:`~vservo.model.camera.Camera`'s rotation).
    position : (3,) array_like
        Optical centre ``c_f`` in the frame [m].
    """

    frame: str = WORLD_FRAME
    rotation: ArrayLike = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    position: ArrayLike = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation", _rotation("camera mount rotation", self.rotation))
        object.__setattr__(
            self, "position", _vector("camera mount position", self.position, "position")
        )

    @classmethod
    def of(cls, camera: Camera) -> CameraMount:
        """The mount of a :class:`~vservo.model.camera.Camera`: its frame, rotation and optical
        centre (one camera description for the sphere and for image points)."""
        return cls(camera.frame, camera.rotation, camera.position)

    @property
    def fixed(self) -> bool:
        """True when the camera cannot move (mounted on the world frame)."""
        return self.frame == WORLD_FRAME


@dataclass(frozen=True, eq=False)
class TargetMount:
    """The target's pose on a robot frame (module docs): ``p_f = R_ft P + t_ft``.

    Parameters
    ----------
    frame : str
        A frame of the robot's model (e.g. the hand), or ``"universe"`` for a target fixed
        in the world.
    rotation : (3, 3) array_like
        ``R_ft``, target → frame (the target's axes in the frame).
    offset : (3,) array_like
        ``t_ft``, the target frame's origin in the frame [m].
    """

    frame: str = WORLD_FRAME
    rotation: ArrayLike = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    offset: ArrayLike = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation", _rotation("target mount rotation", self.rotation))
        object.__setattr__(self, "offset", _vector("target mount offset", self.offset, "offset"))


@dataclass(frozen=True)
class ViewKinematics:
    """The target's points seen from the camera at one ``(q, v)``.

    Attributes
    ----------
    P : (N, 3) ndarray
        Points in the camera frame [m] (z along the optical axis).
    P_dot : (N, 3) ndarray
        Their velocities in the camera frame [m/s] (the camera's own motion included).
    twist : (6, n) ndarray or None
        ``T(θ)``: the camera's motion relative to the target as the twist ``[v_c; ω_c] = T θ̇``
        of a camera moving in front of a static target (camera frame), so that every point
        obeys ``Ṗ_i = −v_c − ω_c × P_i`` — the convention of the interaction matrix
        (:meth:`vservo.model.features.FeatureModel.interaction_matrix`), ``J_s = L T``. When asked.
    """

    P: np.ndarray
    P_dot: np.ndarray
    twist: np.ndarray | None = None
    points_jacobian: np.ndarray | None = None
    """:attr:`dP_dq` when computed with the twist (the compiled view), else None."""

    @property
    def dP_dq(self) -> np.ndarray | None:
        """``∂vec(P)/∂θ`` (3N × n, row-major ``vec``: ``[X_0, Y_0, Z_0, X_1, ...]``) [m/rad]:
        ``[P_i]_× T_ω − T_v`` per point; None without the twist."""
        T = self.twist
        if T is None:
            return None
        if self.points_jacobian is not None:
            return self.points_jacobian
        out = np.empty((3 * len(self.P), T.shape[1]))
        for i, P_i in enumerate(self.P):
            out[3 * i : 3 * i + 3] = _skew(P_i) @ T[3:] - T[:3]
        return out


class View:
    """A camera mount and a target mount on one robot: the target's points in the camera frame.

    Parameters
    ----------
    robot : Robot
        The robot whose frames carry the mounts (its plant model, for the true view).
    camera : CameraMount
    target : TargetMount
    points : (N, 3) array_like
        The target's points in its own frame [m] (a sphere: its centre, ``[[0, 0, 0]]``).
    """

    def __init__(
        self, robot: Robot, camera: CameraMount, target: TargetMount, points: ArrayLike
    ) -> None:
        model = robot.model
        for role, mount in (("camera", camera), ("target", target)):
            if not model.existFrame(mount.frame):
                names = sorted({f.name for f in model.frames})
                raise CameraError(
                    f"{role} mount: robot {robot.name!r} has no frame {mount.frame!r}; "
                    f"frames: {', '.join(names)}",
                    key="frame",
                )
        P = np.array(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 1 or not np.all(np.isfinite(P)):
            raise CameraError("target points must be a finite (N, 3) array [m], N ≥ 1")
        if camera.frame == target.frame:
            raise CameraError(
                f"camera and target are both mounted on frame {camera.frame!r}: the camera "
                "would never see the target move",
                key="frame",
            )
        self.robot, self.camera, self.target = robot, camera, target
        self.model = model
        self.camera_fid = model.getFrameId(camera.frame)
        self.target_fid = model.getFrameId(target.frame)
        # the points in the target mount's frame: p_f = R_ft P + t_ft
        self.points_in_frame = P @ target.rotation.T + target.offset
        self.n_points = P.shape[0]
        # the compiled view's arguments fixed for this view (vservo/_mounts.c: any number of
        # points and joints), copies bound by reference, so read-only
        self._fixed = (
            np.array(camera.rotation, float).ravel(),
            np.array(camera.position, float),
            np.array(self.points_in_frame, float).ravel(),
            np.array(model.frames[self.camera_fid].placement.translation),
            np.array(model.frames[self.target_fid].placement.translation),
        )
        for fixed in self._fixed:
            fixed.setflags(write=False)
        self._views: dict[int, tuple[pin.Data, tuple[np.ndarray, ...] | None]] = {}

    def camera_pose(self, data: pin.Data) -> tuple[np.ndarray, np.ndarray]:
        """``(R_c, c)``: world → camera rotation and the optical centre in the world [m], from
        frame placements already updated in ``data``."""
        frame = data.oMf[self.camera_fid]
        R_f = frame.rotation
        return self.camera.rotation @ R_f.T, frame.translation + R_f @ self.camera.position

    def __getstate__(self) -> dict:
        """The view without its cache of views into Pinocchio data (views do not survive a
        pickle: they would come back as copies)."""
        state = self.__dict__.copy()
        state["_views"] = {}
        return state

    def __setstate__(self, state: dict) -> None:
        """Unpickled: the kernel's fixed arguments read-only again."""
        self.__dict__.update(state)
        for fixed in self._fixed:
            fixed.setflags(write=False)

    def _data_views(self, data: pin.Data) -> tuple[np.ndarray, ...] | None:
        """What the compiled view reads from ``data``, as views (found once per ``data``):
        each frame's placement and its parent joint's world rotation and spatial velocity
        (rotations as their column-major memory); None without the kernels or when these
        bindings return copies (checked: after two passes each view must follow)."""
        entry = self._views.get(id(data))
        if entry is not None and entry[0] is data:
            return entry[1]
        model = self.model

        def fetch():
            out = []
            for fid in (self.camera_fid, self.target_fid):
                joint = model.frames[fid].parentJoint
                out += [data.oMf[fid].rotation.T, data.oMf[fid].translation]
                out += [data.oMi[joint].rotation.T, data.v[joint].vector]
            return out

        views = None
        if kernels is not None:
            views = tuple(fetch())
            q0 = pin.neutral(model)
            for k, q in enumerate((q0, q0 + 0.5)):
                self._pass(q, np.full(model.nv, 0.3 + k), data, False)
                if not all(np.array_equal(a, b) for a, b in zip(views, fetch(), strict=True)):
                    views = None
                    break
        if len(self._views) > 64:  # data objects come and go (each controller has its own)
            self._views.clear()
        self._views[id(data)] = (data, views)
        return views

    def _pass(self, q: np.ndarray, v: np.ndarray, data: pin.Data, jacobian: bool) -> None:
        """Pinocchio's pass: joint placements and velocities (and Jacobians), and the two
        frames' placements (not every frame's)."""
        model = self.model
        pin.forwardKinematics(model, data, q, v)
        if jacobian:
            pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, self.camera_fid)
        pin.updateFramePlacement(model, data, self.target_fid)

    def kinematics(self, q: np.ndarray, v: np.ndarray, data: pin.Data, *, jacobian=False):
        """:class:`ViewKinematics` at ``(q, v)``, computed in ``data`` (one forward pass):
        :meth:`kinematics_reference`'s equations through the compiled view
        (``vservo/_mounts.c``) when the kernels are built, the same to rounding."""
        views = self._data_views(data)
        if views is None:
            return self.kinematics_reference(q, v, data, jacobian=jacobian)
        self._pass(q, v, data, jacobian)
        N = self.n_points
        P, P_dot = np.empty((N, 3)), np.empty((N, 3))
        if not jacobian:
            kernels.view_kinematics(*self._fixed, *views, P, P_dot)
            return ViewKinematics(P, P_dot)
        model, lwa = self.model, _LWA
        J_cam = pin.getFrameJacobian(model, data, self.camera_fid, lwa)
        J_tgt = pin.getFrameJacobian(model, data, self.target_fid, lwa)
        twist, dP_dq = np.empty((6, model.nv)), np.empty((3 * N, model.nv))
        # J.T: C-ordered, its memory J's columns (the kernel reads column-major Jacobians)
        kernels.view_kinematics(*self._fixed, *views, P, P_dot,
                                np.ascontiguousarray(J_cam.T), np.ascontiguousarray(J_tgt.T),
                                twist, dP_dq)  # fmt: skip
        return ViewKinematics(P, P_dot, twist, dP_dq)

    def kinematics_reference(
        self, q: np.ndarray, v: np.ndarray, data: pin.Data, *, jacobian: bool = False
    ) -> ViewKinematics:
        """:class:`ViewKinematics` at ``(q, v)`` in numpy, the equations of the module docs:
        the specification the compiled view is tested against."""
        model = self.model
        self._pass(q, v, data, jacobian)
        cam, tgt = data.oMf[self.camera_fid], data.oMf[self.target_fid]
        R_c, c = self.camera_pose(data)
        arm_c = cam.rotation @ self.camera.position  # camera centre − frame origin (world)
        vel_c = pin.getFrameVelocity(model, data, self.camera_fid, _LWA)
        w_c = vel_c.angular
        W_c = _skew(w_c)  # w_c × · (np.cross costs 15-60 µs a call)
        c_dot = vel_c.linear + W_c @ arm_c
        arms_t = self.points_in_frame @ tgt.rotation.T  # p_i − o_t (world)
        p = tgt.translation + arms_t
        vel_t = pin.getFrameVelocity(model, data, self.target_fid, _LWA)
        p_dot = vel_t.linear + arms_t @ _skew(vel_t.angular).T
        d = p - c
        P = d @ R_c.T
        P_dot = (p_dot - c_dot - d @ W_c.T) @ R_c.T
        twist = None
        if jacobian:
            J_cam = pin.getFrameJacobian(model, data, self.camera_fid, _LWA)
            J_tgt = pin.getFrameJacobian(model, data, self.target_fid, _LWA)
            J_c = J_cam[:3] - _skew(arm_c) @ J_cam[3:]
            twist = np.empty((6, model.nv))
            twist[:3] = R_c @ (J_c - J_tgt[:3] - _skew(tgt.translation - c) @ J_tgt[3:])
            twist[3:] = R_c @ (J_cam[3:] - J_tgt[3:])
        return ViewKinematics(P, P_dot, twist)
