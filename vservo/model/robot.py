"""Robot model: a Pinocchio model plus the target point (sphere centre) the camera watches.

A :class:`Robot` is immutable after construction (Pinocchio's Model/Data split): every
algorithm takes a ``pin.Data`` workspace, one per role (plant, nominal model, plotting...).
It is loaded from

* a URDF path (``"/path/arm.urdf"``),
* a URDF shipped in :mod:`vservo.robots` by name (``"paper_3r"``), or
* an example-robot-data name (``"ur5"``, ``"panda"``...),

with a named target frame, an optional offset of the sphere centre in that frame and optional
locked joints (Pinocchio's reduced model, e.g. the Panda fingers).

Conventions: ``q`` and ``v`` are joint positions and velocities (rad, rad/s); vservo requires
``nq == nv`` (revolute/prismatic joints) so that ``q`` integrates as a plain vector. The
target Jacobian ``J`` is the 3×n translational Jacobian of the target point in the world
(base) frame, ``ṗ_b = J(q) q̇`` (eq. 1 of the paper), i.e. the linear rows of Pinocchio's
``LOCAL_WORLD_ALIGNED`` frame Jacobian.
"""

from __future__ import annotations

import contextlib
import difflib
import functools
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from vservo.kernels import compiled as kernels
from vservo.shipped import shipped_folder

__all__ = ["Robot", "RobotError", "TargetKinematics", "available_robots"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TARGET_FRAME = "vservo_target"


_skew = pin.skew
"""``[w]×``, the cross-product matrix: ``[w]× x = w × x`` (Pinocchio's: ≈ 0.7 µs against ≈ 5 µs
for a numpy array built in Python)."""


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` for 3-vectors, the same floating-point operations as ``np.cross`` (whose axis
    handling costs ≈ 60 µs a call where a numpy add costs 1 µs)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def _locked_q(source: str, name: str, joint: pin.JointModel, value) -> np.ndarray:
    """The configuration entries of a locked joint from its ``lock_configuration`` value.

    One number is the joint position: the angle [rad] of a revolute joint, written as
    ``(cos θ, sin θ)`` for a continuous one (nq = 2, nv = 1), or the offset [m] of a prismatic
    one. Other joints (spherical, free...) take their ``nq`` configuration numbers as a list.
    """
    try:
        values = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        values = np.array([np.nan])
    if values.size == 1 and joint.nv == 1 and joint.nq == 2:
        angle = float(values[0])
        values = np.array([np.cos(angle), np.sin(angle)])
    if values.shape != (joint.nq,) or not np.all(np.isfinite(values)):
        want = (
            "a number"
            if joint.nq == 1 or (joint.nq == 2 and joint.nv == 1)
            else (f"{joint.nq} numbers (its configuration)")
        )
        raise RobotError(
            f"robot {source!r}: lock_configuration.{name} ({joint.shortname()}) needs {want}, "
            f"got {value!r}",
            key="lock_configuration",
        )
    return values


class RobotError(ValueError):
    """A robot cannot be loaded or used as asked; the message says why and what is valid.

    ``key`` names the offending :meth:`Robot.load` argument (``"source"``,
    ``"target_frame"``, ``"target_offset"``, ``"locked_joints"``, ``"lock_configuration"``)
    so that config errors can point at it.
    """

    def __init__(self, message: str, key: str = "source") -> None:
        super().__init__(message)
        self.key = key


@dataclass(slots=True)
class TargetKinematics:
    """Kinematics of the target point at one (q, v), computed once and shared.

    Attributes
    ----------
    q, v : (n,) joint positions [rad] and velocities [rad/s].
    p : (3,) target position in the base frame [m] (or relative to a frame, in its coordinates:
        :meth:`Robot.target_kinematics` with ``frame_id``).
    p_dot : (3,) target velocity ``J q̇`` [m/s].
    J : (3, n) translational Jacobian, or None when not requested.
    J_dot : (3, n) its time derivative along ``v``, or None when not requested.
    data : the ``pin.Data`` the quantities were computed in (joint placements etc. are valid).
    """

    q: np.ndarray
    v: np.ndarray
    p: np.ndarray
    p_dot: np.ndarray
    J: np.ndarray | None
    J_dot: np.ndarray | None
    data: pin.Data


class _Captured:
    def __init__(self, fh) -> None:
        self.fh = fh

    def text(self) -> str:
        self.fh.flush()
        self.fh.seek(0)
        return self.fh.read().decode(errors="replace")


@contextlib.contextmanager
def _native_stderr():
    """Capture what C++ code (urdfdom) writes to file descriptor 2 while parsing a URDF.

    On success the captured text is written back to stderr unchanged; on failure the caller
    folds its first line into a one-line error message (the CLI promises one line).
    """
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        yield _Captured(tempfile.TemporaryFile())
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as fh:
        os.dup2(fh.fileno(), fd)
        captured = _Captured(fh)
        failed = False
        try:
            yield captured
        except BaseException:
            failed = True
            raise
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            if not failed:
                text = captured.text()
                if text:
                    sys.stderr.write(text)


def _shipped_robots() -> dict[str, Path]:
    folder = shipped_folder("robots")
    return {
        Path(entry.name).stem: Path(str(entry))
        for entry in folder.iterdir()
        if entry.name.endswith(".urdf")
    }


def _erd_robots() -> list[str]:
    import example_robot_data as erd

    return sorted(erd.ROBOTS)


def available_robots() -> dict[str, list[str]]:
    """Names accepted by :meth:`Robot.load`: shipped URDFs and example-robot-data robots."""
    return {"shipped": sorted(_shipped_robots()), "example-robot-data": _erd_robots()}


def _did_you_mean(name: str, choices: list[str]) -> str:
    close = difflib.get_close_matches(name, choices, n=3)
    return f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""


class Robot:
    """Immutable robot model with a target point.

    Parameters
    ----------
    model : pin.Model
        Fixed-base model with ``nq == nv``. It is copied; the copy gets one extra frame,
        ``"vservo_target"``, at the sphere centre (replacing the one of a model taken from
        another Robot, e.g. to build a nominal robot from a plant).
    target_frame : str
        Name of the frame the sphere is attached to.
    target_offset : (3,) array_like, optional
        Sphere centre in ``target_frame`` coordinates [m]. Default zero.
    name : str, optional
        Display name. Default ``model.name``.
    visual_model, collision_model : pin.GeometryModel, optional
        Kept for visualization only.
    source : str, optional
        Where the model came from (for messages and result metadata).

    Raises
    ------
    RobotError
        Unknown frame (the message lists the frames), a joint with ``nq != nv`` (named), or a
        floating base.
    """

    def __init__(
        self,
        model: pin.Model,
        target_frame: str,
        target_offset=None,
        *,
        name: str | None = None,
        visual_model: pin.GeometryModel | None = None,
        collision_model: pin.GeometryModel | None = None,
        source: str | None = None,
    ) -> None:
        self.source = source or model.name
        self.name = name or model.name
        for jid in range(1, model.njoints):
            joint = model.joints[jid]
            if joint.nq != joint.nv:
                raise RobotError(
                    f"robot {self.source!r}: joint {model.names[jid]!r} ({joint.shortname()}) "
                    f"has nq={joint.nq} != nv={joint.nv}; vservo integrates q as a vector, so "
                    "continuous/spherical/free joints are not supported: make it a revolute "
                    "joint with limits or lock it (locked_joints)."
                )
        named = [f for f in model.frames if f.name == target_frame]
        if len(named) > 1:
            choices = "; ".join(
                f"{f.type.name.lower()} frame on joint {model.names[f.parentJoint]!r}"
                for f in named
            )
            raise RobotError(
                f"robot {self.source!r}: {len(named)} frames are named {target_frame!r} "
                f"({choices}); name a unique frame (vservo cannot tell which carries the target)",
                key="target_frame",
            )
        if not model.existFrame(target_frame):
            frames = [f.name for f in model.frames if f.name != "universe"]
            raise RobotError(
                f"robot {self.source!r} has no frame {target_frame!r}."
                f"{_did_you_mean(target_frame, frames)} Available frames: {', '.join(frames)}",
                key="target_frame",
            )
        offset = np.zeros(3) if target_offset is None else np.asarray(target_offset, float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise RobotError(
                f"target_offset must be 3 finite numbers [m], got {target_offset!r}",
                key="target_offset",
            )
        self.model = model.copy()
        parent_id = self.model.getFrameId(target_frame)
        parent = self.model.frames[parent_id]
        placement = parent.placement * pin.SE3(np.eye(3), offset)
        self.target_frame = target_frame
        self.target_offset = offset
        parent_frame = parent.parentFrame if target_frame == TARGET_FRAME else parent_id
        target = pin.Frame(
            TARGET_FRAME, parent.parentJoint, parent_frame, placement, pin.FrameType.OP_FRAME
        )
        if self.model.existFrame(TARGET_FRAME):  # a model taken from another Robot
            self.target_frame_id = self.model.getFrameId(TARGET_FRAME)
            self.model.frames[self.target_frame_id] = target
        else:
            self.target_frame_id = self.model.addFrame(target)
        self._geometry: tuple[pin.GeometryModel | None, pin.GeometryModel | None] | None = (
            visual_model,
            collision_model,
        )
        self._geometry_source: tuple | None = None  # set by load(): how to read them again
        self.n = self.model.nv
        self.joint_names = list(self.model.names)[1:]
        self._scratch = self.model.createData()
        self._views: dict[tuple[int, int], tuple[pin.Data, tuple[np.ndarray, ...] | None]] = {}

    @property
    def visual_model(self) -> pin.GeometryModel | None:
        """The visual geometry (meshes), for visualization only; ``None`` when there is none."""
        return self._geometries()[0]

    @property
    def collision_model(self) -> pin.GeometryModel | None:
        """The collision geometry, kept beside the visual one; ``None`` when there is none."""
        return self._geometries()[1]

    def _geometries(self) -> tuple[pin.GeometryModel | None, pin.GeometryModel | None]:
        """The geometry models, read again from the robot's source after a pickle left them
        out (see :meth:`__getstate__`). A source that no longer reads (a URDF file moved, a
        worker on another machine) gives no geometry, with a warning: visualization then draws
        the links as cylinders, and nothing else uses the meshes."""
        if self._geometry is None:
            source, package_dirs, locked, configuration = self._geometry_source
            try:
                model, visual, collision = Robot._load_model(source, list(package_dirs))
                if locked:
                    _, visual, collision = Robot._lock(
                        source, model, visual, collision, list(locked), dict(configuration)
                    )
            except RobotError as exc:
                warnings.warn(
                    f"robot {self.source!r}: its meshes could not be read again after "
                    f"unpickling ({exc}); it has no visual geometry",
                    RuntimeWarning,
                    stacklevel=3,
                )
                visual = collision = None
            self._geometry = (visual, collision)
        return self._geometry

    def __getstate__(self) -> dict:
        """The robot without its cache of views into Pinocchio data (views do not survive a
        pickle: they would come back as copies) and, for a robot made by :meth:`load`, without
        its meshes: they are read again from the source when first asked for (the UR5's
        pickle shrinks from 187 to 0.2 MB, the Panda's from 255 to 0.4 MB). A robot built
        from geometry models passed in keeps them."""
        state = self.__dict__.copy()
        state["_views"] = {}
        if self._geometry_source is not None:
            state["_geometry"] = None
        return state

    def __copy__(self) -> Robot:
        """A shallow copy with the same geometry (only a pickle leaves it out) and no cache of
        views (e.g. a plant with scaled masses, which gets a model of its own)."""
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        other._views = {}
        return other

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(
        cls,
        source: str,
        target_frame: str | None = None,
        target_offset=None,
        locked_joints=(),
        lock_configuration=None,
        package_dirs=(),
    ) -> Robot:
        """Load a robot from a URDF path, a shipped name or an example-robot-data name.

        Parameters
        ----------
        source : str
            URDF path, a name in :mod:`vservo.robots` (``"paper_3r"``) or an
            example-robot-data name (``"ur5"``, ``"panda"``).
        target_frame : str, optional
            Frame carrying the sphere. Default: the last frame of the model.
        target_offset : (3,) array_like, optional
            Sphere centre in the target frame [m].
        locked_joints : sequence of str
            Joints removed through ``pin.buildReducedModel``, fixed at ``lock_configuration``.
        lock_configuration : dict[str, float], optional
            Positions of locked joints [rad or m]; default the neutral configuration.
        package_dirs : sequence of str
            Folders searched for ``package://<name>/...`` mesh paths of a URDF (each folder
            contains ``<name>/``); the URDF's own folder is always searched. Meshes are only
            needed for visualization: a URDF whose meshes are missing still loads.
        """
        model, visual, collision = cls._load_model(source, [str(d) for d in package_dirs])
        if locked_joints:
            model, visual, collision = cls._lock(
                source, model, visual, collision, list(locked_joints), lock_configuration or {}
            )
        if target_frame is None:
            target_frame = model.frames[len(model.frames) - 1].name
        robot = cls(
            model,
            target_frame,
            target_offset,
            visual_model=visual,
            collision_model=collision,
            source=source,
        )
        path = Path(source).expanduser()
        robot._geometry_source = (
            str(path.resolve()) if path.is_file() else source,
            tuple(str(Path(d).resolve()) for d in package_dirs),
            tuple(locked_joints),
            dict(lock_configuration or {}),
        )
        return robot

    @staticmethod
    def _load_model(source: str, package_dirs: list[str]):
        """``(model, visual, collision)`` of ``source``, parsed once per process: a sweep or a
        comparison builds one experiment per run, and parsing the UR5's URDF with its meshes
        costs ≈ 0.37 s (the Panda's 0.65 s) against ≈ 5 ms for everything else. The cached
        objects are never modified (a :class:`Robot` copies its model; reductions make new
        ones); a URDF file is re-read when its size or modification time changes."""
        path = Path(source).expanduser()
        stamp = None
        if path.is_file():
            info = path.stat()
            stamp = (str(path.resolve()), info.st_mtime_ns, info.st_size)
        return Robot._load_model_cached(source, tuple(package_dirs), stamp)

    @staticmethod
    @functools.lru_cache(maxsize=8)
    def _load_model_cached(source: str, package_dirs: tuple[str, ...], stamp):
        package_dirs = list(package_dirs)
        path = Path(source).expanduser()
        if path.suffix.lower() == ".urdf" or path.is_file():
            if not path.is_file():
                raise RobotError(f"URDF file {str(path)!r} does not exist")
            for folder in package_dirs:
                if not Path(folder).is_dir():
                    raise RobotError(f"package dir {folder!r} is not a folder", key="package_dirs")
            return Robot._parse_urdf(path, [str(path.parent), *package_dirs])
        shipped = _shipped_robots()
        if source in shipped:
            return Robot._parse_urdf(shipped[source], [str(shipped[source].parent)])
        erd_names = _erd_robots()
        if source in erd_names:
            import example_robot_data as erd

            try:
                wrapper = erd.load(source)
            except Exception as exc:  # the loaders raise anything (ImportError for SDF models)
                raise RobotError(
                    f"example-robot-data cannot load {source!r}: {type(exc).__name__}: {exc}"
                ) from None
            return wrapper.model, wrapper.visual_model, wrapper.collision_model
        choices = sorted(shipped) + erd_names
        raise RobotError(
            f"unknown robot {source!r}.{_did_you_mean(source, choices)} Give a URDF path, a "
            f"shipped robot ({', '.join(sorted(shipped))}) or an example-robot-data name "
            f"({', '.join(erd_names)})."
        )

    @staticmethod
    def _parse_urdf(path: Path, package_dirs: list[str]):
        with _native_stderr() as native:
            try:
                model = pin.buildModelFromUrdf(str(path))
            except (RuntimeError, ValueError) as exc:
                detail = " ".join(line.strip() for line in native.text().splitlines()[:1])
                detail = f" ({detail})" if detail else ""
                raise RobotError(f"URDF {str(path)!r} does not parse: {exc}{detail}") from exc
        try:
            visual = pin.buildGeomFromUrdf(
                model, str(path), pin.GeometryType.VISUAL, package_dirs=package_dirs
            )
            collision = pin.buildGeomFromUrdf(
                model, str(path), pin.GeometryType.COLLISION, package_dirs=package_dirs
            )
        except (RuntimeError, ValueError):
            visual = collision = None  # meshes are optional: dynamics do not need them
        return model, visual, collision

    @staticmethod
    def _lock(source, model, visual, collision, names, configuration):
        q_ref = pin.neutral(model)
        ids = []
        for name in names:
            if not model.existJointName(name):
                joints = list(model.names)[1:]
                raise RobotError(
                    f"robot {source!r}: cannot lock unknown joint {name!r}."
                    f"{_did_you_mean(name, joints)} Joints: {', '.join(joints)}",
                    key="locked_joints",
                )
            jid = model.getJointId(name)
            ids.append(jid)
            if name in configuration:
                joint = model.joints[jid]
                q_ref[joint.idx_q : joint.idx_q + joint.nq] = _locked_q(
                    source, name, joint, configuration[name]
                )
        unknown = set(configuration) - set(names)
        if unknown:
            raise RobotError(
                f"robot {source!r}: lock_configuration names joints that are not locked: "
                f"{', '.join(sorted(unknown))}",
                key="lock_configuration",
            )
        try:
            if visual is not None and collision is not None:
                model, (visual, collision) = pin.buildReducedModel(
                    model, [visual, collision], ids, q_ref
                )
                return model, visual, collision
            return pin.buildReducedModel(model, ids, q_ref), None, None
        except ValueError as exc:  # e.g. two frames of one name: Pinocchio cannot reduce
            raise RobotError(
                f"robot {source!r}: Pinocchio cannot lock {', '.join(names)}: {exc}",
                key="locked_joints",
            ) from None

    # ------------------------------------------------------------------ kinematics
    def new_data(self) -> pin.Data:
        """A fresh Pinocchio workspace for this model (one per role)."""
        return self.model.createData()

    def target_kinematics(
        self,
        q: np.ndarray,
        v: np.ndarray,
        data: pin.Data,
        *,
        jacobian: bool = False,
        jacobian_dot: bool = False,
        frame_id: int | None = None,
    ) -> TargetKinematics:
        """Target position, velocity and (optionally) Jacobian and its rate, in one pass.

        Cost (UR5): ≈ 1 µs for p and ṗ, ≈ 2 µs with J, ≈ 3 µs with J and J̇.

        ``J_dot`` is the time derivative of J along v, so that the target's classical
        acceleration is ``p̈ = J q̈ + J̇ q̇``.

        With ``frame_id`` (a frame of the model, e.g. the one a camera is mounted on, from
        :meth:`frame_id`) every quantity is of the target **relative to that frame**, in its
        coordinates: with the frame's pose ``(R_F, o_F)``, its velocity ``v_F``, angular
        velocity ``ω_F`` and Jacobian rows ``J_vF``, ``J_ωF`` (world-aligned), and
        ``d = p − o_F``::

            r = R_Fᵀ d,   ṙ = R_Fᵀ (ṗ − v_F − ω_F × d) = J_r q̇,
            J_r = R_Fᵀ A,  A = J − J_vF + [d]× J_ωF,   J̇_r = R_Fᵀ (Ȧ − [ω_F]× A),
            Ȧ = J̇ − J̇_vF + [ḋ]× J_ωF + [d]× J̇_ωF,   ḋ = ṗ − v_F.

        For a frame fixed in the world this is the target in that frame's coordinates.
        """
        if frame_id is not None:
            return self._relative_kinematics(q, v, data, frame_id, jacobian, jacobian_dot)
        model, fid = self.model, self.target_frame_id
        if jacobian_dot:
            J, J_dot = self.target_jacobians(q, v, data)
            p_dot = J @ v
        elif jacobian:
            pin.forwardKinematics(model, data, q, v)
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacement(model, data, fid)
            J = pin.getFrameJacobian(model, data, fid, _LWA)[:3]
            J_dot = None
            p_dot = J @ v
        else:
            pin.forwardKinematics(model, data, q, v)
            pin.updateFramePlacement(model, data, fid)
            J = J_dot = None
            p_dot = pin.getFrameVelocity(model, data, fid, _LWA).linear
        p = data.oMf[fid].translation.copy()
        return TargetKinematics(q, v, p, p_dot, J, J_dot, data)

    def target_jacobians(
        self, q: np.ndarray, v: np.ndarray, data: pin.Data
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(J, J̇)`` of the target in the world (3×n each, m/rad and m/(rad·s)), in one
        Pinocchio pass that also leaves the joint placements, velocities and the target
        frame's placement in ``data`` (≈ 2 µs for the Panda: the hot path of camera-only
        IBVS; :meth:`target_kinematics` adds p and ṗ)."""
        model, fid = self.model, self.target_frame_id
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        pin.updateFramePlacement(model, data, fid)
        J = pin.getFrameJacobian(model, data, fid, _LWA)[:3]
        return J, pin.getFrameJacobianTimeVariation(model, data, fid, _LWA)[:3]

    def frame_id(self, name: str) -> int:
        """The id of the frame ``name`` (``"universe"`` is the world); RobotError naming the
        frames when there is none, or several."""
        model = self.model
        named = [f for f in model.frames if f.name == name]
        if len(named) != 1:
            frames = [f.name for f in model.frames]
            what = "no frame" if not named else f"{len(named)} frames named"
            raise RobotError(
                f"robot {self.source!r} has {what} {name!r}.{_did_you_mean(name, frames)} "
                f"Available frames: {', '.join(frames)}",
                key="frame",
            )
        return model.getFrameId(name)

    def _relative_views(self, data: pin.Data, frame_id: int) -> tuple[np.ndarray, ...] | None:
        """What the compiled relative kinematics read from ``data``, as views found once per
        ``(data, frame_id)``: the frame's placement, the target frame's origin and both frames'
        parent joints (world rotation as its column-major memory, spatial velocity), after
        the frames' fixed arms; None without the kernels or when these bindings return copies
        (checked: after two passes each view must follow)."""
        key = (id(data), frame_id)
        entry = self._views.get(key)
        if entry is not None and entry[0] is data:
            return entry[1]
        model, tid = self.model, self.target_frame_id
        joint_F, joint_t = model.frames[frame_id].parentJoint, model.frames[tid].parentJoint

        def fetch():
            return (
                data.oMf[frame_id].rotation.T, data.oMf[frame_id].translation,
                data.oMi[joint_F].rotation.T, data.v[joint_F].vector,
                data.oMf[tid].translation, data.oMi[joint_t].rotation.T, data.v[joint_t].vector,
            )  # fmt: skip

        views = None
        if kernels is not None:
            views = fetch()
            q0 = pin.neutral(model)
            for k, q in enumerate((q0, q0 + 0.5)):
                pin.forwardKinematics(model, data, q, np.full(model.nv, 0.3 + k))
                pin.updateFramePlacement(model, data, frame_id)
                pin.updateFramePlacement(model, data, tid)
                if not all(np.array_equal(a, b) for a, b in zip(views, fetch(), strict=True)):
                    views = None
                    break
            if views is not None:
                arm_F = np.array(model.frames[frame_id].placement.translation)
                arm_t = np.array(model.frames[tid].placement.translation)
                R_F, o_F, R_jF, m_F, p_t, R_jt, m_t = views
                views = (R_F, o_F, R_jF, m_F, arm_F, p_t, R_jt, m_t, arm_t)
        if len(self._views) > 64:  # data objects come and go
            self._views.clear()
        self._views[key] = (data, views)
        return views

    def _frames_pass(self, q, v, data, frame_id, jacobian, jacobian_dot) -> None:
        """Pinocchio's pass for :meth:`_relative_kinematics`: placements and velocities of
        every joint, the joint Jacobians (and their rate) when asked, then the placements of
        the frame ``frame_id`` and of the target."""
        model = self.model
        if jacobian_dot:  # its forward pass leaves the placements and velocities too
            pin.computeJointJacobiansTimeVariation(model, data, q, v)
        else:
            pin.forwardKinematics(model, data, q, v)
        if jacobian and not jacobian_dot:
            pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, frame_id)
        pin.updateFramePlacement(model, data, self.target_frame_id)

    def _relative_kinematics(self, q, v, data, frame_id, jacobian, jacobian_dot):
        """:meth:`target_kinematics` relative to the frame ``frame_id`` (its docstring):
        :meth:`_relative_kinematics_reference`'s equations through the compiled kernel
        (``vservo/_mounts.c``) when the kernels are built, the same to rounding."""
        views = self._relative_views(data, frame_id)
        if views is None:
            return self._relative_kinematics_reference(q, v, data, frame_id, jacobian, jacobian_dot)
        model, tid = self.model, self.target_frame_id
        self._frames_pass(q, v, data, frame_id, jacobian, jacobian_dot)
        r, r_dot = np.empty(3), np.empty(3)
        J_r = J_r_dot = None
        if not (jacobian or jacobian_dot):
            kernels.relative_kinematics(*views, r, r_dot)
            return TargetKinematics(q, v, r, r_dot, None, None, data)
        # J.T: C-ordered, its memory J's columns (the kernel reads column-major Jacobians)
        f64, get_J = np.ascontiguousarray, pin.getFrameJacobian
        J_F, J_t = f64(get_J(model, data, frame_id, _LWA).T), f64(get_J(model, data, tid, _LWA).T)
        J_r = np.empty((3, model.nv))
        if jacobian_dot:
            get = pin.getFrameJacobianTimeVariation
            J_r_dot = np.empty((3, model.nv))
            Jd_F, Jd_t = f64(get(model, data, frame_id, _LWA).T), f64(get(model, data, tid, _LWA).T)
            kernels.relative_kinematics(*views, r, r_dot, J_F, J_t, J_r, Jd_F, Jd_t, J_r_dot)
        else:
            kernels.relative_kinematics(*views, r, r_dot, J_F, J_t, J_r)
        return TargetKinematics(q, v, r, r_dot, J_r, J_r_dot, data)

    def _relative_kinematics_reference(self, q, v, data, frame_id, jacobian, jacobian_dot):
        """:meth:`target_kinematics` relative to the frame ``frame_id`` in numpy, the
        equations of its docstring: the specification the compiled kernel is tested
        against."""
        model, tid = self.model, self.target_frame_id
        self._frames_pass(q, v, data, frame_id, jacobian, jacobian_dot)
        R = data.oMf[frame_id].rotation
        d = data.oMf[tid].translation - data.oMf[frame_id].translation
        vel = pin.getFrameVelocity(model, data, frame_id, _LWA)
        v_F, w_F = vel.linear, vel.angular
        p_dot = pin.getFrameVelocity(model, data, tid, _LWA).linear
        d_dot = p_dot - v_F
        r = R.T @ d
        r_dot = R.T @ (d_dot - _cross(w_F, d))
        J_r = J_r_dot = None
        if jacobian or jacobian_dot:
            JF = pin.getFrameJacobian(model, data, frame_id, _LWA)
            A = pin.getFrameJacobian(model, data, tid, _LWA)[:3] - JF[:3] + _skew(d) @ JF[3:]
            J_r = R.T @ A
            if jacobian_dot:
                JF_dot = pin.getFrameJacobianTimeVariation(model, data, frame_id, _LWA)
                A_dot = (
                    pin.getFrameJacobianTimeVariation(model, data, tid, _LWA)[:3]
                    - JF_dot[:3]
                    + _skew(d_dot) @ JF[3:]
                    + _skew(d) @ JF_dot[3:]
                )
                J_r_dot = R.T @ (A_dot - _skew(w_F) @ A)
        return TargetKinematics(q, v, r, r_dot, J_r, J_r_dot, data)

    def target_position(self, q: np.ndarray) -> np.ndarray:
        """Target position ``k(q)`` in the base frame [m]."""
        return self.target_kinematics(q, np.zeros(self.n), self._scratch).p

    def target_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Translational Jacobian ``J(q) = ∂k/∂q`` (3×n) [m/rad]."""
        return self.target_kinematics(q, np.zeros(self.n), self._scratch, jacobian=True).J.copy()

    def target_jacobian_dot(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``J̇(q, v) = Σ_k ∂J/∂q_k v_k`` (3×n)."""
        kin = self.target_kinematics(q, v, self._scratch, jacobian_dot=True)
        return kin.J_dot.copy()

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """Joint-space inertia M(q) (n×n, symmetric) from CRBA."""
        data = data or self._scratch
        M = pin.crba(self.model, data, q)
        return np.triu(M) + np.triu(M, 1).T

    def gravity(self, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """Generalized gravity g(q) [N·m]."""
        return pin.computeGeneralizedGravity(self.model, data or self._scratch, q).copy()

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray, data=None) -> np.ndarray:
        """Christoffel Coriolis matrix C(q, v): Ṁ − 2C is skew-symmetric."""
        return pin.computeCoriolisMatrix(self.model, data or self._scratch, q, v).copy()

    def forward_dynamics(self, q, v, tau, data: pin.Data | None = None) -> np.ndarray:
        """Joint accelerations q̈ = M⁻¹(τ − C q̇ − g) by ABA [rad/s²]."""
        return pin.aba(self.model, data or self._scratch, q, v, tau)

    def neutral(self) -> np.ndarray:
        """Neutral configuration (zeros for revolute arms)."""
        return pin.neutral(self.model)

    def __repr__(self) -> str:
        return (
            f"Robot({self.name!r}, n={self.n}, target_frame={self.target_frame!r}, "
            f"offset={self.target_offset.tolist()})"
        )
