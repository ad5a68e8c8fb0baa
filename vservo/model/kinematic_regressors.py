"""Kinematic regressors: the linear parameterizations (11)-(12) of the paper.

Property (P2) of the paper: for any vector ``ζ`` (a joint velocity in rad/s)::

    β J⊥(θ) ζ = Y⊥(θ, ζ) a⊥,    β J_z(θ) ζ = Y_z(θ, ζ) a_z

with ``J⊥ = K⊥ J`` (2×n, px·m/rad), ``J_z = K_z J`` (1×n, m/rad), ``J`` the target's translational
Jacobian and ``K⊥ = diag(fα_x, fα_y) R[0:2]``, ``K_z = R[2]`` the camera matrices of
:class:`vservo.model.camera.Camera`. The regressors are linear in ζ, so each family provides the
tensors ``B⊥(θ)`` (2×p×n) and ``B_z(θ)`` (q×n) with ``Y⊥(θ, ζ) = B⊥(θ) @ ζ`` and
``Y_z(θ, ζ) = B_z(θ) @ ζ``, plus their time derivatives along the joint velocity (for ``u̇``).
The controller then builds ``Ĵ*`` column by column from ``B⊥[:, :, j] @ â⊥`` and
``B_z[:, j] @ â_z`` (eq. 31).

Three families (``docs/math.md`` §2), chosen by what is uncertain:

* :class:`CameraOnly` — kinematics known, camera unknown; any arm (p = 6, q = 3).
* :class:`CameraGeometry` — camera and link translations unknown; any revolute chain; the
  bilinear camera × geometry products are reduced to a base set by the fixed-order rank test
  of :mod:`vservo.model.basis` (the same on every machine).
* :class:`Paper3R` — the paper's 3R arm, 4 + 2 parameters, closed form.

Use :func:`make_kinematic_regressor` to build one from a configuration entry.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from vservo.kernels import compiled as kernels
from vservo.model.basis import BasisError, independent_columns
from vservo.model.camera import WORLD_FRAME, Camera
from vservo.model.robot import Robot
from vservo.plugins import Registry

__all__ = [
    "KINEMATIC_REGRESSORS",
    "CameraGeometry",
    "CameraOnly",
    "KinematicRegressor",
    "Paper3R",
    "RegressorError",
    "make_kinematic_regressor",
]

Tensors = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(B_perp, B_z, B_perp_dot, B_z_dot), see :meth:`KinematicRegressor.tensors`."""

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}


class RegressorError(ValueError):
    """A regressor cannot be built or does not apply to a robot/camera; the message says why."""


class KinematicRegressor(ABC):
    """Linear parameterization ``β J⊥ ζ = Y⊥(θ, ζ) a⊥``, ``β J_z ζ = Y_z(θ, ζ) a_z`` (eq. 11-12).

    ``Y⊥(θ, ζ) = B⊥(θ) @ ζ`` with ``B⊥`` of shape (2, p, n) and ``Y_z(θ, ζ) = B_z(θ) @ ζ`` with
    ``B_z`` of shape (q, n); :meth:`tensors` returns both and their time derivatives.

    Parameters
    ----------
    robot : Robot
        The model the *controller* knows (nominal). The regressor keeps its own ``pin.Data``.

    Attributes
    ----------
    robot : Robot
    n : int
        Number of joints.
    n_perp, n_z : int
        Sizes p of ``a⊥`` and q of ``a_z``.
    perp_names, z_names : list of str
        Parameter names (for logs and plots).
    """

    n_perp: int
    n_z: int
    perp_names: list[str]
    z_names: list[str]
    mountable: bool = False
    """Whether the family holds for a camera on a robot frame (:meth:`in_frame`)."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.n = robot.n
        self._data = robot.new_data()
        self.frame = WORLD_FRAME
        self._frame_id: int | None = None

    def in_frame(self, frame: str) -> None:
        """Take the camera as fixed in the robot frame ``frame`` (eye-in-hand): ``J`` becomes
        the target's Jacobian relative to that frame, ``J_r`` (docs/math.md §9), and the
        camera's rotation is the hand-eye one. Only for a :attr:`mountable` family."""
        if frame == WORLD_FRAME:
            self.frame, self._frame_id = frame, None
            return
        if not self.mountable:
            raise RegressorError(
                f"{type(self).__name__} assumes a camera fixed in the world; for a camera on "
                f"the robot frame {frame!r} use camera_only (the kinematics known)"
            )
        self._frame_id = self.robot.frame_id(frame)
        self.frame = frame

    @abstractmethod
    def tensors(self, q: np.ndarray, v: np.ndarray) -> Tensors:
        """Regressor tensors and their time derivatives along the joint velocity.

        Parameters
        ----------
        q : (n,) ndarray
            Joint positions [rad].
        v : (n,) ndarray
            Joint velocity [rad/s] along which the derivatives are taken.

        Returns
        -------
        B_perp : (2, p, n) ndarray
            ``Y⊥(q, ζ) = B_perp @ ζ``.
        B_z : (q, n) ndarray
            ``Y_z(q, ζ) = B_z @ ζ``.
        B_perp_dot, B_z_dot : ndarray
            ``Σ_k ∂B/∂q_k v_k`` (same shapes), so that ``d/dt Y(q, ζ) = Ḃ ζ + B ζ̇``.
        """

    def Y_perp(self, q: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """Planar regressor ``Y⊥(q, ζ)`` (2×p): ``Y⊥ a⊥ = β K⊥ J(q) ζ`` [1/s]."""
        return self.tensors(q, np.zeros(self.n))[0] @ zeta

    def Y_z(self, q: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """Depth regressor ``Y_z(q, ζ)`` (q,): ``Y_z a_z = β K_z J(q) ζ`` [1/(px·s)].

        Times ``a_c^{1/2}`` [px] it is ``ż_c / z_c`` under ζ.
        """
        return self.tensors(q, np.zeros(self.n))[1] @ zeta

    @abstractmethod
    def true_parameters(
        self, camera: Camera, beta: float, robot: Robot | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``(a⊥, a_z)`` for a camera and a robot (default: the bound, nominal robot).

        With the true camera and plant, ``Y⊥ a⊥`` and ``Y_z a_z`` reproduce ``β K⊥ J ζ`` and
        ``β K_z J ζ`` to rounding.

        Raises
        ------
        RegressorError
            The camera or robot is not of the form the family assumes.
        """


def _check_same_joints(nominal: Robot, other: Robot) -> None:
    if other.n != nominal.n or list(other.model.parents) != list(nominal.model.parents):
        raise RegressorError(
            f"robot {other.name!r} (n={other.n}) does not have the joint tree of the "
            f"regressor's robot {nominal.name!r} (n={nominal.n})"
        )


class CameraOnly(KinematicRegressor):
    """Kinematics known, camera unknown — any arm (docs/math.md §2(i)).

    With ``w = J(q) ζ`` [m/s] (the target velocity under ζ)::

        Y⊥ = [[wᵀ, 0], [0, wᵀ]] (2×6),   a⊥ = β [fα_x R[0,:], fα_y R[1,:]]
        Y_z = wᵀ (1×3),                  a_z = β R[2,:]

    so ``‖a_z‖ = β`` and ``‖a⊥‖ = β sqrt(fα_x² + fα_y²)`` exactly. Hence ``B⊥ = [[J, 0], [0, J]]``
    and ``B_z = J``; the derivatives use Pinocchio's ``J̇`` (closed form).
    """

    n_perp = 6
    n_z = 3
    mountable = True

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot)
        self.perp_names = [
            f"beta*fa{a}*R[{r},{c}]" for r, a in ((0, "x"), (1, "y")) for c in range(3)
        ]
        self.z_names = [f"beta*R[2,{c}]" for c in range(3)]

    def jacobians(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(J, J̇)`` (3×n each, m/rad and m/(rad·s)) of the target, in the camera's mount
        frame: all the tensors hold, in one Pinocchio pass (the compiled kernels expand them)."""
        if self._frame_id is None:  # a camera fixed in the world
            return self.robot.target_jacobians(q, v, self._data)
        kin = self.robot.target_kinematics(
            q, v, self._data, jacobian=True, jacobian_dot=True, frame_id=self._frame_id
        )
        return kin.J, kin.J_dot

    def tensors(self, q: np.ndarray, v: np.ndarray) -> Tensors:
        """See :meth:`KinematicRegressor.tensors`: :meth:`jacobians` in the block layout."""
        J, J_dot = self.jacobians(q, v)
        B = np.zeros((2, 2, 6, self.n))
        B[0, 0, :3] = B[0, 1, 3:] = J
        B[1, 0, :3] = B[1, 1, 3:] = J_dot
        return B[0], J, B[1], J_dot

    def true_parameters(
        self, camera: Camera, beta: float, robot: Robot | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``a⊥ = β [fα_x R[0], fα_y R[1]]``, ``a_z = β R[2]`` (independent of the robot)."""
        if robot is not None:
            _check_same_joints(self.robot, robot)
        return beta * camera.K_perp.ravel(), beta * camera.K_z


# vec([w]×) = _SKEW @ w (row-major 3×3)
_SKEW = np.array(
    [
        [0, 0, 0],
        [0, 0, -1],
        [0, 1, 0],
        [0, 0, 1],
        [0, 0, 0],
        [-1, 0, 0],
        [0, -1, 0],
        [1, 0, 0],
        [0, 0, 0],
    ],
    dtype=float,
)


class CameraGeometry(KinematicRegressor):
    """Camera and link translations unknown — any revolute chain (docs/math.md §2(ii)).

    For a revolute chain the target position is ``p = Σ_k R_par(k) t_k`` over the translation
    "slots" k: each joint's placement translation in its parent (``model.jointPlacements``)
    whose parent is not the base, plus the target frame's offset in its joint. So::

        J(q) ζ = Σ_k D_k t_k,   D_k = [ω_par(k)]× R_par(k)

    with ``ω_par(k)`` the world angular velocity of the slot's parent joint under ζ. Each image
    row ``β k_rᵀ D_k t_k = vec(D_k)ᵀ vec(β k_r t_kᵀ)`` (``k_r`` = ``fα_x R[0]``, ``fα_y R[1]`` or
    ``R[2]``) is linear in the raw products ``θ_r = vec(β k_r t_kᵀ)`` (9 per slot) with the same
    regressor row ``Φ(q, ζ) = [vec(D_k)ᵀ]_k`` for all three rows. Φ's columns are linearly
    dependent; stacking Φ over random (q, ζ), the fixed-order rank test of
    :func:`vservo.model.basis.independent_columns` selects r independent columns ("base" columns,
    the
    first of each dependent group in raw order, the same on every CPU) and the relation
    ``Φ_dep = Φ_base K``; the base parameters are ``θ_base + K θ_dep``. Then
    ``Y_z = Φ_b(q, ζ) = B_z(q) ζ`` (q = r) and ``Y⊥ = [[Φ_b, 0], [0, Φ_b]]`` (p = 2r). The joint
    axes and placement rotations are those of the nominal model (known); only translations
    (link lengths and offsets) and the camera are unknown.

    The time derivative is closed form: ``Ḋ_k = [ȧ_j]× R_par + [a_j]× [ω_par]× R_par`` for the
    axis ``a_j`` of each joint j supporting ``par(k)``, with ``ȧ_j`` from Pinocchio's Jacobian
    time variation. Cost of :meth:`tensors` ≈ 30 µs (UR5, Panda), most of it Pinocchio and
    reading the K parent rotations.

    Parameters
    ----------
    robot : Robot
        Nominal model (revolute joints on the target's chain).
    n_samples : int, optional
        Random samples for the reduction; default ``4 × (raw parameter count)``.
    seed : int
        Seed of the sampling (the reduction is deterministic for a given seed).
    tol : float
        Relative residual threshold of the rank test (:mod:`vservo.model.basis`).

    Raises
    ------
    RegressorError
        A prismatic (or other non-revolute) joint on the target's chain, a target fixed to the
        base, too few samples, a tolerance outside (0, 1), or an ambiguous rank decision.
    """

    def __init__(
        self, robot: Robot, *, n_samples: int | None = None, seed: int = 0, tol: float = 1e-8
    ) -> None:
        super().__init__(robot)
        model = robot.model
        target_joint = model.frames[robot.target_frame_id].parentJoint
        if target_joint == 0:
            raise RegressorError(f"robot {robot.name!r}: the target is fixed to the base")
        chain = list(model.supports[target_joint])[1:]
        for jid in chain:
            if model.joints[jid].shortname() not in _REVOLUTE:
                raise RegressorError(
                    f"camera_geometry needs revolute joints on the target's chain; joint "
                    f"{model.names[jid]!r} of robot {robot.name!r} is "
                    f"{model.joints[jid].shortname()}. Use camera_only for such arms."
                )
        slots = [(jid, model.parents[jid], model.names[jid]) for jid in chain]
        slots = [slot for slot in slots if slot[1] != 0]  # base-fixed translations: no effect
        slots.append((None, target_joint, "target"))
        self._slots = slots
        self._parents = [parent for _, parent, _ in slots]
        mask = np.zeros((len(slots), self.n))
        for s, parent in enumerate(self._parents):
            for jid in list(model.supports[parent])[1:]:
                mask[s, model.joints[jid].idx_v] = 1.0
        self._mask = mask

        n_raw = 9 * len(slots)
        n_samples = 4 * n_raw if n_samples is None else int(n_samples)
        if n_samples < n_raw:
            raise RegressorError(
                f"camera_geometry: n_samples = {n_samples} is below the {n_raw} raw parameters "
                f"of robot {robot.name!r}"
            )
        if not 0.0 < tol < 1.0:
            raise RegressorError(f"camera_geometry: tol must be in (0, 1), got {tol!r}")
        rng = np.random.default_rng(seed)
        all_rows = self._gather(np.arange(n_raw))
        samples = np.array(
            [
                self._evaluate(rng.uniform(-np.pi, np.pi, self.n), np.zeros(self.n), all_rows)[0]
                @ rng.standard_normal(self.n)
                for _ in range(n_samples)
            ]
        )
        try:
            basis = independent_columns(samples, tol, f"camera_geometry of {robot.name!r}")
        except BasisError as exc:
            raise RegressorError(str(exc)) from None
        base, dependent, rank = basis.independent, basis.dependent, basis.rank
        self._base, self._dependent = base, dependent
        self._base_rows = self._gather(base)
        self._combination = basis.combination
        self.n_z = rank
        self.n_perp = 2 * rank
        folded = np.count_nonzero(self._combination, axis=1)

        def names(row: str) -> list[str]:
            raw = [
                f"beta*{row}[{i}]*t_{slot_name}[{m}]"
                for _, _, slot_name in slots
                for i in range(3)
                for m in range(3)
            ]
            return [
                raw[b] + (f" (+{c} folded)" if c else "") for b, c in zip(base, folded, strict=True)
            ]

        self.perp_names = names("fax*R0") + names("fay*R1")
        self.z_names = names("R2")

    def _gather(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Constant maps to evaluate raw regressor rows ``Φ[rows]`` with :meth:`_evaluate`.

        Raw row ``9 s + 3 i + m`` is ``D_s[i, m] = (a_j × c)_i = a_j · (c × e_i)`` for each joint
        j supporting the slot's parent, with ``c = R_s[:, m]``. The vectors ``c × e_i`` are
        linear in ``vec R``: returns that map ``L`` (3·len(rows) × 9K), transposed, and the
        joint mask.
        """
        slot, rest = np.divmod(rows, 9)
        i, m = np.divmod(rest, 3)
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        row = 3 * np.arange(len(rows))
        L = np.zeros((3 * len(rows), 9 * len(self._slots)))
        L[row + i1, 9 * slot + 3 * i2 + m] = 1.0  # (c × e_i)[i+1] = c[i+2]
        L[row + i2, 9 * slot + 3 * i1 + m] = -1.0  # (c × e_i)[i+2] = -c[i+1]
        return np.ascontiguousarray(L.T), self._mask[slot]

    def _evaluate(
        self, q: np.ndarray, v: np.ndarray, rows: tuple[np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Raw regressor rows ``Φ[rows]`` (r, n) and their time derivative along v."""
        L_T, mask = rows
        n, r = self.n, len(mask)
        data = self._data
        self.robot.target_kinematics(q, v, data, jacobian=True, jacobian_dot=True)
        axes = data.J[3:]  # (3, n) world joint axes; data.dJ[3:] are their rates
        placements = data.oMi.tolist()  # one conversion: indexing data.oMi is ~1 µs per item
        R = np.array([placements[parent].np for parent in self._parents])[:, :3, :3]  # (K,3,3)
        omega = (axes * v) @ self._mask.T  # (3, K) world angular velocity of each slot's parent
        R_dot = (_SKEW @ omega).T.reshape(-1, 3, 3) @ R
        # [C; Ċ] (2r × 3) with C[row] = c × e_i, then [C; Ċ] @ [axes, axes_dot]
        C = (np.array((R, R_dot)).reshape(2, -1) @ L_T).reshape(2 * r, 3)
        P = C @ np.concatenate((axes, data.dJ[3:]), axis=1)
        return P[:r, :n] * mask, (P[r:, :n] + P[:r, n:]) * mask

    def tensors(self, q: np.ndarray, v: np.ndarray) -> Tensors:
        """See :meth:`KinematicRegressor.tensors`; one Pinocchio pass, closed-form rates."""
        phi, phi_dot = self._evaluate(q, v, self._base_rows)
        r = self.n_z
        B = np.zeros((2, 2, 2 * r, self.n))
        B[0, 0, :r] = B[0, 1, r:] = phi
        B[1, 0, :r] = B[1, 1, r:] = phi_dot
        return B[0], phi, B[1], phi_dot

    def _translations(self, robot: Robot) -> np.ndarray:
        model = robot.model
        return np.array(
            [
                model.jointPlacements[jid].translation
                if jid is not None
                else model.frames[robot.target_frame_id].placement.translation
                for jid, _, _ in self._slots
            ]
        )

    def _check_rotations(self, robot: Robot) -> None:
        _check_same_joints(self.robot, robot)
        if robot.model.frames[robot.target_frame_id].parentJoint != self._parents[-1]:
            raise RegressorError(
                f"robot {robot.name!r} carries the target on another joint than {self.robot.name!r}"
            )
        data = robot.new_data()
        rng = np.random.default_rng(1)
        for _ in range(3):
            q = rng.uniform(-np.pi, np.pi, self.n)
            self.robot.target_kinematics(q, np.zeros(self.n), self._data)
            robot.target_kinematics(q, np.zeros(self.n), data)
            for parent in self._parents:
                error = np.abs(data.oMi[parent].rotation - self._data.oMi[parent].rotation).max()
                if error > 1e-9:
                    raise RegressorError(
                        f"robot {robot.name!r}: joint {robot.model.names[parent]!r} has other "
                        f"axes or placement rotations than in {self.robot.name!r} (difference "
                        f"{error:.2e}); camera_geometry only treats translations as unknown"
                    )

    def true_parameters(
        self, camera: Camera, beta: float, robot: Robot | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Base combinations of ``vec(β k_r t_kᵀ)`` for the camera rows and the robot's ``t_k``.

        Raises
        ------
        RegressorError
            ``robot`` has another joint tree, target joint, joint axes or placement rotations.
        """
        if robot is not None and robot is not self.robot:
            self._check_rotations(robot)
        T = self._translations(robot or self.robot)  # (K, 3)
        rows = np.vstack([camera.K_perp, camera.K_z])  # (3, 3): k_x, k_y, k_z
        raw = beta * (rows[:, None, :, None] * T[None, :, None, :]).reshape(3, -1)
        base = raw[:, self._base] + raw[:, self._dependent] @ self._combination.T
        return base[:2].ravel(), base[2]


_GENERIC_3R = ((0.7, -1.1, 2.3), (-2.4, 0.4, -0.9), (1.9, 2.8, -2.2))
"""Three generic configurations [rad] for the paper-3R structure check (fixed numbers, not
draws: importing ``numpy.random`` costs ≈ 13 ms of a short run's start-up)."""


class Paper3R(KinematicRegressor):
    """The paper's 3R arm: 4 planar + 2 depth parameters, closed form (docs/math.md §2(iii)).

    Joint 1 about ``z_b``, joints 2 and 3 horizontal (θ2 = elevation), base frame at the
    shoulder, lengths l2 (joint 2 → joint 3) and l3 (joint 3 → target). With ``c1 = cos θ1``,
    ``c23 = cos(θ2 + θ3)`` etc.::

        A2 = s2 ζ2,  A3 = s23 (ζ2 + ζ3),  B2 = c2 ζ1,  B3 = c23 ζ1
        W  = [[−c1 A2 − s1 B2, −c1 A3 − s1 B3],
              [−s1 A2 + c1 B2, −s1 A3 + c1 B3]],    Ω = [[0, −1], [1, 0]]
        Y⊥  = S [W, Ω W] (2×4),                  a⊥  = β fα [l2 cφ, l3 cφ, l2 sφ, l3 sφ]
        Y_z = σ [c2 ζ2, c23 (ζ2 + ζ3)] (1×2),    a_z = β [l2, l3]

    Placement ``"below"`` (the paper's literal ``R = R_z(φ)``, camera under the arm looking up):
    ``S = I``, ``σ = 1``. Placement ``"above"`` (``R = R_x(π) R_z(φ)``, camera above looking
    down; the paper scenario): ``S = diag(1, −1)``, ``σ = −1``, same parameters. φ is the
    camera's rotation about the vertical, so ``atan2(a⊥3, a⊥1) = atan2(a⊥4, a⊥2) = φ``; the
    paper's prior ``[−5.67, −4.35, 9.82, 7.53]`` is φ̂ = 120°.

    The tensors are scalar math (no Pinocchio): ≈ 5 µs. The robot is only used to check it has
    this structure and, in :meth:`true_parameters`, for l2 = ‖translation of joint 3's
    placement‖ and l3 = ‖target offset in joint 3‖.

    Parameters
    ----------
    robot : Robot
        A 3R arm of the structure above (checked numerically on its target position).
    placement : {"above", "below"}
        Camera placement (default ``"above"``).

    Raises
    ------
    RegressorError
        Unknown placement or a robot of another structure.
    """

    n_perp = 4
    n_z = 2
    placements = ("above", "below")

    def __init__(self, robot: Robot, *, placement: str = "above") -> None:
        super().__init__(robot)
        if placement not in self.placements:
            raise RegressorError(
                f"paper_3r: unknown placement {placement!r}; valid: {', '.join(self.placements)}"
            )
        self.placement = placement
        self.perp_names = [f"beta*fa*l{k}*{fn}(phi)" for fn in ("cos", "sin") for k in (2, 3)]
        self.z_names = ["beta*l2", "beta*l3"]
        self._sign = -1.0 if placement == "above" else 1.0
        self._lengths(robot)

    @staticmethod
    def _lengths(robot: Robot) -> tuple[float, float]:
        """(l2, l3) [m] of a robot after checking it is the paper's 3R structure."""
        model = robot.model
        if robot.n != 3 or model.frames[robot.target_frame_id].parentJoint != 3:
            raise RegressorError(
                f"paper_3r needs a 3-joint arm with the target on joint 3; robot {robot.name!r} "
                f"has n = {robot.n}. Use camera_only or camera_geometry."
            )
        l2 = float(np.linalg.norm(model.jointPlacements[3].translation))
        l3 = float(np.linalg.norm(model.frames[robot.target_frame_id].placement.translation))
        for q1, q2, q3 in _GENERIC_3R:
            reach = l2 * math.cos(q2) + l3 * math.cos(q2 + q3)
            expected = [
                math.cos(q1) * reach,
                math.sin(q1) * reach,
                l2 * math.sin(q2) + l3 * math.sin(q2 + q3),
            ]
            error = np.abs(robot.target_position(np.array([q1, q2, q3])) - expected).max()
            if error > 1e-9:
                raise RegressorError(
                    f"robot {robot.name!r} is not the paper's 3R arm (joint 1 about z_b, joints "
                    "2-3 horizontal with theta2 the elevation, base frame at the shoulder): its "
                    f"target position differs by {error:.3g} m. Use camera_only or "
                    "camera_geometry."
                )
        return l2, l3

    def tensors(self, q: np.ndarray, v: np.ndarray) -> Tensors:
        """See :meth:`KinematicRegressor.tensors`; closed form (the compiled kernel when it
        is built, else :meth:`tensors_reference`)."""
        if kernels is None:
            return self.tensors_reference(q, v)
        flat = np.empty(60)
        kernels.paper3r_tensors(
            np.ascontiguousarray(q, float), np.ascontiguousarray(v, float), self._sign, flat
        )
        B_perp = flat[:48].reshape(2, 2, 4, 3)
        B_z = flat[48:].reshape(2, 2, 3)
        return B_perp[0], B_z[0], B_perp[1], B_z[1]

    def tensors_reference(self, q: np.ndarray, v: np.ndarray) -> Tensors:
        """The closed form in Python scalar math (the kernel's specification)."""
        q1, q2, q3 = q.tolist()
        w1, w2, w3 = v.tolist()
        w23 = w2 + w3
        c1, s1 = math.cos(q1), math.sin(q1)
        c2, s2 = math.cos(q2), math.sin(q2)
        c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
        a, b, c, d = s1 * c2, c1 * s2, s1 * c23, c1 * s23
        e, f, g, h = c1 * c2, s1 * s2, c1 * c23, s1 * s23
        ad, bd = e * w1 - f * w2, e * w2 - f * w1
        cd, dd = g * w1 - h * w23, g * w23 - h * w1
        ed, fd = -a * w1 - b * w2, b * w1 + a * w2
        gd, hd = -c * w1 - d * w23, d * w1 + c * w23
        # row 1 of B_perp and B_z carry the placement sign m
        m = self._sign
        ma, mb, mc, md, me, mf, mg, mh = m * a, m * b, m * c, m * d, m * e, m * f, m * g, m * h
        mad, mbd, mcd, mdd = m * ad, m * bd, m * cd, m * dd
        med, mfd, mgd, mhd = m * ed, m * fd, m * gd, m * hd
        # fmt: off
        flat = np.fromiter((
            # B_perp row 0: [W00, W01, -W10, -W11], each the coefficients of (zeta1, zeta2, zeta3)
            -a, -b, 0.0, -c, -d, -d, -e, f, 0.0, -g, h, h,
            # B_perp row 1: m [W10, W11, W00, W01]
            me, -mf, 0.0, mg, -mh, -mh, -ma, -mb, 0.0, -mc, -md, -md,
            # B_perp_dot, same layout
            -ad, -bd, 0.0, -cd, -dd, -dd, -ed, fd, 0.0, -gd, hd, hd,
            med, -mfd, 0.0, mgd, -mhd, -mhd, -mad, -mbd, 0.0, -mcd, -mdd, -mdd,
            # B_z = m [[0, c2, 0], [0, c23, c23]] and B_z_dot
            0.0, m * c2, 0.0, 0.0, m * c23, m * c23,
            0.0, -m * s2 * w2, 0.0, 0.0, -m * s23 * w23, -m * s23 * w23,
        ), float, 60)
        # fmt: on
        B_perp = flat[:48].reshape(2, 2, 4, 3)
        B_z = flat[48:].reshape(2, 2, 3)
        return B_perp[0], B_z[0], B_perp[1], B_z[1]

    def true_parameters(
        self, camera: Camera, beta: float, robot: Robot | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``a⊥ = β fα [l2 cφ, l3 cφ, l2 sφ, l3 sφ]``, ``a_z = β [l2, l3]``.

        φ is extracted from the camera rotation: ``R = R_z(φ)`` ("below") or
        ``R = R_x(π) R_z(φ)`` ("above").

        Raises
        ------
        RegressorError
            The rotation is not of the placement's form (within 1e-9), ``fα_x != fα_y``, or the
            robot is not the paper's 3R structure.
        """
        l2, l3 = self._lengths(robot or self.robot)
        fx, fy = camera.focal
        if not math.isclose(fx, fy, rel_tol=1e-12):
            raise RegressorError(
                f"paper_3r assumes square pixels (fa_x = fa_y), got fa = [{fx:g}, {fy:g}] px; "
                "use camera_only or camera_geometry"
            )
        Rz = (
            camera.rotation
            if self.placement == "below"
            else np.diag([1.0, -1.0, -1.0]) @ camera.rotation
        )
        phi = math.atan2(Rz[1, 0], Rz[0, 0])
        c, s = math.cos(phi), math.sin(phi)
        error = np.abs(Rz - [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).max()
        if error > 1e-9:
            form = "R_z(phi)" if self.placement == "below" else "R_x(pi) R_z(phi)"
            raise RegressorError(
                f"paper_3r placement {self.placement!r} needs a camera rotation {form}; the "
                f"camera's differs from the nearest such rotation by {error:.3g}. Use another "
                "placement, camera_only or camera_geometry."
            )
        scale = beta * fx
        return (
            scale * np.array([l2 * c, l3 * c, l2 * s, l3 * s]),
            beta * np.array([l2, l3]),
        )


KINEMATIC_REGRESSORS: Registry[KinematicRegressor] = Registry(
    "kinematic regressor", KinematicRegressor, "vservo.kinematic_regressors", RegressorError
)
"""The kinematic parameterizations by name (:mod:`vservo.plugins`; a plugin subclasses
:class:`KinematicRegressor` and takes the nominal robot first)."""
KINEMATIC_REGRESSORS.register("camera_only", CameraOnly)
KINEMATIC_REGRESSORS.register("camera_geometry", CameraGeometry)
KINEMATIC_REGRESSORS.register("paper_3r", Paper3R)


def make_kinematic_regressor(spec: str | dict, robot: Robot) -> KinematicRegressor:
    """Build a kinematic regressor from a configuration entry.

    Parameters
    ----------
    spec : str or dict
        ``"camera_only"``, ``"camera_geometry"``, ``"paper_3r"`` (or a plugin's name, or
        ``module:Class``), or a dict with ``"type"`` and
        the family's options, e.g. ``{"type": "paper_3r", "placement": "below"}`` or
        ``{"type": "camera_geometry", "n_samples": 400, "seed": 1, "tol": 1e-10}``.
    robot : Robot
        The nominal model the controller knows.

    Raises
    ------
    ValueError (RegressorError)
        Unknown type or option; the message lists the valid ones.
    """
    return KINEMATIC_REGRESSORS.build(spec, robot, skip=("robot",))
