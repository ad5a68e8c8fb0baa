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
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vservo.controllers.base import (
    ControllerContext,
    KinematicController,
    KinematicInput,
    ParameterError,
    SingularJacobianError,
    StateBlock,
    VelocityReference,
)
from vservo.controllers.gains import as_bounds, as_spd_matrix, as_vector
from vservo.controllers.linalg import hadamard_ratio3, solve3
from vservo.controllers.projection import PROJECTION_KINDS, project_update
from vservo.kinematic_regressors import KinematicRegressor, make_kinematic_regressor

__all__ = ["AZ_LAWS", "IndirectAdaptiveIBVS"]

AZ_LAWS = ("corrected", "printed")


class IndirectAdaptiveIBVS(KinematicController):
    """The paper's indirect adaptive kinematic loop (observer + adaptation + projection).

    Parameters
    ----------
    a_perp0, a_z0 : array_like
        Initial estimates ``â⊥(0)`` (p) and ``â_z(0)`` (q) — the prior camera/arm knowledge.
    parameterization : str or dict
        Kinematic regressor: ``"camera_only"`` (any URDF arm), ``"camera_geometry"``,
        ``"paper_3r"`` or a dict ``{type: ..., <options>}``. See
        :mod:`vservo.kinematic_regressors`.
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
        for n > 3 of ``Ĵ*Ĵ*ᵀ``) drops below this.
    """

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

    # ----------------------------------------------------------------- configure
    def configure(self, ctx: ControllerContext) -> None:
        if isinstance(self.parameterization, KinematicRegressor):
            self.regressor_ = self.parameterization
        else:
            try:
                self.regressor_ = make_kinematic_regressor(self.parameterization, ctx.robot)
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
        self.K_k_ = K_k
        self.K_kxy_ = K_k[:2, :2].copy()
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
        self.O_ = as_vector(self.principal_point, 2, "principal_point")
        tol = float(self.singular_tol)
        if not 0.0 <= tol < 1.0:
            raise ParameterError("singular_tol", f"must be in [0, 1), got {tol}")
        self.singular_tol_ = tol
        weighted = self.projection == "gamma"
        self.proj_gamma_perp_ = self.gamma_perp_ if weighted else None
        self.proj_gamma_z_ = self.gamma_z_ if weighted else None
        self.slices_ = (slice(0, 2), slice(2, 2 + p), slice(2 + p, 2 + p + q))
        self.printed_ = self.az_law == "printed"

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
    def estimated_jacobian(self, q: np.ndarray, x: np.ndarray, a: float) -> np.ndarray:
        """Ĵ*(θ, p_o) of eq. (31) (3×n) for state ``x`` and measured area ``a``."""
        s_o, s_p, s_z = self.slices_
        B_perp, B_z, _, _ = self.regressor_.tensors(q, np.zeros_like(q))
        J_perp = x[s_p] @ B_perp
        j_z = x[s_z] @ B_z
        sa = a**0.5
        top = sa * (J_perp - np.outer(x[s_o] - self.O_, j_z))
        return np.vstack([top, -2.0 * a * sa * j_z])

    def compute(
        self, t: float, x: np.ndarray, inp: KinematicInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        s_o, s_p, s_z = self.slices_
        p_xyo, a_perp, a_z = x[s_o], x[s_p], x[s_z]
        a, a_dot = inp.a, inp.a_dot
        p_d, p_d_dot = inp.p_d, inp.p_d_dot
        B_perp, B_z, B_perp_dot, B_z_dot = self.regressor_.tensors(inp.q, inp.v)

        # Estimated feature Jacobian (31) and control (30).
        J_perp = a_perp @ B_perp  # (2, n)
        j_z = a_z @ B_z  # (n,)
        sa = a**0.5
        a32 = a * sa
        r_o = p_xyo - self.O_
        A = np.empty((3, self.n_))
        A[:2] = sa * (J_perp - np.outer(r_o, j_z))
        A[2] = -2.0 * a32 * j_z
        e_xy = inp.p_xy - p_d[:2]
        e_a = a - p_d[2]
        e_o = p_xyo - inp.p_xy
        e_po = np.array([p_xyo[0] - p_d[0], p_xyo[1] - p_d[1], e_a])
        nu = p_d_dot - self.K_k_ @ e_po
        if self.n_ == 3:
            ratio = hadamard_ratio3(A)
            if not ratio >= self.singular_tol_:
                raise SingularJacobianError(
                    f"estimated feature Jacobian singular at t = {t:.4f} s "
                    f"(Hadamard ratio {ratio:.2e} < {self.singular_tol_:.0e})"
                )
            u = solve3(A, nu)
        else:
            AAt = A @ A.T
            ratio = hadamard_ratio3(AAt)
            if not ratio >= self.singular_tol_:
                raise SingularJacobianError(
                    f"estimated feature Jacobian lost rank at t = {t:.4f} s "
                    f"(Hadamard ratio of ĴĴᵀ {ratio:.2e} < {self.singular_tol_:.0e})"
                )
            w = solve3(AAt, nu)
            u = A.T @ w

        # Observer (29) and adaptation (32-33) along Y(θ, u).
        Y_perp_u = B_perp @ u  # (2, p)
        Y_z_u = B_z @ u  # (q,)
        jz_u = float(a_z @ Y_z_u)
        r_xy = inp.p_xy - self.O_
        p_xyo_dot = (
            sa * (Y_perp_u @ a_perp - (r_xy + e_xy) * jz_u) - self.K_o_ @ e_o + self.K_kxy_ @ e_xy
        )
        d = e_xy - e_o
        g_perp = self.gamma_perp_ @ (sa * (d @ Y_perp_u))
        scal = sa * float(r_xy @ d) + 2.0 * a32 * e_a
        if self.printed_:
            scal -= sa * float(e_o @ e_xy)
        g_z = self.gamma_z_ @ (-scal * Y_z_u)
        proj_perp = proj_z = 0
        if self.bounds_perp_ is not None:
            g_perp, proj_perp = project_update(
                a_perp, g_perp, *self.bounds_perp_, self.proj_gamma_perp_
            )
        if self.bounds_z_ is not None:
            g_z, proj_z = project_update(a_z, g_z, *self.bounds_z_, self.proj_gamma_z_)

        # u̇ in closed form: d/dt Ĵ* from known rates only.
        J_perp_dot = a_perp @ B_perp_dot + g_perp @ B_perp
        j_z_dot = a_z @ B_z_dot + g_z @ B_z
        sa_dot = 0.5 * a_dot / sa
        a32_dot = 1.5 * sa * a_dot
        A_dot = np.empty((3, self.n_))
        A_dot[:2] = sa_dot * (J_perp - np.outer(r_o, j_z)) + sa * (
            J_perp_dot - np.outer(p_xyo_dot, j_z) - np.outer(r_o, j_z_dot)
        )
        A_dot[2] = -2.0 * (a32_dot * j_z + a32 * j_z_dot)
        e_po_dot = np.array(
            [p_xyo_dot[0] - p_d_dot[0], p_xyo_dot[1] - p_d_dot[1], a_dot - p_d_dot[2]]
        )
        nu_dot = inp.p_d_ddot - self.K_k_ @ e_po_dot
        if self.n_ == 3:
            u_dot = solve3(A, nu_dot - A_dot @ u)
        else:
            u_dot = A_dot.T @ w + A.T @ solve3(AAt, nu_dot - A_dot @ u - A @ (A_dot.T @ w))

        x_dot = np.concatenate((p_xyo_dot, g_perp, g_z))
        diagnostics = {
            "e_o": e_o,
            "jacobian_ratio": ratio,
            "projection_perp": proj_perp,
            "projection_z": proj_z,
        }
        return VelocityReference(u, u_dot), x_dot, diagnostics
