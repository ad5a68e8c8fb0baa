"""Slotine-Li dynamic regressors: the arm's dynamics, linear in a parameter vector.

The adaptive dynamic loop (docs/math.md §4, eq. 19-22 of the paper) needs, for a reference
velocity ``v_r = q̇_r`` and acceleration ``a_r = q̈_r``,

    Y(q, v, v_r, a_r) a = M(q) a_r + C(q, v) v_r + g(q)

with ``C`` the Christoffel Coriolis matrix (the one for which ``Ṁ − 2C`` is skew-symmetric,
which the passivity proof needs). Units: ``q`` [rad], ``v, v_r`` [rad/s], ``a_r`` [rad/s²],
``Y a`` [N·m]; each parameter's unit follows from its definition (kg, kg·m, kg·m², N·m).

Three parameterizations:

* :class:`FullInertial` — 10 standard inertial parameters per body, any URDF arm;
* :class:`BaseParameters` — the identifiable combinations of those (UR5 60 → 36, Panda 70 → 43,
  general 3R 30 → 15), a column selection of the full regressor;
* :class:`Paper3RDynamics` — the paper's closed-form 6-parameter model of the thin-link 3R arm.

All assume the kinematics are known: the regressor is built from a (nominal) robot's geometry
and :meth:`DynamicRegressor.true_parameters` reads the inertial parameters of the plant, which
must have the same kinematics.
"""

from __future__ import annotations

import functools
import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from vservo.kernels import compiled as kernels
from vservo.model.basis import DEFAULT_TOL, independent_columns
from vservo.model.robot import Robot
from vservo.plugins import Registry

__all__ = [
    "DYNAMIC_REGRESSORS",
    "BaseParameters",
    "DynamicRegressor",
    "FullInertial",
    "Paper3RDynamics",
    "kinematic_tree",
    "make_dynamic_regressor",
]

_STANDARD_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


class DynamicRegressor(ABC):
    """Slotine-Li regressor: ``Y(q, v, v_r, a_r) a = M(q) a_r + C(q, v) v_r + g(q)``.

    ``C`` is the Christoffel Coriolis matrix, so ``Ṁ − 2C`` is skew-symmetric and
    ``C(q, v) w = C(q, w) v``.

    Attributes
    ----------
    n_params : int
        Length of the parameter vector ``a``.
    parameter_names : list of str
        Name of each parameter, length ``n_params``.
    """

    n_params: int
    parameter_names: list[str]

    @abstractmethod
    def regressor(
        self, q: np.ndarray, v: np.ndarray, v_r: np.ndarray, a_r: np.ndarray
    ) -> np.ndarray:
        """The regressor ``Y(q, v, v_r, a_r)``, shape ``(n, n_params)``, a fresh array.

        Parameters
        ----------
        q, v : (n,) ndarray
            Joint positions [rad] and velocities [rad/s].
        v_r, a_r : (n,) ndarray
            Reference velocity [rad/s] and acceleration [rad/s²].
        """

    @abstractmethod
    def true_parameters(self, robot: Robot) -> np.ndarray:
        """The parameter vector ``a`` of ``robot`` (the plant), shape ``(n_params,)``.

        ``regressor(q, v, v_r, a_r) @ true_parameters(robot)`` equals
        ``M a_r + C v_r + g`` of that robot.

        Raises
        ------
        ValueError
            The robot cannot be represented: different kinematics or structure.
        """


_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
TREE_RECORD = 18
"""Numbers per joint in :func:`kinematic_tree` (as ``TREE_RECORD`` in vservo/_rigid_body.c)."""


def kinematic_tree(model: pin.Model) -> np.ndarray | None:
    """The model's geometry packed for the compiled Slotine-Li kernel ``slotine_li_tree``
    (vservo/_rigid_body.c), or None when it has a joint that kernel does not know.

    Layout (float64): ``[n, g_x, g_y, g_z]`` (the gravity [m/s²]), then per joint ``i = 1…n``
    (parents first): ``[parent, kind, idx_v, axis (3), R0 (9, row-major), p0 (3)]`` with
    ``kind`` 0 for a revolute joint (about the unit ``axis``, in the joint's frame) and 1 for a
    prismatic one (along it), ``(R0, p0)`` its placement in the parent joint's frame at
    ``q = 0`` [m]. Known joints: revolute and prismatic, axis-aligned or not (what a URDF's
    ``revolute``/``prismatic`` joints become); anything else (a continuous joint's ``(cos,
    sin)`` pair, a spherical joint...) returns None and the caller keeps Pinocchio's regressor.
    """
    if np.any(model.gravity.angular != 0.0):
        return None
    out = [float(model.njoints - 1), *model.gravity.linear]
    q = pin.neutral(model)
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind = joint.shortname()
        if kind not in _REVOLUTE | _PRISMATIC or joint.nv != 1 or joint.nq != 1:
            return None
        joint_data = joint.createData()
        joint.calc(joint_data, q)  # S is constant for these joints: [v; w] per unit rate
        S = np.asarray(joint_data.S).ravel()
        axis = S[3:] if kind in _REVOLUTE else S[:3]
        placement = model.jointPlacements[i]
        out += [model.parents[i], 0.0 if kind in _REVOLUTE else 1.0, joint.idx_v, *axis]
        out += [*placement.rotation.ravel(), *placement.translation]
    return np.array(out, dtype=float)


def _standard_parameters(robot: Robot) -> np.ndarray:
    """Standard inertial parameters of every body, in Pinocchio's regressor order."""
    model = robot.model
    return np.concatenate(
        [model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)]
    )


def _check_same_kinematics(reference: Robot, robot: Robot, tol: float = 1e-9) -> None:
    """Raise ValueError unless ``robot`` moves like ``reference`` (joint Jacobians, gravity)."""
    ref, other = reference.model, robot.model
    if ref.njoints != other.njoints or reference.n != robot.n:
        raise ValueError(
            f"robot {robot.name!r} ({robot.n} joints) does not have the structure of "
            f"{reference.name!r} ({reference.n} joints) that the regressor was built for"
        )
    rng = np.random.default_rng(0)
    data_ref, data_other = reference.new_data(), robot.new_data()
    for q in (np.zeros(reference.n), rng.uniform(-np.pi, np.pi, reference.n)):
        J_ref = pin.computeJointJacobians(ref, data_ref, q)
        J_other = pin.computeJointJacobians(other, data_other, q)
        same_joints = all(
            data_ref.oMi[j].isApprox(data_other.oMi[j], tol) for j in range(1, ref.njoints)
        )
        if not (same_joints and np.allclose(J_ref, J_other, rtol=0.0, atol=tol)):
            raise ValueError(
                f"robot {robot.name!r} has different kinematics from {reference.name!r}, which "
                "the regressor was built for; the dynamic regressors assume known kinematics"
            )
    if not np.allclose(ref.gravity.linear, other.gravity.linear, rtol=0.0, atol=tol):
        raise ValueError(
            f"robot {robot.name!r} has gravity {other.gravity.linear.tolist()} but the "
            f"regressor was built for {ref.gravity.linear.tolist()}"
        )


class FullInertial(DynamicRegressor):
    """Standard inertial parameterization: 10 parameters per moving body, any URDF arm.

    For the body carried by joint ``j`` (all links rigidly attached to it, locked joints
    merged), in joint ``j``'s frame: ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz,
    I_zz]`` with ``I = I_C + m S(c)ᵀ S(c)`` about the joint-frame origin (kg, kg·m, kg·m²);
    Pinocchio's ``Inertia.toDynamicParameters`` order. Named ``"<link>.<param>"``.

    Pinocchio's ``computeJointTorqueRegressor`` gives ``Y(q, x, a) π = M a + h(x) + g`` with
    ``h(x) = C(q, x) x``, one velocity only. ``h`` is quadratic and the Christoffel bilinear form
    is symmetric, so polarization gives the Slotine-Li term exactly:
    ``h((v + v_r)/2) − h((v − v_r)/2) = ¼ [h(v + v_r) − h(v − v_r)] = C(q, v) v_r``.
    Evaluating the second term on a copy of the model with zero gravity also cancels the
    duplicated ``g``, so two calls suffice (docs/math.md's three-call form
    ``Y(q, 0, a_r) + ¼ [Y(q, v + v_r, 0) − Y(q, v − v_r, 0)]`` is the same quantity):

        Y_SL = Y_g(q, (v + v_r)/2, a_r) − Y_0(q, (v − v_r)/2, 0)

    Not ``Y(q, v, a_r)``: that gives ``C(q, v) v`` and breaks the passivity proof.

    Measured cost of :meth:`regressor` (median of 10k calls, 2-core Xeon): ≈ 9.5 µs (UR5),
    ≈ 11 µs (Panda); the three-call form costs ≈ 12.5 µs (UR5).

    Parameters
    ----------
    robot : Robot
        The (nominal) robot whose kinematics define the regressor.

    Attributes
    ----------
    tree : ndarray or None
        The robot's geometry for the compiled Slotine-Li kernel, which takes ``Y a`` and
        ``Yᵀ σ`` in O(n) without forming ``Y`` (:func:`kinematic_tree`; None for a joint it
        does not know).
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        model = robot.model
        self.tree = kinematic_tree(model)
        self._model = model
        self._data = robot.new_data()
        self._model_no_gravity = model.copy()
        self._model_no_gravity.gravity = pin.Motion.Zero()
        self._data_no_gravity = self._model_no_gravity.createData()
        self._zero = np.zeros(robot.n)
        self._zero.flags.writeable = False
        frames = list(model.frames)
        self.parameter_names = []
        for j in range(1, model.njoints):
            body = next(
                (f.name for f in frames if f.type == pin.FrameType.BODY and f.parentJoint == j),
                model.names[j],
            )
            self.parameter_names += [f"{body}.{p}" for p in _STANDARD_NAMES]
        self.n_params = len(self.parameter_names)

    def regressor(
        self, q: np.ndarray, v: np.ndarray, v_r: np.ndarray, a_r: np.ndarray
    ) -> np.ndarray:
        """Slotine-Li regressor ``(n, 10 n_bodies)`` by two-call polarization (class docs)."""
        Y_g, Y_0, zero = self.polarized_functions()
        with_inertia = Y_g(q, 0.5 * (v + v_r), a_r)
        return with_inertia - Y_0(q, 0.5 * (v - v_r), zero)  # fresh, even if views come back

    def polarized_functions(self) -> tuple[Callable, Callable, np.ndarray]:
        """``(Y_g, Y_0, 0)``: Pinocchio's torque regressor ``(q, v, a) → (n, 10 n_bodies)``
        bound to this regressor's workspaces with and without gravity, and the zero
        acceleration: :meth:`regressor` is ``Y_g(q, (v + v_r)/2, a_r) − Y_0(q, (v − v_r)/2, 0)``
        (for callers that bind them once and take the two terms as they are, as Slotine-Li's
        kernel step; the terms may be views of the workspaces, valid until the next call).
        Made at each call (a regressor stays picklable)."""
        regressor = pin.computeJointTorqueRegressor
        return (
            functools.partial(regressor, self._model, self._data),
            functools.partial(regressor, self._model_no_gravity, self._data_no_gravity),
            self._zero,
        )

    def true_parameters(self, robot: Robot) -> np.ndarray:
        """Standard inertial parameters of ``robot``, which must share this robot's kinematics."""
        _check_same_kinematics(self.robot, robot)
        return _standard_parameters(robot)


REMEDY = "; use regressor: full instead (the standard parameters: no rank decision to make)"
"""What an ambiguous base selection's message suggests."""


class BaseParameters(DynamicRegressor):
    """Base (identifiable) parameters: the minimal linear combinations of the standard ones.

    The full regressor ``W`` stacked over random samples ``(q, v, v_r, a_r)`` splits into
    independent columns ``W_1`` and dependent ones ``W_2 = W_1 K`` by the fixed-order rank test
    of :func:`vservo.model.basis.independent_columns` (a column is kept when its part orthogonal to
    the columns kept before it exceeds ``tol`` of the largest column norm; the first column of
    each dependent group is kept, whatever the CPU or BLAS). Then

        W π = W_1 (π_1 + K π_2) = W_1 β

    so the regressor is ``Y_full[:, independent_columns]`` (a column selection at run time) and
    ``β = π_1 + K π_2`` (:attr:`combination`). Each base parameter is named after its standard
    parameter, which it equals plus ``K``'s combination of the dependent ones. Counts: UR5
    60 → 36, Panda (fingers locked) 70 → 43, 3R 30 → 15 (the regressor's structure only: the
    paper's thin-link 3R also gives 15; its 6 parameters need :class:`Paper3RDynamics`).

    Measured cost of :meth:`regressor` (median of 10k calls, 2-core Xeon): ≈ 12 µs (Panda),
    ≈ 10.5 µs (UR5).

    Parameters
    ----------
    robot : Robot
        The (nominal) robot whose kinematics define the regressor.
    n_samples : int
        Number of random states stacked; needs ``n_samples · n ≥ 10 · n_bodies``.
    seed : int
        Seed of the sample generator (``q`` uniform in [−π, π], the rest standard normal).
        The selection does not depend on it (nor on ``n_samples``): only ``K``'s last bits do.
    tol : float
        Residual threshold of the rank test, relative to the largest column norm (far from
        every residual: the test refuses a decision within a factor
        :data:`vservo.model.basis.MARGIN` of it, and the message names ``regressor: full``).

    Attributes
    ----------
    independent_columns, dependent_columns : ndarray of int
        Columns of the full regressor kept / eliminated (ascending).
    combination : (n_params, n_dependent) ndarray
        ``K``, the base combination ``β = π[independent] + K π[dependent]``.
    """

    def __init__(
        self, robot: Robot, n_samples: int = 20, seed: int = 0, tol: float = DEFAULT_TOL
    ) -> None:
        self.robot = robot
        self._full = FullInertial(robot)
        n_full = self._full.n_params
        if not isinstance(n_samples, numbers.Integral) or n_samples * robot.n < n_full:
            raise ValueError(
                f"n_samples must be an integer >= {-(-n_full // robot.n)} for {robot.name!r} "
                f"({n_full} standard parameters, {robot.n} rows per sample), got {n_samples!r}"
            )
        if not isinstance(tol, numbers.Real) or not 0 < tol < 1:
            raise ValueError(f"tol must be a number in (0, 1), got {tol!r}")
        rng = np.random.default_rng(seed)
        n = robot.n
        stacked = np.vstack(
            [
                self._full.regressor(rng.uniform(-np.pi, np.pi, n), *rng.standard_normal((3, n)))
                for _ in range(n_samples)
            ]
        )
        basis = independent_columns(stacked, tol, f"base parameters of {robot.name!r}", REMEDY)
        self.independent_columns = basis.independent
        self.dependent_columns = basis.dependent
        self.combination = basis.combination
        self.parameter_names = [self._full.parameter_names[i] for i in self.independent_columns]
        self.n_params = basis.rank

    def regressor(
        self, q: np.ndarray, v: np.ndarray, v_r: np.ndarray, a_r: np.ndarray
    ) -> np.ndarray:
        """Base regressor ``(n, n_params)``: the independent columns of the full one."""
        return self._full.regressor(q, v, v_r, a_r).take(self.independent_columns, axis=1)

    def true_parameters(self, robot: Robot) -> np.ndarray:
        """Base parameters ``π_1 + K π_2`` of ``robot`` (same kinematics as this robot)."""
        pi = self._full.true_parameters(robot)
        return pi[self.independent_columns] + self.combination @ pi[self.dependent_columns]


def _not_paper_3r(robot: Robot, why: str) -> ValueError:
    return ValueError(
        f"robot {robot.name!r} does not have the paper's thin-link 3R structure ({why}); its "
        "dynamics are not linear in the 6 parameters: use 'base' or 'full' instead"
    )


def _paper_3r_geometry(
    robot: Robot, tol: float = 1e-9
) -> tuple[pin.Data, list[np.ndarray], list[np.ndarray], np.ndarray, float, float]:
    """World-frame geometry at ``q = 0`` of a 3R arm with the paper's kinematic structure.

    Checks: three revolute joints in a chain; gravity along joint 1's axis (or zero); joint 2
    on joint 1's axis and perpendicular to it; joint 3 parallel to joint 2 (same sense); joint 3
    at ``l2 > 0`` from joint 2 along a horizontal direction ``d`` normal to both axes, so that
    ``θ2`` is the elevation of link 2 and link 3 lies along link 2 at ``θ3 = 0``.

    Returns
    -------
    data : pin.Data
        Workspace holding the joint placements at ``q = 0``.
    origins, axes : list of (3,) ndarray
        World origin and axis of joints 1, 2, 3 at ``q = 0``.
    d : (3,) ndarray
        Direction of link 2 (and link 3) at ``q = 0``.
    l2 : float
        Distance joint 2 → joint 3 [m].
    g_up : float
        ``±|g|`` [m/s²], positive when ``θ2 > 0`` raises link 2.
    """
    model = robot.model
    if robot.n != 3 or model.njoints != 4 or list(model.parents) != [0, 0, 1, 2]:
        raise _not_paper_3r(robot, f"needs a chain of 3 joints, it has {robot.n} DoF")
    data = robot.new_data()
    J = pin.computeJointJacobians(model, data, np.zeros(3))  # world: [v at origin; ω]
    origins = [data.oMi[j].translation.copy() for j in (1, 2, 3)]
    axes = [J[3:, k].copy() for k in range(3)]
    scale = max(1.0, *(np.linalg.norm(p) for p in origins))
    for k in range(3):
        rotates = abs(np.linalg.norm(axes[k]) - 1.0) <= tol
        if not rotates or np.linalg.norm(J[:3, k] - np.cross(origins[k], axes[k])) > tol * scale:
            raise _not_paper_3r(robot, f"joint {model.names[k + 1]!r} is not revolute")
    (p1, p2, p3), (a1, a2, a3) = origins, axes
    gravity = model.gravity.linear
    g = float(np.linalg.norm(gravity))
    if g > 0 and np.linalg.norm(np.cross(gravity / g, a1)) > tol:
        raise _not_paper_3r(robot, f"joint 1 axis {a1.tolist()} is not along gravity")
    if np.linalg.norm(np.cross(p2 - p1, a1)) > tol * scale:
        raise _not_paper_3r(robot, "joint 2 is not on joint 1's axis")
    if abs(a1 @ a2) > tol:
        raise _not_paper_3r(robot, "joint 2 axis is not perpendicular to joint 1 axis")
    if np.linalg.norm(a3 - a2) > tol:
        raise _not_paper_3r(robot, "joint 3 axis is not parallel to joint 2 axis, same sense")
    l2 = float(np.linalg.norm(p3 - p2))
    if l2 <= tol * scale:
        raise _not_paper_3r(robot, "joint 3 coincides with joint 2")
    d = (p3 - p2) / l2
    if abs(d @ a2) > tol or abs(d @ a1) > tol:
        raise _not_paper_3r(robot, "at q = 0 link 2 must be horizontal and normal to joint 2")
    g_up = g if g == 0 else g * float(np.sign(np.cross(a2, d) @ (-gravity / g)))
    return data, origins, axes, d, l2, g_up


class Paper3RDynamics(DynamicRegressor):
    """The paper's closed-form 6-parameter dynamics of the thin-link 3R arm (docs/math.md §4).

    Joint 1 about the vertical, joints 2 and 3 about a horizontal axis, ``θ2`` the elevation of
    link 2, ``θ3`` relative; links 2 and 3 axisymmetric with their COM on the link axis
    (``l_c2``, ``l_c3``), masses ``m2, m3``, transverse inertias ``I2, I3``, zero axial inertia;
    ``I_z1`` the axial inertia of link 1; gravity ``g`` down:

        a = [I_z1, m2 l_c2² + I2 + m3 l2², m3 l_c3² + I3, m3 l2 l_c3,
             g (m2 l_c2 + m3 l2), g m3 l_c3]                    (kg·m² ×4, N·m ×2)
        M = [[a1 + a2 c2² + a3 c23² + 2 a4 c2 c23, 0, 0],
             [0, a2 + a3 + 2 a4 c3, a3 + a4 c3],
             [0, a3 + a4 c3, a3]]
        g(q) = [0, a5 c2 + a6 c23, a6 c23]

    With ``∂M11/∂θ2 = −2 (a2 c2 s2 + a3 c23 s23 + a4 s(2θ2+θ3))``,
    ``∂M11/∂θ3 = −2 (a3 c23 s23 + a4 c2 s23)`` and ``∂M22/∂θ3 = 2 ∂M23/∂θ3 = −2 a4 s3``, the
    Christoffel symbols give, for velocities ``v`` and ``w = v_r``,

        (C w)_1 = ½ ∂M11/∂θ2 (v1 w2 + v2 w1) + ½ ∂M11/∂θ3 (v1 w3 + v3 w1)
        (C w)_2 = −½ ∂M11/∂θ2 v1 w1 − a4 s3 (v2 w3 + v3 w2 + v3 w3)
        (C w)_3 = −½ ∂M11/∂θ3 v1 w1 + a4 s3 v2 w2

    whose rows, collected by parameter, are :meth:`regressor` (scalar math, no Pinocchio).
    Measured cost: ≈ 2.5 µs per call (median of 10k calls, 2-core Xeon).

    Parameters
    ----------
    robot : Robot, optional
        If given, its kinematic structure is checked (ValueError if the model does not apply).
    """

    def __init__(self, robot: Robot | None = None) -> None:
        if robot is not None:
            _paper_3r_geometry(robot)
        self.n_params = 6
        self.parameter_names = [
            "I_z1",
            "m2*lc2^2+I2+m3*l2^2",
            "m3*lc3^2+I3",
            "m3*l2*lc3",
            "g*(m2*lc2+m3*l2)",
            "g*m3*lc3",
        ]

    def regressor(
        self, q: np.ndarray, v: np.ndarray, v_r: np.ndarray, a_r: np.ndarray
    ) -> np.ndarray:
        """Closed-form regressor ``(3, 6)`` (class docs; the compiled kernel when it is
        built, else :meth:`regressor_reference`)."""
        if kernels is None:
            return self.regressor_reference(q, v, v_r, a_r)
        out = np.empty((3, 6))
        kernels.paper3r_dynamic(
            np.ascontiguousarray(q, float),
            np.ascontiguousarray(v, float),
            np.ascontiguousarray(v_r, float),
            np.ascontiguousarray(a_r, float),
            out,
        )
        return out

    def regressor_reference(
        self, q: np.ndarray, v: np.ndarray, v_r: np.ndarray, a_r: np.ndarray
    ) -> np.ndarray:
        """The closed form in Python scalar math (the kernel's specification)."""
        _, q2, q3 = q.tolist()
        v1, v2, v3 = v.tolist()
        w1, w2, w3 = v_r.tolist()
        b1, b2, b3 = a_r.tolist()
        c2, s2 = math.cos(q2), math.sin(q2)
        c3, s3 = math.cos(q3), math.sin(q3)
        c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
        s223 = s2 * c23 + c2 * s23  # sin(2 θ2 + θ3)
        P = v1 * w2 + v2 * w1
        Q = v1 * w3 + v3 * w1
        R = v1 * w1
        cs2, cs23, c2s23 = c2 * s2, c23 * s23, c2 * s23
        b23 = b2 + b3
        # fmt: off
        return np.array([
            b1, c2 * c2 * b1 - cs2 * P, c23 * c23 * b1 - cs23 * (P + Q),
            2.0 * c2 * c23 * b1 - s223 * P - c2s23 * Q, 0.0, 0.0,
            0.0, b2 + cs2 * R, b23 + cs23 * R,
            c3 * (2.0 * b2 + b3) + s223 * R - s3 * (v2 * w3 + v3 * w2 + v3 * w3), c2, c23,
            0.0, 0.0, b23 + cs23 * R, c3 * b2 + c2s23 * R + s3 * v2 * w2, 0.0, c23,
        ]).reshape(3, 6)
        # fmt: on

    def true_parameters(self, robot: Robot) -> np.ndarray:
        """The 6 parameters of a thin-link 3R ``robot``, read from its Pinocchio model.

        Link 1 may have any inertia (only its moment about joint 1's axis enters). Links 2 and
        3 must have their COM on the link axis and the tensor ``I (E − d dᵀ)`` about the COM
        (zero axial, equal transverse moments). The gravity terms take the sign with which
        ``θ2 > 0`` raises link 2.

        Raises
        ------
        ValueError
            The robot does not have this structure, naming what is violated.
        """
        data, origins, axes, d, l2, g_up = _paper_3r_geometry(robot)
        tol = 1e-9
        bodies = [data.oMi[j].act(robot.model.inertias[j]) for j in (1, 2, 3)]
        r1 = bodies[0].lever - origins[0]
        inertia1 = bodies[0].inertia + bodies[0].mass * (r1 @ r1 * np.eye(3) - np.outer(r1, r1))
        thin = np.eye(3) - np.outer(d, d)
        masses, lc, transverse = [], [], []
        for k in (1, 2):
            body, name = bodies[k], robot.model.names[k + 1]
            offset = body.lever - origins[k]
            lc_k = float(offset @ d)
            if body.mass > 0 and np.linalg.norm(offset - lc_k * d) > tol * max(1.0, l2):
                raise _not_paper_3r(
                    robot, f"the COM of the body of {name!r} is not on the link axis"
                )
            I_k = 0.5 * float(np.trace(body.inertia))
            if np.abs(body.inertia - I_k * thin).max() > tol * max(1.0, I_k):
                raise _not_paper_3r(
                    robot,
                    f"the inertia of the body of {name!r} about its COM is not thin-link "
                    "(zero axial moment along the link, equal transverse moments)",
                )
            masses.append(body.mass)
            lc.append(lc_k)
            transverse.append(I_k)
        (m2, m3), (lc2, lc3), (I2, I3) = masses, lc, transverse
        return np.array(
            [
                float(axes[0] @ inertia1 @ axes[0]),
                m2 * lc2**2 + I2 + m3 * l2**2,
                m3 * lc3**2 + I3,
                m3 * l2 * lc3,
                g_up * (m2 * lc2 + m3 * l2),
                g_up * m3 * lc3,
            ]
        )


DYNAMIC_REGRESSORS: Registry[DynamicRegressor] = Registry(
    "dynamic regressor", DynamicRegressor, "vservo.dynamic_regressors", ValueError
)
"""The dynamic parameterizations by name (:mod:`vservo.plugins`; a plugin subclasses
:class:`DynamicRegressor` and takes the nominal robot first)."""
DYNAMIC_REGRESSORS.register("full", FullInertial)
DYNAMIC_REGRESSORS.register("base", BaseParameters)
DYNAMIC_REGRESSORS.register("paper_3r", Paper3RDynamics)


def make_dynamic_regressor(spec: str | dict, robot: Robot) -> DynamicRegressor:
    """Build a dynamic regressor from a config spec.

    Parameters
    ----------
    spec : str or dict
        ``"full"``, ``"base"`` or ``"paper_3r"`` (or a plugin's name, or ``module:Class``),
        or a dict ``{"type": ..., **options}`` with
        the class's keyword options, e.g. ``{"type": "base", "n_samples": 30}``.
    robot : Robot
        The (nominal) robot the controller models.

    Raises
    ------
    ValueError
        ``spec`` neither a str nor a dict, unknown type (the message lists the valid ones),
        unknown option (named, with the valid options), an invalid option value, or a robot
        the parameterization does not apply to.
    """
    return DYNAMIC_REGRESSORS.build(spec, robot, skip=("robot",))
