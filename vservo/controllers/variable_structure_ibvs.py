"""Unit-vector variable-structure IBVS (Cunha, Hsu, Costa & Lizarralde 2003 line; docs/math.md §5).

Same plant structure as the direct MRAC loop (:mod:`vservo.controllers.planar_camera`):
known kinematics, a camera looking along the base ``±z`` axis with unknown angle φ, focal and
β, a Cartesian command ``u = J⁺ v_c`` pre-rotated by the nominal angle φ0, so that

    ȧ_c = −2 β a_c^{3/2} ż,   ṗ_xy = K0 ū − β a_c^½ (p_xy − O_c) ż,   K0 = β fα R_2(∓δ).

**Depth** (nominal, robust by sign): ``ν_a = ȧ_d − k_a e_a``, ``ż = −ν_a / (2 β̂ a_c^{3/2})``,
so ``ȧ_c = (β/β̂) ν_a`` — exponentially stable for any ``β̂ > 0`` (the feedforward is scaled).

**Centroid** (nominal feedforward + unit-vector term). With ``k̂ = β̂ fα̂``, the filtered
centroid ``p_f`` (``ṗ_f = (p_xy − p_f)/τ_f``) and ``e_f = p_f − p_xyd``:

    ν_xy = ṗ_xyd − k_xy e_f,      c = (p_f − O_c) ν_a / (2 a_c)
    ρ    = ρ0 + ρ1 ‖ν_xy‖_s,      ‖ν‖_s = (νᵀν + (1 px/s)²)^½
    ū    = [ν_xy − c − ρ S_p e_f / (e_fᵀe_f + ε²)^½] / k̂

The unit vector ``e/‖e‖`` is smoothed into ``e/(‖e‖² + ε²)^½`` (a boundary layer of ε px), so
``u`` is smooth and ``u̇`` exists. With ``ε → 0`` and ``ρ`` above the matched uncertainty
``‖(K0/k̂ − I)(ν_xy − c)‖``, ``e_xy`` reaches zero in finite time provided ``−K0 S_p`` is
Hurwitz: for ``S_p = I`` iff ``cos δ > 0`` — the same misalignment limit as direct MRAC.
With ε > 0 the error converges to a residual set of size ∝ ε.

**u̇ and the rates it uses.** ``u`` is a function of ``(t, θ, a_c, p_f)`` only. ``u̇`` is the
closed-form derivative along θ̇ (measured), ȧ_c (measured, Remark 4), ``ṗ_f`` (the filter, from
the measured centroid) and the reference's ``ṗ_d, p̈_d``; no image velocity.

State block: ``p_f`` (2, px).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vservo.controllers.base import (
    ControllerContext,
    FeatureInput,
    KinematicController,
    ParameterError,
    StateBlock,
    VelocityReference,
)
from vservo.controllers.gains import as_spd_matrix, as_vector
from vservo.controllers.ibvs_common import right_inverse_and_rate
from vservo.controllers.planar_camera import PlanarCameraMixin

__all__ = ["VariableStructureIBVS"]


class VariableStructureIBVS(PlanarCameraMixin, KinematicController):
    """Unit-vector VS kinematic loop with a boundary layer (module docs).

    Parameters
    ----------
    focal, beta : float
        Nominal ``fα̂`` [px] and ``β̂`` [1/(m·px)].
    phi0 : float
        Nominal camera angle [deg] about the vertical (the pre-rotation).
    placement : {"above", "below"}
        Camera ``R = R_x(π) R_z(φ)`` or ``R_z(φ)``.
    principal_point : (2,) array_like
        ``O_c`` [px].
    k_xy, k_a : float
        Linear feedback rates [1/s] for the centroid and the area.
    rho0 : float
        Constant part of the modulation function [px/s].
    rho1 : float
        Part proportional to ``‖ν_xy‖`` (relative feedforward uncertainty, dimensionless).
    epsilon : float
        Boundary layer of the unit vector [px].
    S_p : gain (2×2)
        Symmetric positive-definite VS matrix.
    tau_f : float
        Centroid filter time constant [s].
    p_f0 : (2,) array_like, optional
        Initial filter state [px]; default the measured centroid at t = 0.
    singular_tol : float
        Stop when the Hadamard ratio of ``J`` (``JJᵀ`` for n > 3) drops below this.
    """

    def __init__(
        self,
        focal,
        beta,
        phi0=0.0,
        placement: str = "above",
        principal_point=(0.0, 0.0),
        k_xy=1.0,
        k_a=2.0,
        rho0=10.0,
        rho1=1.0,
        epsilon=0.5,
        S_p=1.0,
        tau_f=0.005,
        p_f0=None,
        singular_tol: float = 1e-6,
    ) -> None:
        self.focal = focal
        self.beta = beta
        self.phi0 = phi0
        self.placement = placement
        self.principal_point = principal_point
        self.k_xy = k_xy
        self.k_a = k_a
        self.rho0 = rho0
        self.rho1 = rho1
        self.epsilon = epsilon
        self.S_p = S_p
        self.tau_f = tau_f
        self.p_f0 = p_f0
        self.singular_tol = singular_tol

    def configure(self, ctx: ControllerContext) -> None:
        self._configure_planar(ctx)
        for name in ("rho0", "rho1", "epsilon"):
            value = float(as_vector([getattr(self, name)], 1, name)[0])
            if value < 0 or (name == "epsilon" and value == 0):
                bound = "> 0" if name == "epsilon" else ">= 0"
                raise ParameterError(name, f"must be {bound}, got {value}")
            setattr(self, name + "_", value)
        self.S_p_ = as_spd_matrix(self.S_p, 2, "S_p")
        self.k_hat_ = self.beta_ * self.focal_
        self.p_f_init_ = self._filter_initial()

    def state_blocks(self) -> list[StateBlock]:
        return [StateBlock("p_f", self.p_f_init_)]

    def compute(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        fx, fy = x.tolist()
        px, py = inp.p_xy.tolist()
        a, a_dot = float(inp.a), float(inp.a_dot)
        pdx, pdy, pda = inp.p_d.tolist()
        vdx, vdy, vda = inp.p_d_dot.tolist()
        adx, ady, ada = inp.p_d_ddot.tolist()
        Ox, Oy = self.O_
        k, ka, kh = self.k_xy_, self.k_a_, self.k_hat_
        bh = self.beta_
        rf = self.rate_f_
        eps2 = self.epsilon_**2
        (s00, s01), (s10, s11) = self.S_p_.tolist()

        fxd, fyd = rf * (px - fx), rf * (py - fy)
        ex, ey = fx - pdx, fy - pdy
        exd, eyd = fxd - vdx, fyd - vdy
        nux, nuy = vdx - k * ex, vdy - k * ey
        nux_d, nuy_d = adx - k * exd, ady - k * eyd
        nua = vda - ka * (a - pda)
        nua_d = ada - ka * (a_dot - vda)
        # depth
        z_cmd = -nua * a**-1.5 / (2.0 * bh)
        z_cmd_d = -nua_d * a**-1.5 / (2.0 * bh) + 0.75 * nua * a**-2.5 * a_dot / bh
        # nominal feedforward
        g = nua / (2.0 * a)
        g_d = nua_d / (2.0 * a) - g * a_dot / a
        cx, cy = (fx - Ox) * g, (fy - Oy) * g
        cx_d, cy_d = fxd * g + (fx - Ox) * g_d, fyd * g + (fy - Oy) * g_d
        # modulation and smoothed unit vector
        nn = (nux * nux + nuy * nuy + 1.0) ** 0.5
        rho = self.rho0_ + self.rho1_ * nn
        rho_d = self.rho1_ * (nux * nux_d + nuy * nuy_d) / nn
        r = (ex * ex + ey * ey + eps2) ** 0.5
        nx, ny = ex / r, ey / r
        ede = (ex * exd + ey * eyd) / (r * r)
        nx_d, ny_d = exd / r - nx * ede, eyd / r - ny * ede
        sx, sy = s00 * nx + s01 * ny, s10 * nx + s11 * ny
        sx_d, sy_d = s00 * nx_d + s01 * ny_d, s10 * nx_d + s11 * ny_d
        u0 = (nux - cx - rho * sx) / kh
        u1 = (nuy - cy - rho * sy) / kh
        u0_d = (nux_d - cx_d - rho_d * sx - rho * sx_d) / kh
        u1_d = (nuy_d - cy_d - rho_d * sy - rho * sy_d) / kh

        v_c, v_c_dot = self._cartesian((u0, u1), (u0_d, u1_d), z_cmd, z_cmd_d, a, a_dot)
        kin = self.robot_.target_kinematics(
            inp.q, inp.v, self.data_, jacobian=True, jacobian_dot=True
        )
        u, u_dot, ratio = right_inverse_and_rate(
            kin.J, kin.J_dot, v_c, v_c_dot, t, self.singular_tol_
        )
        diagnostics = {"jacobian_ratio": ratio, "rho": rho, "e_f": np.array([fx - px, fy - py])}
        return VelocityReference(u, u_dot), np.array([fxd, fyd]), diagnostics
