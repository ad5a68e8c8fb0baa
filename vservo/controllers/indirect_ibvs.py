"""Indirect adaptive IBVS with observer and projection (paper eq. 29-36, corrected).

State: observer ``p_xyo`` (2, px), estimates ``â⊥`` (p) and ``â_z`` (q) of the kinematic
parameterization ``β J⊥ ζ = Y⊥(θ, ζ) a⊥``, ``β J_z ζ = Y_z(θ, ζ) a_z`` (eq. 11-12).

Signals: ``e_xy = p_xy − p_xyd``, ``e_a = a_c − a_d``, ``e_v = [e_xy; e_a]``,
``e_o = p_xyo − p_xy``, ``p_o = [p_xyo; a_c]``. With ``Ĵ⊥ ζ = Y⊥(θ, ζ) â⊥`` and
``ĵ_z ζ = Y_z(θ, ζ) â_z``:

    Ĵ*(θ, p_o) = [ a_c^½ (Ĵ⊥ − (p_xyo − O_c) ĵ_z) ;  −2 a_c^{3/2} ĵ_z ]          (31)
    ν = ṗ_d − K_k (p_o − p_d),   u = Ĵ*⁻¹ ν   (n > 3: Ĵ*ᵀ(Ĵ*Ĵ*ᵀ)⁻¹ ν, Remark 3)      (30)
    ṗ_xyo = a_c^½ (Ĵ⊥ u − (p_xy − O_c + e_xy) ĵ_z u) − K_o e_o + K_k^{xy} e_xy       (29)
    â̇⊥ = Γ⊥ a_c^½ Y⊥(θ, u)ᵀ (e_xy − e_o)                                            (32)
    â̇_z = −Γ_z Y_z(θ, u)ᵀ [a_c^½ (p_xy − O_c)ᵀ(e_xy − e_o) + 2 a_c^{3/2} e_a]      (33, corrected)

The printed (33) adds ``+ Γ_z Y_zᵀ a_c^½ e_oᵀ e_xy``; ``az_law="printed"`` selects it. With
the corrected law and no projection, along the true plant with ``ω₁ = J* σ``,

    V = ½ (e_vᵀe_v + e_oᵀe_o + ã⊥ᵀΓ⊥⁻¹ã⊥ + ã_zᵀΓ_z⁻¹ã_z)
    V̇ = −e_vᵀ K_k e_v − e_oᵀ K_o e_o + (e_v − Sᵀ e_o)ᵀ ω₁                          (43)

exactly (see :func:`lyapunov_terms`). Both estimates are projected into norm annuli
(eq. 34-36, :mod:`vservo.controllers.projection`).

``u̇`` (needed by the dynamic loop as ``θ̈_r``) is the closed form
``u̇ = Ĵ*⁻¹(ν̇ − (d/dt Ĵ*) u)`` with ``ν̇ = p̈_d − K_k([ṗ_xyo; ȧ_c] − ṗ_d)`` — every rate in
it is known (θ̇ measured, ȧ_c measured, ṗ_xyo and â̇ from this controller): no image velocity.
For ``n > 3`` the derivative of the pseudo-inverse solution, with ``w = (ĴĴᵀ)⁻¹ν``, is
``u̇ = Ĵ̇ᵀw + Ĵ⁺(ν̇ − Ĵ̇u − ĴĴ̇ᵀw)``.

Options (all off by default; with them off the paper's law is computed exactly as above):

* **Null-space secondary task** (``n > 3``, Remark 3), ``nullspace={type: joint_centering,
  gain: k, q_center: q_c}``: with ``z = k ∘ (q_c − q)`` (``k`` scalar or per joint),

      u = Ĵ⁺ν + (I − Ĵ⁺Ĵ) z = z + Ĵᵀ w,   w = M⁻¹(ν − Ĵ z),  M = ĴĴᵀ

  so ``Ĵ* u = ν`` is unchanged (the task lives in the null space of Ĵ*). Its rate, with
  ``ż = −k ∘ θ̇``: ``ẇ = M⁻¹(ν̇ − Ĵ̇z − Ĵż − Ṁw)``, ``u̇ = ż + Ĵ̇ᵀw + Ĵᵀẇ``,
  ``Ṁ = Ĵ̇Ĵᵀ + ĴĴ̇ᵀ``. ``q_center`` defaults to the middle of the joint limits (0 where
  a joint has none).
* **Damped inverse** (``safeguard={type: damped, lambda: λ}``, any n): damped least squares,
  the same formulas with ``M = ĴĴᵀ + Λ²``, ``Λ = diag(λ)`` — λ a scalar or one value per
  row ``[λ_x, λ_y, λ_a]`` in the rows' units (px/rad, px/rad, px²/rad) — and ``Ṁ = Ĵ̇Ĵᵀ + ĴĴ̇ᵀ``
  (Λ is constant). Then ``Ĵ*u = ν`` only approximately, but ``u`` stays bounded when Ĵ* loses
  rank (docs/math.md §6).
* **Hadamard-ratio projection** (``safeguard={type: hadamard, min_ratio: r}``): with
  ``ℓ(â) = log(|det F| / Π‖F_i‖)`` (``F = Ĵ*`` for n = 3, ``Ĵ*Ĵ*ᵀ`` for n > 3), when the
  ratio ``e^ℓ ≤ r`` and the update would lower it (``∇ℓᵀâ̇ < 0``), the update is projected
  onto the level set: ``â̇ ← â̇ − (∇ℓᵀâ̇ / ∇ℓᵀΓ∇ℓ) Γ∇ℓ`` (after the norm projections). It only
  stops the *estimates* from lowering the ratio (θ and the features move it too) — a
  Cheah-style heuristic with no proof. ``∂ℓ/∂â_k`` is exact:
  ``tr(F⁻¹ ∂F/∂â_k) − Σ_i F_iᵀ ∂F_i/∂â_k / ‖F_i‖²``, ``∂Ĵ*/∂â_k = S B[:, k, :]``.

Both safeguards can be combined as a list.

* **Camera-angle structure** (``structure={type: camera_angle, min_fraction: f,
  restoring_rate: k}``, the ``paper_3r`` parameterization only): the update of â⊥ is
  projected onto the tangent space of the set of physical parameters (one camera angle for
  both links, link scales ≥ f × the prior's), and each â_z component is held on the prior's
  side of ``f a_z(0)`` (:mod:`vservo.controllers.camera_angle`); applied before the norm
  projections. Diagnostic ``camera_angle`` = φ̂ [deg].

``u̇`` is exact for whatever is enabled.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from vservo.controllers.base import (
    ControllerContext,
    FeatureInput,
    KinematicController,
    ParameterError,
    SingularJacobianError,
    StateBlock,
    StateLayout,
    VelocityReference,
)
from vservo.controllers.camera_angle import CameraAngleSet
from vservo.controllers.gains import as_bounds, as_spd_matrix, as_vector
from vservo.controllers.linalg import inverse3, matvec3
from vservo.controllers.projection import PROJECTION_KINDS, project_update
from vservo.kernels import compiled as kernels
from vservo.kernels import fits
from vservo.model.kinematic_regressors import (
    CameraOnly,
    KinematicRegressor,
    Paper3R,
    make_kinematic_regressor,
)
from vservo.model.reference import SumOfSines

__all__ = ["AZ_LAWS", "NULLSPACE_TASKS", "SAFEGUARDS", "STRUCTURES", "IndirectAdaptiveIBVS"]

AZ_LAWS = ("corrected", "printed")
AREA_RATES = ("measured", "model")
NULLSPACE_TASKS = ("joint_centering",)
SAFEGUARDS = ("damped", "hadamard")
STRUCTURES = ("camera_angle",)
_NONE = np.zeros(0)  # a tensor argument the kernel does not read


def _f64(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (no copy when it already is one)."""
    return np.ascontiguousarray(a, dtype=float)


def _S(r_o: np.ndarray, a: float) -> np.ndarray:
    """``S`` of (31) with ``r_o = p_xyo − O_c``: ``Ĵ* = S [Ĵ⊥; ĵ_z]``."""
    sa = a**0.5
    return np.array([[sa, 0.0, -sa * r_o[0]], [0.0, sa, -sa * r_o[1]], [0.0, 0.0, -2.0 * a * sa]])


def _S_dot(r_o: np.ndarray, r_o_dot: np.ndarray, a: float, a_dot: float) -> np.ndarray:
    """``dS/dt`` along ``ṙ_o = ṗ_xyo`` and ``ȧ``."""
    sa = a**0.5
    sa_dot = 0.5 * a_dot / sa
    return np.array(
        [
            [sa_dot, 0.0, -(sa_dot * r_o[0] + sa * r_o_dot[0])],
            [0.0, sa_dot, -(sa_dot * r_o[1] + sa * r_o_dot[1])],
            [0.0, 0.0, -3.0 * sa * a_dot],
        ]
    )


class IndirectAdaptiveIBVS(KinematicController):
    """The paper's indirect adaptive kinematic loop (observer + adaptation + projection).

    With the camera on a robot frame (eye-in-hand; ``ControllerContext.camera_frame``) the
    law is unchanged, with the target's kinematics relative to that frame (the
    ``camera_only`` parameterization; docs/math.md §9).

    Parameters
    ----------
    a_perp0, a_z0 : array_like
        Initial estimates ``â⊥(0)`` (p) and ``â_z(0)`` (q) — the prior camera/arm knowledge.
    parameterization : str or dict
        Kinematic regressor: ``"camera_only"`` (any URDF arm), ``"camera_geometry"``,
        ``"paper_3r"`` or a dict ``{type: ..., <options>}``. See
        :mod:`vservo.model.kinematic_regressors`.
    p_xyo0 : array_like, optional
        Initial observer state [px]; default the measured centroid at t = 0.
    K_k : gain (3×3, block-diagonal: centroid block and area scalar)
        Feature tracking gain [1/s].
    K_o : gain (2×2)
        Observer gain [1/s].
    gamma_perp, gamma_z : gains (p×p, q×q)
        Adaptation gains Γ⊥, Γ_z.
    bounds_perp, bounds_z : [lower, upper], optional
        Projection annuli for ``‖â⊥‖`` and ``‖â_z‖``; ``None`` disables that projection.
    projection : {"euclidean", "gamma"}
        Projection operator form (eq. 34 corrected, or Γ-weighted).
    az_law : {"corrected", "printed"}
        Depth adaptation law (33).
    principal_point : (2,) array_like
        The controller's value of ``O_c`` [px].
    singular_tol : float
        Stop the run when the Hadamard ratio of Ĵ* (``|det|`` over the product of row norms,
        for n > 3 of ``Ĵ*Ĵ*ᵀ``) drops below this (with damping: of the damped matrix).
    nullspace : dict, optional
        ``{type: joint_centering, gain: k, q_center: [...]}`` (n > 3 only; module docs).
    safeguard : dict or list of dict, optional
        ``{type: damped, lambda: λ or [λ_x, λ_y, λ_a]}`` and/or
        ``{type: hadamard, min_ratio: r}`` (module docs).
    area_rate : {"measured", "model"}
        Where ``ȧ_c`` comes from (docs/math.md §4): the measured rate (Remark 4, default) or the
        controller's own estimate ``ȧ_c ≈ −2 a_c^{3/2} ĵ_z θ̇`` (eq. 8 with ``β J_z ≈ ĵ_z``),
        for a camera that gives no area rate. It enters only u̇ (via ν̇ and d/dt Ĵ*).
    structure : dict, optional
        ``{type: camera_angle, min_fraction: f (0.5), restoring_rate: k (50 1/s)}`` (module
        docs; ``paper_3r`` parameterization only).
    """

    camera_mounts: ClassVar[bool] = True

    def __init__(
        self,
        a_perp0,
        a_z0,
        parameterization: str | dict = "camera_only",
        p_xyo0=None,
        K_k=2.0,
        K_o=4.0,
        gamma_perp=1.0,
        gamma_z=1e-6,
        bounds_perp=None,
        bounds_z=None,
        projection: str = "euclidean",
        az_law: str = "corrected",
        principal_point=(0.0, 0.0),
        singular_tol: float = 1e-6,
        nullspace: dict | None = None,
        safeguard: dict | list | None = None,
        area_rate: str = "measured",
        structure: dict | None = None,
    ) -> None:
        self.a_perp0 = a_perp0
        self.a_z0 = a_z0
        self.parameterization = parameterization
        self.p_xyo0 = p_xyo0
        self.K_k = K_k
        self.K_o = K_o
        self.gamma_perp = gamma_perp
        self.gamma_z = gamma_z
        self.bounds_perp = bounds_perp
        self.bounds_z = bounds_z
        self.projection = projection
        self.az_law = az_law
        self.principal_point = principal_point
        self.singular_tol = singular_tol
        self.nullspace = nullspace
        self.safeguard = safeguard
        self.area_rate = area_rate
        self.structure = structure

    # ----------------------------------------------------------------- configure
    def configure(self, ctx: ControllerContext) -> None:
        if isinstance(self.parameterization, KinematicRegressor):
            self.regressor_ = self.parameterization
        else:
            try:
                self.regressor_ = make_kinematic_regressor(self.parameterization, ctx.robot)
            except ValueError as exc:
                raise ParameterError("parameterization", str(exc)) from exc
        try:
            self.regressor_.in_frame(ctx.camera_frame)
        except ValueError as exc:
            raise ParameterError("parameterization", str(exc)) from exc
        reg = self.regressor_
        self.n_ = ctx.n
        p, q = reg.n_perp, reg.n_z
        self.a_perp0_ = as_vector(self.a_perp0, p, "a_perp0")
        self.a_z0_ = as_vector(self.a_z0, q, "a_z0")
        if self.p_xyo0 is None:
            if ctx.initial_features is None:
                raise ParameterError("p_xyo0", "required when no initial measurement is known")
            self.p_xyo0_ = np.asarray(ctx.initial_features[:2], float).copy()
        else:
            self.p_xyo0_ = as_vector(self.p_xyo0, 2, "p_xyo0")
        K_k = as_spd_matrix(self.K_k, 3, "K_k")
        if np.any(K_k[:2, 2] != 0.0):
            raise ParameterError("K_k", "must be block-diagonal (centroid 2x2 block, area scalar)")
        self.K_k_ = K_k  # the gain as a matrix (the Lyapunov terms use it)
        self.K_o_ = as_spd_matrix(self.K_o, 2, "K_o")
        self.gamma_perp_ = as_spd_matrix(self.gamma_perp, p, "gamma_perp")
        self.gamma_z_ = as_spd_matrix(self.gamma_z, q, "gamma_z")
        self.bounds_perp_ = (
            None if self.bounds_perp is None else as_bounds(self.bounds_perp, "bounds_perp")
        )
        self.bounds_z_ = None if self.bounds_z is None else as_bounds(self.bounds_z, "bounds_z")
        if self.projection not in PROJECTION_KINDS:
            raise ParameterError(
                "projection", f"unknown {self.projection!r}; valid: {', '.join(PROJECTION_KINDS)}"
            )
        if self.az_law not in AZ_LAWS:
            raise ParameterError("az_law", f"unknown {self.az_law!r}; valid: {', '.join(AZ_LAWS)}")
        self.O_ = tuple(as_vector(self.principal_point, 2, "principal_point").tolist())
        tol = float(self.singular_tol)
        if not 0.0 <= tol < 1.0:
            raise ParameterError("singular_tol", f"must be in [0, 1), got {tol}")
        self.singular_tol_ = tol
        if self.area_rate not in AREA_RATES:
            raise ParameterError(
                "area_rate", f"unknown {self.area_rate!r}; valid: {', '.join(AREA_RATES)}"
            )
        self.model_area_rate_ = self.area_rate == "model"
        weighted = self.projection == "gamma"
        self.proj_gamma_perp_ = self.gamma_perp_ if weighted else None
        self.proj_gamma_z_ = self.gamma_z_ if weighted else None
        self.printed_ = self.az_law == "printed"
        self.gamma_ = np.zeros((p + q, p + q))
        self.gamma_[:p, :p] = self.gamma_perp_
        self.gamma_[p:, p:] = self.gamma_z_
        self.stacked_shape_ = (3, p + q, self.n_)
        (k00, k01), (k10, k11) = K_k[:2, :2].tolist()
        self.K_k_floats_ = ((k00, k01), (k10, k11), float(K_k[2, 2]))
        (o00, o01), (o10, o11) = self.K_o_.tolist()
        self.K_o_floats_ = ((o00, o01), (o10, o11))
        self._configure_options(ctx)
        self.layout_ = StateLayout.of(self.state_blocks())

    def _configure_options(self, ctx: ControllerContext) -> None:
        n = ctx.n
        self.ns_gain_ = self.ns_center_ = None
        if self.nullspace is not None:
            spec = self.nullspace
            if not isinstance(spec, dict) or spec.get("type") not in NULLSPACE_TASKS:
                raise ParameterError(
                    "nullspace",
                    f"expected {{type: {'|'.join(NULLSPACE_TASKS)}, gain: k, q_center: [...]}}, "
                    f"got {spec!r}",
                )
            unknown = sorted(set(spec) - {"type", "gain", "q_center"})
            if unknown:
                raise ParameterError(
                    "nullspace", f"unknown key(s) {unknown}; valid: type, gain, q_center"
                )
            if n <= 3:
                raise ParameterError(
                    "nullspace",
                    f"a null-space task needs n > 3 joints (Ĵ* is 3×n); the robot has n = {n}",
                )
            gain = np.asarray(spec.get("gain", 1.0), float)
            gain = np.full(n, float(gain)) if gain.ndim == 0 else gain
            gain = as_vector(gain, n, "nullspace")
            if np.any(gain < 0):
                raise ParameterError("nullspace", f"gain must be >= 0, got {gain.tolist()}")
            if spec.get("q_center") is None:
                model = ctx.robot.model
                lo = np.asarray(model.lowerPositionLimit, float)
                hi = np.asarray(model.upperPositionLimit, float)
                ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo) & (hi - lo < 1e10)
                center = np.where(ok, 0.5 * (lo + hi), 0.0)
            else:
                center = as_vector(spec["q_center"], n, "nullspace")
            self.ns_gain_, self.ns_center_ = gain, center
        self.damping_ = None
        self.min_ratio_ = None
        if self.safeguard is not None:
            specs = self.safeguard if isinstance(self.safeguard, list) else [self.safeguard]
            for spec in specs:
                kind = spec.get("type") if isinstance(spec, dict) else None
                if kind == "damped" and set(spec) <= {"type", "lambda"}:
                    lam = np.asarray(spec.get("lambda", 1.0), float)
                    lam = as_vector(
                        np.full(3, float(lam)) if lam.ndim == 0 else lam, 3, "safeguard"
                    )
                    if np.any(lam <= 0):
                        raise ParameterError("safeguard", f"lambda must be > 0, got {lam.tolist()}")
                    self.damping_ = np.diag(lam * lam)
                elif kind == "hadamard" and set(spec) <= {"type", "min_ratio"}:
                    r = float(as_vector([spec.get("min_ratio", 0.05)], 1, "safeguard")[0])
                    if not 0 < r < 1:
                        raise ParameterError("safeguard", f"min_ratio must be in (0, 1), got {r}")
                    self.min_ratio_ = r
                else:
                    raise ParameterError(
                        "safeguard",
                        f"expected {{type: damped, lambda: λ}} or {{type: hadamard, min_ratio: r}}"
                        f" (or a list of them), got {spec!r}",
                    )
        self.extended_ = self.ns_gain_ is not None or self.damping_ is not None
        self.structure_ = self._configure_structure()
        self._configure_kernel()

    def _configure_structure(self) -> CameraAngleSet | None:
        """The camera-angle set of ``structure`` (None when the option is off)."""
        spec = self.structure
        if spec is None:
            return None
        keys = {"type", "min_fraction", "restoring_rate"}
        if not isinstance(spec, dict) or spec.get("type") not in STRUCTURES:
            raise ParameterError(
                "structure",
                f"expected {{type: {'|'.join(STRUCTURES)}, min_fraction: f, restoring_rate: k}},"
                f" got {spec!r}",
            )
        unknown = sorted(set(spec) - keys)
        if unknown:
            raise ParameterError(
                "structure", f"unknown key(s) {unknown}; valid: {', '.join(sorted(keys))}"
            )
        if type(self.regressor_) is not Paper3R:
            raise ParameterError(
                "structure",
                "camera_angle is the paper 3R's parameter set (a_perp = [m2 cos φ, m3 cos φ, "
                "m2 sin φ, m3 sin φ]): it needs parameterization paper_3r, not "
                f"{type(self.regressor_).__name__}",
            )
        options = {
            key: float(as_vector([spec[key]], 1, "structure")[0])
            for key in ("min_fraction", "restoring_rate")
            if key in spec
        }
        return CameraAngleSet(self.a_perp0_, self.a_z0_, self.gamma_perp_, **options)

    def _configure_kernel(self) -> None:
        """Use the compiled kernel for the standard options (the reference otherwise)."""
        self.kernel_ = None
        # the kernel expands CameraOnly's (J, J̇) itself (not a subclass: it may change tensors)
        self.camera_only_ = type(self.regressor_) is CameraOnly
        m = self.regressor_.n_perp + self.regressor_.n_z
        if kernels is None or self.ns_gain_ is not None or self.min_ratio_ is not None:
            return
        if self.n_ < 3 or not fits(joints=self.n_, parameters=m):  # the reference beyond
            return
        (k00, k01), (k10, k11), k_a = self.K_k_floats_
        (o00, o01), (o10, o11) = self.K_o_floats_
        lo_p, hi_p = self.bounds_perp_ or (0.0, 0.0)
        lo_z, hi_z = self.bounds_z_ or (0.0, 0.0)
        damped = self.damping_ is not None
        lam2 = np.diag(self.damping_).tolist() if damped else [0.0, 0.0, 0.0]
        structure = self.structure_
        self.kernel_par_ = np.array(
            [k00, k01, k10, k11, k_a, o00, o01, o10, o11, *self.O_, lo_p, hi_p, lo_z, hi_z,
             self.singular_tol_, *lam2, 0.0,
             *(np.zeros(23) if structure is None else structure.kernel_parameters())]
        )  # fmt: skip
        self.kernel_flags_ = (
            int(self.printed_)
            | 2 * int(self.model_area_rate_)
            | 4 * int(self.bounds_perp_ is not None)
            | 8 * int(self.bounds_z_ is not None)
            | 16 * int(self.projection == "gamma")
            | 32 * int(damped)
            | 64 * int(self.camera_only_)
            | 128 * int(structure is not None)
        )
        self.gamma_ = np.ascontiguousarray(self.gamma_)
        self.kernel_ = kernels.indirect_ibvs

    def state_blocks(self) -> list[StateBlock]:
        return [
            StateBlock("p_xyo", self.p_xyo0_),
            StateBlock("a_perp", self.a_perp0_),
            StateBlock("a_z", self.a_z0_),
        ]

    def true_state(self, plant, camera, beta) -> dict[str, np.ndarray]:
        a_perp, a_z = self.regressor_.true_parameters(camera, beta, plant)
        return {"a_perp": a_perp, "a_z": a_z}

    # ----------------------------------------------------------------- compute
    def compute(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        """The loop at ``(t, x, inp)``: the compiled kernel when it is built and the options
        are the standard ones, else :meth:`compute_reference` (the same equations)."""
        if self.kernel_ is None:
            return self.compute_reference(t, x, inp)
        n, p, m = self.n_, self.regressor_.n_perp, x.size - 2
        if self.camera_only_:
            J, J_dot = self.regressor_.jacobians(inp.q, inp.v)
            B_perp, B_z, B_perp_dot, B_z_dot = J, _NONE, J_dot, _NONE
        else:
            B_perp, B_z, B_perp_dot, B_z_dot = self.regressor_.tensors(inp.q, inp.v)
        out = np.empty(2 * n + 4 + m)
        f64 = _f64  # the kernel reads raw C-contiguous float64 buffers
        singular, ratio, proj_perp, proj_z, angle = self.kernel_(
            f64(x),
            f64(B_perp),
            f64(B_z),
            f64(B_perp_dot),
            f64(B_z_dot),
            f64(inp.p_xy),
            inp.a,
            inp.a_dot,
            f64(inp.p_d),
            f64(inp.p_d_dot),
            f64(inp.p_d_ddot),
            f64(inp.v),
            self.kernel_par_,
            self.gamma_,
            out,
            n,
            p,
            m - p,
            self.kernel_flags_,
        )
        if singular:
            self._singular(t, ratio)
        diagnostics = {
            "e_o": out[2 * n + 2 + m :],
            "jacobian_ratio": ratio,
            "projection_perp": proj_perp,
            "projection_z": proj_z,
        }
        if self.structure_ is not None:
            diagnostics["camera_angle"] = np.degrees(angle)
        return VelocityReference(out[:n], out[n : 2 * n]), out[2 * n : 2 * n + 2 + m], diagnostics

    @property
    def u_dot_exact(self) -> bool:  # type: ignore[override]
        """u̇ is the exact rate of u along the known rates, except with ``area_rate: model``:
        then it follows the modelled area rate −2 a^{3/2} ĵ_z θ̇, not the measured one (exact
        along the true motion when the model is)."""
        return self.area_rate != "model"

    def _own_law(self) -> bool:
        """The kernel is this class's law: built, and neither :meth:`compute` nor
        :meth:`compute_reference` overridden by a subclass."""
        cls = type(self)
        return (
            self.kernel_ is not None
            and cls.compute is IndirectAdaptiveIBVS.compute
            and cls.compute_reference is IndirectAdaptiveIBVS.compute_reference
        )

    def offers_cascade_kernel(self) -> bool:
        """The compiled continuous cascade may run this loop: its kernel holds the options."""
        return self._own_law()

    def kernel_step(self, reference: Any) -> Callable | None:
        """:meth:`compute` through the kernel on buffers bound once, for a digital controller's
        tick (:meth:`KinematicController.kernel_step`): ``step(t, x, q, v, p, a_dot) -> (u,
        u̇, ẋ, diagnostics)``, ``u``, ``u̇`` and ``ẋ`` views of one output buffer rewritten at
        each call, the diagnostics fresh. None for a reference other than :class:`SumOfSines`
        or when :meth:`_own_law` does not hold."""
        if not self._own_law() or type(reference) is not SumOfSines:
            return None
        n, n_perp, m = self.n_, self.regressor_.n_perp, self.layout_.size - 2
        out = np.empty(2 * n + 4 + m)  # u, u̇, ẋ, e_o (compute)
        u, u_dot, x_dot, e_o = out[:n], out[n : 2 * n], out[2 * n : 2 * n + 2 + m], out[-2:]
        if self.camera_only_:
            jacobians = self.regressor_.jacobians

            def tensors(q, v):
                J, J_dot = jacobians(q, v)
                return J, _NONE, J_dot, _NONE

        else:
            tensors = self.regressor_.tensors
        kernel, f64, singular_stop = self.kernel_, np.ascontiguousarray, self._singular
        par, gamma, flags, n_z = self.kernel_par_, self.gamma_, self.kernel_flags_, m - n_perp
        camera_angle = self.structure_ is not None

        def step(t, x, q, v, p, a_dot):
            s_d, s_d_dot, s_d_ddot = reference(t)
            B_perp, B_z, B_perp_dot, B_z_dot = tensors(q, v)
            singular, ratio, proj_perp, proj_z, angle = kernel(
                x, f64(B_perp, dtype=float), f64(B_z, dtype=float),
                f64(B_perp_dot, dtype=float), f64(B_z_dot, dtype=float), f64(p[:2], dtype=float),
                float(p[2]), a_dot, s_d, s_d_dot, s_d_ddot, f64(v, dtype=float), par, gamma,
                out, n, n_perp, n_z, flags,
            )  # fmt: skip
            if singular:
                singular_stop(t, ratio)
            diagnostics = {
                "e_o": e_o.copy(),
                "jacobian_ratio": ratio,
                "projection_perp": proj_perp,
                "projection_z": proj_z,
            }
            if camera_angle:
                diagnostics["camera_angle"] = np.degrees(angle)
            return u, u_dot, x_dot, diagnostics

        step.u, step.u_dot = u, u_dot  # the views it writes, for a twin to read in place
        return step

    def _singular(self, t: float, ratio: float):
        raise SingularJacobianError(
            f"estimated feature Jacobian singular at t = {t:.4f} s "
            f"(Hadamard ratio {ratio:.2e} < {self.singular_tol_:.0e})"
        )

    def compute_reference(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        """The paper's equations (module docstring) in plain numpy, every option included:
        the specification the compiled kernel is checked against (tests/test_kernels.py)."""
        p = self.regressor_.n_perp
        p_xyo, a_perp, a_z = self.layout_.split(x)
        a, a_dot, p_xy = inp.a, inp.a_dot, inp.p_xy
        sa = a**0.5
        O_c = np.asarray(self.O_)
        K_k, K_o = self.K_k_, self.K_o_
        B_perp, B_z, B_perp_dot, B_z_dot = self.regressor_.tensors(inp.q, inp.v)
        J_perp = a_perp @ B_perp  # Ĵ⊥ (2, n)
        j_z = a_z @ B_z  # ĵ_z (n,)
        if self.model_area_rate_:
            a_dot = -2.0 * a**1.5 * (j_z @ inp.v)

        # (31) Ĵ* = S(p_xyo, a) G with G = [Ĵ⊥; ĵ_z], and the control (30)
        G = np.vstack([J_perp, j_z])
        S = _S(p_xyo - O_c, a)
        J_star = S @ G
        e_xy = p_xy - inp.p_d[:2]
        e_a = a - inp.p_d[2]
        e_o = p_xyo - p_xy
        p_o = np.append(p_xyo, a)
        nu = inp.p_d_dot - K_k @ (p_o - inp.p_d)
        if self.extended_:
            u, w, inv, inv_M, z, ratio = self._extended_solve(t, J_star, nu, inp.q)
        else:
            F = J_star if self.n_ == 3 else J_star @ J_star.T
            inv, ratio = inverse3(F)
            if inv is None or not ratio >= self.singular_tol_:
                self._singular(t, ratio)
            F_inv = np.array(inv).reshape(3, 3)
            w = F_inv @ nu
            u = w if self.n_ == 3 else J_star.T @ w

        # (29) observer, (32)-(33) adaptation along Y(θ, u)
        r = p_xy - O_c
        p_xyo_dot = sa * (J_perp @ u - (r + e_xy) * (j_z @ u)) - K_o @ e_o + K_k[:2, :2] @ e_xy
        Y_perp = B_perp @ u  # Y⊥(θ, u) (2, p)
        Y_z = B_z @ u  # Y_z(θ, u) (q,)
        d = e_xy - e_o
        depth = sa * (r @ d) + 2.0 * a**1.5 * e_a
        if self.printed_:
            depth -= sa * (e_o @ e_xy)
        a_perp_dot = self.gamma_perp_ @ (sa * (d @ Y_perp))
        a_z_dot = -(self.gamma_z_ @ (depth * Y_z))
        proj_perp = proj_z = 0
        if self.structure_ is not None:  # before the norm annuli: both keep a tangent update
            a_perp_dot, camera_angle = self.structure_.project_perp(a_perp, a_perp_dot)
            a_z_dot = self.structure_.project_z(a_z, a_z_dot)
        if self.bounds_perp_ is not None:
            a_perp_dot, proj_perp = project_update(
                a_perp, a_perp_dot, *self.bounds_perp_, self.proj_gamma_perp_
            )
        if self.bounds_z_ is not None:
            a_z_dot, proj_z = project_update(a_z, a_z_dot, *self.bounds_z_, self.proj_gamma_z_)
        g = np.concatenate([a_perp_dot, a_z_dot])
        proj_ratio = 0
        if self.min_ratio_ is not None and ratio <= self.min_ratio_ and inv is not None:
            B = np.zeros(self.stacked_shape_)
            B[:2, :p] = B_perp
            B[2, p:] = B_z
            proj_ratio = self._project_ratio(J_star, S, B, inv, g)

        # u̇ = Ĵ*⁻¹ (ν̇ − (d/dt Ĵ*) u), d/dt Ĵ* = Ṡ G + S Ġ: known rates only
        G_dot = np.vstack([a_perp @ B_perp_dot + g[:p] @ B_perp, a_z @ B_z_dot + g[p:] @ B_z])
        J_star_dot = _S_dot(p_xyo - O_c, p_xyo_dot, a, a_dot) @ G + S @ G_dot
        p_o_dot = np.append(p_xyo_dot, a_dot)
        nu_dot = inp.p_d_ddot - K_k @ (p_o_dot - inp.p_d_dot)
        if self.extended_:
            u_dot = self._extended_rate(J_star, J_star_dot, w, inv_M, z, nu_dot, inp.v)
        elif self.n_ == 3:
            u_dot = F_inv @ (nu_dot - J_star_dot @ u)
        else:  # derivative of u = Ĵ*ᵀ (Ĵ*Ĵ*ᵀ)⁻¹ ν
            w_dot = F_inv @ (nu_dot - J_star_dot @ u - J_star @ (J_star_dot.T @ w))
            u_dot = J_star_dot.T @ w + J_star.T @ w_dot

        x_dot = np.concatenate([p_xyo_dot, g])
        diagnostics = {
            "e_o": e_o,
            "jacobian_ratio": ratio,
            "projection_perp": proj_perp,
            "projection_z": proj_z,
        }
        if self.min_ratio_ is not None:
            diagnostics["projection_ratio"] = proj_ratio
        if self.structure_ is not None:
            diagnostics["camera_angle"] = np.degrees(camera_angle)
        return VelocityReference(u, u_dot), x_dot, diagnostics

    def feature_jacobian(self, t: float, x: np.ndarray, inp: FeatureInput) -> np.ndarray:
        """``Ĵ*(θ, p) = [a^½ (Ĵ⊥ − (p_xy − O_c) ĵ_z) ; −2 a^{3/2} ĵ_z]`` (eq. 8 with the
        estimates, at the measured centroid; (31) uses the observer's) [px/rad, px²/rad]."""
        B_perp, B_z, _, _ = self.regressor_.tensors(inp.q, inp.v)
        sa = inp.a**0.5
        _, a_perp, a_z = self.layout_.split(x)
        j_z = a_z @ B_z  # ĵ_z (n,)
        out = np.empty((3, self.n_))
        out[:2] = sa * (a_perp @ B_perp - np.subtract(inp.p_xy, self.O_)[:, None] * j_z)
        out[2] = -2.0 * inp.a * sa * j_z
        return out

    # ----------------------------------------------------------------- options
    def _extended_solve(self, t, A, nu, q):
        """Null-space task and/or damped inverse: ``u = z + Aᵀ M⁻¹(ν − A z)`` (module docs).

        Returns ``(u, w, inv_F, inv_M, z, ratio)`` with ``F = A`` (n = 3) or ``AAᵀ`` and
        ``ratio`` its Hadamard ratio (the undamped one, for diagnostics and the projection).
        """
        n = self.n_
        AAt = A @ A.T
        inv_F, ratio = inverse3(A if n == 3 else AAt)
        if self.damping_ is None:
            inv_M, ratio_M = inv_F, ratio
        else:
            M = AAt + self.damping_
            inv_M, ratio_M = inverse3(M)
        if not ratio_M >= self.singular_tol_:
            raise SingularJacobianError(
                f"estimated feature Jacobian singular at t = {t:.4f} s "
                f"(Hadamard ratio {ratio_M:.2e} < {self.singular_tol_:.0e})"
            )
        if self.ns_gain_ is None:
            z = None
            w = matvec3(inv_M, *nu)
            u = A.T @ w
        else:
            z = self.ns_gain_ * (self.ns_center_ - q)
            r0, r1, r2 = (A @ z).tolist()
            w = matvec3(inv_M, nu[0] - r0, nu[1] - r1, nu[2] - r2)
            u = z + A.T @ w
        return u, w, inv_F, inv_M, z, ratio

    def _extended_rate(self, A, A_dot, w, inv_M, z, nu_dot, v):
        """``u̇ = ż + Ȧᵀw + Aᵀẇ``, ``ẇ = M⁻¹(ν̇ − Ȧz − Aż − Ṁw)`` (module docs)."""
        M_dot = A_dot @ A.T
        M_dot += M_dot.T
        rhs = np.asarray(nu_dot) - M_dot @ w
        if z is not None:
            z_dot = -self.ns_gain_ * v
            rhs -= A_dot @ z + A @ z_dot
        w_dot = matvec3(inv_M, *rhs.tolist())
        u_dot = A_dot.T @ w + A.T @ w_dot
        if z is not None:
            u_dot += z_dot
        return u_dot

    def _project_ratio(self, A, S, B, inv_F, g) -> int:
        """Project ``g`` (in place) so that it does not lower the Hadamard ratio (docs)."""
        Fi = np.array(inv_F).reshape(3, 3)
        C = np.einsum("ij,jkn->ikn", S, B)  # ∂A/∂â_k = C[:, k, :]
        if self.n_ == 3:
            rn2 = np.einsum("ij,ij->i", A, A)
            grad = np.einsum("ji,ikj->k", Fi, C) - np.einsum("ij,ikj->k", A / rn2[:, None], C)
        else:
            F = A @ A.T
            W = F / np.einsum("ij,ij->i", F, F)[:, None]
            grad = 2.0 * np.einsum("ij,ikj->k", Fi @ A, C)
            grad -= np.einsum("il,ikj,lj->k", W, C, A) + np.einsum("il,ij,lkj->k", W, A, C)
        slope = float(grad @ g)
        if slope >= 0.0:
            return 0
        gg = self.gamma_ @ grad
        g -= (slope / float(grad @ gg)) * gg
        return 1
