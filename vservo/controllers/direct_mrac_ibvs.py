"""Direct model-reference adaptive IBVS (Leite & Lizarralde family; docs/math.md §5).

Known kinematics ``J(θ)``, a camera whose optical axis is the base ``±z`` axis with unknown
angle φ, focal ``fα`` and depth constant β; nominal values φ0, ``fα̂``, ``β̂`` only set the
pre-rotation and the initial estimates. The loop commands a Cartesian velocity through
``u = J⁺ v_c`` (:mod:`vservo.controllers.planar_camera`), which makes the image dynamics

    ȧ_c  = −2 β a_c^{3/2} ż
    ṗ_xy = K0 ū − β a_c^½ (p_xy − O_c) ż,     K0 = β fα R_2(∓δ),  δ = φ − φ0.

**Depth (scalar MRAC).** ``ν_a = ȧ_d − k_a e_a``, ``ż = −ϑ̂_a ν_a / (2 a_c^{3/2})`` so that
``ė_a = −k_a e_a + β ϑ̃_a ν_a`` (``ϑ*_a = 1/β``), ``ϑ̂̇_a = −γ_a e_a ν_a``.

**Centroid (MIMO MRAC with SDU factorization, Costa-Hsu-Imai-Kokotović 2003).** With the depth
law, ``ṗ_xy = K0 ū + β c``, ``c = (p − O_c) ϑ̂_a ν_a / (2 a_c)``. The matching control is
``ū* = K0⁻¹(ν_xy − β c)``, ``ν_xy = ṗ_xyd − k_xy e_xy``. Factor ``K0 = S U`` with ``S``
symmetric and ``U = [[1, u12], [0, 1]]``: for ``K0 = k R_2(δ)``, ``u12 = −2 tan δ`` and
``S = k [[cos δ, sin δ], [sin δ, (1 + sin² δ)/cos δ]]``, positive definite iff ``cos δ > 0``.
The triangular control

    ω2 = [ν_xy; c] (4),          ū2 = ϑ̂2ᵀ ω2
    ω1 = [ν_xy; c; ū2] (5),      ū1 = ϑ̂1ᵀ ω1
    ϑ̂̇_i = −Γ_i e_i ω_i           (e = e_xy)

gives ``ė_xy = −k_xy e_xy + S [ϑ̃1ᵀω1; ϑ̃2ᵀω2]`` and, with
``V = ½ e_xyᵀ S⁻¹ e_xy + ½ Σ ϑ̃_iᵀΓ_i⁻¹ϑ̃_i + β/(2γ_a) ϑ̃_a² + ½ e_a²``,
``V̇ = −k_xy e_xyᵀ S⁻¹ e_xy − k_a e_a² ≤ 0`` — valid only while ``S ≻ 0``, i.e.
``|φ − φ0| < 90°``: the misalignment limit that the indirect scheme removes. The vector
``(ϑ1, ϑ2, ϑ_a)`` has 5 + 4 + 1 entries (overparameterized).

**Filtered centroid, for u̇.** The control signals use the filtered centroid ``p_f``
(``ṗ_f = (p_xy − p_f)/τ_f``) in place of ``p_xy`` (in ``ν_xy`` and ``c``), so ``u`` depends on
``(t, θ, a_c, p_f, ϑ̂)`` only, and

    u̇ = J⁺(v̇_c − J̇ u)  (+ pseudo-inverse terms for n > 3)

is computed in closed form from θ̇, ȧ_c (measured), ṗ_f, ϑ̂̇ (this controller) and the
reference's derivatives — no image velocity. The adaptation uses the measured ``e_xy``. For
``τ_f → 0`` this is the design above; ``τ_f`` a few ms costs nothing visible.

State blocks: ``p_f`` (2, px), ``theta1`` (5), ``theta2`` (4), ``theta_a`` (1).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from vservo.controllers.base import (
    ControllerContext,
    FeatureInput,
    KinematicController,
    ParameterError,
    StateBlock,
    StateLayout,
    VelocityReference,
)
from vservo.controllers.gains import as_spd_matrix, as_vector
from vservo.controllers.ibvs_common import (
    kernel_feature_inputs,
    right_inverse_and_rate,
    singular_model_error,
)
from vservo.controllers.planar_camera import PlanarCameraMixin, planar_gain
from vservo.kernels import compiled as kernels
from vservo.kernels import fits

__all__ = ["DirectMRACIBVS", "mrac_true_parameters"]


def mrac_true_parameters(K0: np.ndarray, beta: float) -> dict[str, np.ndarray]:
    """Matching parameters ``ϑ1*, ϑ2*, ϑ_a*`` for a planar gain ``K0`` and β (module docs)."""
    (k11, k12), (k21, _k22) = K0.tolist()
    u12 = (k12 - k21) / k11
    K0inv = np.linalg.inv(K0)
    row1 = K0inv[0] + u12 * K0inv[1]
    return {
        "theta1": np.concatenate([row1, -beta * row1, [-u12]]),
        "theta2": np.concatenate([K0inv[1], -beta * K0inv[1]]),
        "theta_a": np.array([1.0 / beta]),
    }


class DirectMRACIBVS(PlanarCameraMixin, KinematicController):
    """Direct MRAC kinematic loop: SDU-factorized planar MRAC + scalar depth MRAC (module docs).

    Parameters
    ----------
    focal : float
        Nominal ``fα̂`` [px] (sets the initial estimates).
    beta : float
        Nominal ``β̂`` [1/(m·px)] (sets the initial estimates).
    phi0 : float
        Nominal camera angle φ0 [deg] about the vertical (the pre-rotation). The scheme
        converges for ``|φ − φ0| < 90°`` only.
    placement : {"above", "below"}
        Camera ``R = R_x(π) R_z(φ)`` (above the arm, looking down) or ``R_z(φ)``.
    principal_point : (2,) array_like
        ``O_c`` [px] (assumed known).
    k_xy, k_a : float
        Reference-model rates for the centroid and the area [1/s].
    gamma1, gamma2 : gain (5×5, 4×4)
        Adaptation gains Γ1, Γ2 of the triangular control. The defaults suit image errors of
        tens of px and ``fα β`` ≈ 60 (the paper's camera); the last entry of Γ1 weighs
        ``ū2`` (≈ 1), the others signals of tens of px/s.
    gamma_a : float
        Depth adaptation gain γ_a.
    tau_f : float
        Time constant of the centroid filter [s].
    theta1_0, theta2_0, theta_a0 : array_like, optional
        Initial estimates; default the matching values of the nominal camera (δ = 0):
        ``ϑ2 = [0, 1/k̂, 0, −β̂/k̂]``, ``ϑ1 = [1/k̂, 0, −β̂/k̂, 0, 0]``, ``ϑ_a = 1/β̂``, ``k̂ = β̂ fα̂``.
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
        k_xy=2.0,
        k_a=2.0,
        gamma1=(1e-4, 1e-4, 1e-4, 1e-4, 1e-2),
        gamma2=1e-4,
        gamma_a=0.05,
        tau_f=0.005,
        theta1_0=None,
        theta2_0=None,
        theta_a0=None,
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
        self.gamma1 = gamma1
        self.gamma2 = gamma2
        self.gamma_a = gamma_a
        self.tau_f = tau_f
        self.theta1_0 = theta1_0
        self.theta2_0 = theta2_0
        self.theta_a0 = theta_a0
        self.p_f0 = p_f0
        self.singular_tol = singular_tol

    def configure(self, ctx: ControllerContext) -> None:
        self._configure_planar(ctx)
        self.gamma1_ = as_spd_matrix(self.gamma1, 5, "gamma1")
        self.gamma2_ = as_spd_matrix(self.gamma2, 4, "gamma2")
        g_a = float(as_vector([self.gamma_a], 1, "gamma_a")[0])
        if g_a <= 0:
            raise ParameterError("gamma_a", f"must be > 0, got {g_a}")
        self.gamma_a_ = g_a
        nominal = mrac_true_parameters(self.beta_ * self.focal_ * np.eye(2), self.beta_)
        self.theta1_0_ = (
            nominal["theta1"] if self.theta1_0 is None else as_vector(self.theta1_0, 5, "theta1_0")
        )
        self.theta2_0_ = (
            nominal["theta2"] if self.theta2_0 is None else as_vector(self.theta2_0, 4, "theta2_0")
        )
        self.theta_a0_ = (
            nominal["theta_a"]
            if self.theta_a0 is None
            else as_vector(np.atleast_1d(self.theta_a0), 1, "theta_a0")
        )
        self.p_f_init_ = self._filter_initial()
        self.layout_ = StateLayout.of(self.state_blocks())
        self.kernel_par_ = np.array(
            [*self.O_, self.k_xy_, self.k_a_, self.rate_f_, self.gamma_a_, *self.P_.ravel(),
             self.s_z_, self.singular_tol_]
        )  # fmt: skip
        self.kernel_fits_ = ctx.n >= 3 and fits(joints=ctx.n)  # else the reference runs
        self.kernel_gains_ = (
            np.ascontiguousarray(self.gamma1_, dtype=float),
            np.ascontiguousarray(self.gamma2_, dtype=float),
        )

    def state_blocks(self) -> list[StateBlock]:
        return [
            StateBlock("p_f", self.p_f_init_),
            StateBlock("theta1", self.theta1_0_),
            StateBlock("theta2", self.theta2_0_),
            StateBlock("theta_a", self.theta_a0_),
        ]

    def true_state(self, plant, camera, beta) -> dict[str, np.ndarray]:
        """Matching parameters for the true camera (none if it is not a planar camera)."""
        try:
            K0 = planar_gain(camera, beta, self.phi0_, self.placement)
        except ValueError as exc:
            warnings.warn(f"direct_mrac_ibvs: {exc}", stacklevel=2)
            return {}
        if K0[0, 0] <= 0.0:  # cos δ ≤ 0: no SDU factorization with S > 0
            return {}
        return mrac_true_parameters(K0, beta)

    def compute(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        """The loop at ``(t, x, inp)``: the compiled kernel when it is built and takes the arm
        (3 to 64 joints; the same equations as :meth:`compute_reference`, held to it to 1e-9),
        else the reference."""
        if not self.kernel_fits_:
            return self.compute_reference(t, x, inp)
        kin = self.robot_.target_kinematics(
            inp.q, inp.v, self.data_, jacobian=True, jacobian_dot=True
        )
        n = self.n_
        out = np.empty(2 * n + 14)
        f64 = np.ascontiguousarray
        singular, ratio = kernels.mrac_ibvs(
            f64(x, dtype=float),
            f64(kin.J, dtype=float),
            f64(kin.J_dot, dtype=float),
            *kernel_feature_inputs(inp),
            self.kernel_par_,
            *self.kernel_gains_,
            out,
            n,
        )
        if singular:
            raise singular_model_error(t, ratio, self.singular_tol_)
        diagnostics = {"jacobian_ratio": ratio, "e_f": out[2 * n + 12 :]}
        return VelocityReference(out[:n], out[n : 2 * n]), out[2 * n : 2 * n + 12], diagnostics

    def compute_reference(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        """The loop's equations (module docs) in numpy, as written there: the kernel's
        specification (and the loop when the kernels are not built)."""
        p_f, th1, th2, theta_a = self.layout_.split(x)
        th_a = float(theta_a[0])
        a, a_dot = float(inp.a), float(inp.a_dot)
        p_d, p_d_dot, p_d_ddot = inp.p_d, inp.p_d_dot, inp.p_d_ddot
        O_c = np.asarray(self.O_)
        k_xy, k_a = self.k_xy_, self.k_a_

        # the filtered centroid ṗ_f = (p_xy − p_f)/τ_f and the reference models on it
        p_f_dot = self.rate_f_ * (inp.p_xy - p_f)
        nu_xy = p_d_dot[:2] - k_xy * (p_f - p_d[:2])
        nu_xy_dot = p_d_ddot[:2] - k_xy * (p_f_dot - p_d_dot[:2])
        e_a = a - p_d[2]
        nu_a = p_d_dot[2] - k_a * e_a
        nu_a_dot = p_d_ddot[2] - k_a * (a_dot - p_d_dot[2])

        # depth law ż = −ϑ̂_a ν_a / (2 a^{3/2}); coupling c = (p_f − O_c) ϑ̂_a ν_a / (2 a)
        g = th_a * nu_a / (2.0 * a)
        c = (p_f - O_c) * g
        z = -th_a * nu_a * a**-1.5 / 2.0
        # triangular control: ω2 = [ν_xy; c], ū2 = ϑ̂2ᵀω2; ω1 = [ω2; ū2], ū1 = ϑ̂1ᵀω1
        w2 = np.concatenate([nu_xy, c])
        u2 = float(th2 @ w2)
        w1 = np.append(w2, u2)
        u1 = float(th1 @ w1)

        # adaptation on the measured e_xy: ϑ̂̇_i = −Γ_i e_i ω_i, ϑ̂̇_a = −γ_a e_a ν_a
        e_xy = inp.p_xy - p_d[:2]
        th1_dot = -e_xy[0] * (self.gamma1_ @ w1)
        th2_dot = -e_xy[1] * (self.gamma2_ @ w2)
        th_a_dot = -self.gamma_a_ * e_a * nu_a
        x_dot = np.concatenate([p_f_dot, th1_dot, th2_dot, [th_a_dot]])

        # the control signals' rates, all known (no image velocity)
        g_dot = (th_a_dot * nu_a + th_a * nu_a_dot) / (2.0 * a) - g * a_dot / a
        c_dot = p_f_dot * g + (p_f - O_c) * g_dot
        w2_dot = np.concatenate([nu_xy_dot, c_dot])
        u2_dot = float(th2_dot @ w2 + th2 @ w2_dot)
        w1_dot = np.append(w2_dot, u2_dot)
        u1_dot = float(th1_dot @ w1 + th1 @ w1_dot)
        z_dot = (
            -(th_a_dot * nu_a + th_a * nu_a_dot) * a**-1.5 / 2.0
            + 0.75 * th_a * nu_a * a**-2.5 * a_dot
        )

        # the Cartesian command and u = J⁺ v_c, u̇ = J⁺(v̇_c − J̇ u) (+ pseudo-inverse terms)
        v_c, v_c_dot = self._cartesian((u1, u2), (u1_dot, u2_dot), z, z_dot, a, a_dot)
        kin = self.robot_.target_kinematics(
            inp.q, inp.v, self.data_, jacobian=True, jacobian_dot=True
        )
        u, u_dot, ratio = right_inverse_and_rate(
            kin.J, kin.J_dot, v_c, v_c_dot, t, self.singular_tol_
        )
        diagnostics = {"jacobian_ratio": ratio, "e_f": p_f - inp.p_xy}
        return VelocityReference(u, u_dot), x_dot, diagnostics
