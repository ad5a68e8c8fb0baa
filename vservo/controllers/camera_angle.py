"""The paper 3R's estimates kept on their physical set: one camera angle, positive link scales.

For the paper's 3R arm under a camera rotated by φ about its optical axis, the true kinematic
parameters (:class:`~vservo.model.kinematic_regressors.Paper3R`) are

    a⊥ = [m₂ cos φ, m₃ cos φ, m₂ sin φ, m₃ sin φ],   m_i = β fα l_i > 0
    a_z = β [l₂, l₃]

so a⊥ lies on the set 𝓜 = {[c m₂, c m₃, s m₂, s m₃] : (c, s) unit, m₂, m₃ > 0}: both links
see the same camera angle. The paper's gradient laws (32)-(33) know nothing of this. From a
prior rotated far from the truth they move â⊥ roughly along the straight line towards it,
and the two links' pairs ``(â⊥₁, â⊥₃)`` and ``(â⊥₂, â⊥₄)`` turn at different rates, or a
link scale shrinks through zero. Either way Ĵ* turns singular within 0.25 s at misalignments
beyond about ±135°. No convex set of estimates can prevent that at 180°: there
``a⊥(φ + π) = −a⊥(φ)``, so every convex set holding the prior and the truth holds â⊥ = 0.

The option (``structure: {type: camera_angle, min_fraction: f}`` of
:class:`~vservo.controllers.indirect_ibvs.IndirectAdaptiveIBVS`) therefore projects the
update onto the tangent space of 𝓜, so that the estimate turns instead of shrinking. With
coordinates ``(φ̂, m̂₂, m̂₃)`` of â⊥ (φ̂ from the leading singular vector of the 2×2 matrix
``[[â₁, â₂], [â₃, â₄]]``) the tangent space is spanned by

    t_φ = [−s m̂₂, −s m̂₃, c m̂₂, c m̂₃],   t₂ = [c, 0, s, 0],   t₃ = [0, c, 0, s]

and the update ``g = â̇⊥`` of (32) becomes its Γ⊥⁻¹-orthogonal projection (the metric of the
Lyapunov function, so the paper's gains keep their meaning)

    P g = T (Tᵀ Γ⊥⁻¹ T)⁻¹ Tᵀ Γ⊥⁻¹ g − k (â⊥ − π(â⊥)),   T = [t_φ, t₂, t₃]

where a link scale at its lower bound ``m̂_i ≤ f m_i(0)`` whose coefficient is negative loses
its column (an active set), and ``π(â⊥) = [c m̂₂, c m̂₃, s m̂₂, s m̂₃]`` is the nearest point
of 𝓜 in these coordinates: the last term (rate ``k`` [1/s], default 50) pulls a prior that is
not exactly on 𝓜 (the paper's is rounded: its 2×2 matrix has a second singular value of
1.5e-3) and integration drift back onto it.
Each depth parameter is held on the prior's side of zero, ``sign(a_z,i(0)) â_z,i ≥ f |a_z,i(0)|``
(a half-space: a convex set). ``f`` says how much smaller than the prior a link may be.

*Lyapunov.* With the storage V of (43), the option adds ``ã⊥ᵀΓ⊥⁻¹(P g − g)`` to V̇ (the
restoring term aside). 𝓜 is a cone, so â⊥ lies in its own tangent space and
``â⊥ᵀΓ⊥⁻¹(P g − g) = 0``; what is left is ``−a⊥ᵀΓ⊥⁻¹(P g − g)``. It vanishes when the truth
lies in the tangent space at â⊥, which is the case when the estimated link ratio m̂₃/m̂₂
equals the true one (or φ̂ = φ); otherwise it takes both signs
(``tests/test_camera_angle.py`` checks both). The depth bound is a projection onto a convex
set holding the truth, which only lowers V̇ (Γ_z diagonal). So the paper's proof covers a run
with this option only where the link ratio is right; elsewhere it is a heuristic, measured in
docs/sampled-data.md.
"""

from __future__ import annotations

import math

import numpy as np

from vservo.controllers.base import ParameterError

__all__ = ["CameraAngleSet", "camera_angle_coordinates"]


def camera_angle_coordinates(a_perp: np.ndarray) -> tuple[float, float, float, float]:
    """``(cos φ̂, sin φ̂, m̂₂, m̂₃)`` of ``a⊥ = [a₁, a₂, a₃, a₄]``.

    ``(cos φ̂, sin φ̂)`` is the leading left singular vector of ``A = [[a₁, a₂], [a₃, a₄]]``
    (the eigenvector of ``AAᵀ`` of the larger eigenvalue, in closed form), signed so that
    ``m̂₂ + m̂₃ ≥ 0``; ``m̂_i`` are the columns of A along it. On 𝓜 these are exact.
    """
    a1, a2, a3, a4 = (float(v) for v in a_perp)
    p, q, r = a1 * a1 + a2 * a2, a3 * a3 + a4 * a4, a1 * a3 + a2 * a4  # AAᵀ = [[p, r], [r, q]]
    half = 0.5 * math.atan2(2.0 * r, p - q)
    c, s = math.cos(half), math.sin(half)
    m2, m3 = c * a1 + s * a3, c * a2 + s * a4
    if m2 + m3 < 0.0:
        c, s, m2, m3 = -c, -s, -m2, -m3
    return c, s, m2, m3


class CameraAngleSet:
    """The projection of the module docs for one loop's prior and gains.

    Parameters
    ----------
    a_perp0 : (4,) array
        The prior ``â⊥(0)``; its link scales set the lower bounds.
    a_z0 : (2,) array
        The prior ``â_z(0)``; no component may be 0 (its sign is the side held).
    gamma_perp : (4, 4) array
        Γ⊥ (the projection's metric is Γ⊥⁻¹).
    min_fraction : float
        ``f`` in (0, 1]: the smallest link scale, and the smallest depth parameter, as a
        fraction of the prior's.
    restoring_rate : float
        ``k`` [1/s] ≥ 0 of the pull back onto 𝓜.
    """

    def __init__(
        self,
        a_perp0: np.ndarray,
        a_z0: np.ndarray,
        gamma_perp: np.ndarray,
        min_fraction: float = 0.5,
        restoring_rate: float = 50.0,
    ) -> None:
        f, k = float(min_fraction), float(restoring_rate)
        if not 0.0 < f <= 1.0:
            raise ParameterError("structure", f"min_fraction must be in (0, 1], got {f}")
        if not (math.isfinite(k) and k >= 0.0):
            raise ParameterError("structure", f"restoring_rate must be >= 0 1/s, got {k}")
        _, _, m2, m3 = camera_angle_coordinates(a_perp0)
        if not (m2 > 0.0 and m3 > 0.0):
            raise ParameterError(
                "structure",
                "camera_angle needs a prior a_perp0 with both link scales positive "
                f"(a_perp0 = [m2 cos φ, m3 cos φ, m2 sin φ, m3 sin φ]); got m2 = {m2:.3g}, "
                f"m3 = {m3:.3g}",
            )
        a_z0 = np.asarray(a_z0, float)
        if np.any(a_z0 == 0.0):
            raise ParameterError("structure", f"camera_angle needs a_z0 without zeros, got {a_z0}")
        self.min_fraction = f
        self.restoring_rate = k
        self.scale_bounds = (f * m2, f * m3)
        self.z_sign = np.sign(a_z0)
        self.z_bounds = f * np.abs(a_z0)
        self.gamma_inv = np.linalg.inv(np.asarray(gamma_perp, float))

    def kernel_parameters(self) -> list[float]:
        """The 23 numbers the compiled kernel reads (``camera_angle_project`` in
        ``vservo/_kernels.c``): the two scale bounds, the depth signs and bounds, the restoring
        rate and Γ⊥⁻¹ row by row."""
        return [
            *self.scale_bounds,
            *self.z_sign.tolist(),
            *self.z_bounds.tolist(),
            self.restoring_rate,
            *self.gamma_inv.ravel().tolist(),
        ]

    def project_perp(self, a: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, float]:
        """``(P g, φ̂ [rad])``: the update of ``â⊥`` on 𝓜's tangent space (module docs)."""
        c, s, m2, m3 = camera_angle_coordinates(a)
        T = np.array([[-s * m2, c, 0.0], [-s * m3, 0.0, c], [c * m2, s, 0.0], [c * m3, 0.0, s]])
        W = self.gamma_inv
        keep = [0, 1, 2]
        for _ in range(3):  # active set: drop a scale pushed below its bound, solve again
            Tk = T[:, keep]
            coef = np.linalg.solve(Tk.T @ W @ Tk, Tk.T @ (W @ g))
            drop = [
                col
                for col, value in zip(keep, coef, strict=True)
                if col > 0 and value < 0.0 and (m2, m3)[col - 1] <= self.scale_bounds[col - 1]
            ]
            if not drop:
                break
            keep = [col for col in keep if col not in drop]
        on_set = np.array([c * m2, c * m3, s * m2, s * m3])
        return Tk @ coef - self.restoring_rate * (a - on_set), math.atan2(s, c)

    def project_z(self, a_z: np.ndarray, g_z: np.ndarray) -> np.ndarray:
        """The update of ``â_z`` with each component held on the prior's side of its bound."""
        blocked = (self.z_sign * a_z <= self.z_bounds) & (self.z_sign * g_z < 0.0)
        return np.where(blocked, 0.0, g_z)
