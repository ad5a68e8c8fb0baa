"""Variable-structure (sliding-mode) dynamic loop with a boundary layer (Remark 1, docs/math.md §5).

With the cascade reference ``θ̇_r = u``, ``θ̈_r = u̇`` and ``σ = θ̇ − u``:

    τ = Y_d(θ, θ̇, u, u̇) â₀ − K_D σ − ρ ∘ sat(σ / ε)
    ρ_i = Σ_j |Y_d,ij| Δ_j + η

where ``â₀`` is a fixed nominal parameter vector, ``Δ_j ≥ |â₀,j − a_d,j|`` element-wise bounds
on its error, ``η > 0`` a margin, ``ε > 0`` the boundary-layer width [rad/s] and
``sat(s) = clip(s, −1, 1)`` element-wise. There is no adaptation and no controller state.

Closed loop: ``M σ̇ + (C + K_D) σ = Y_d ã − ρ ∘ sat(σ/ε)`` with ``ã = â₀ − a_d``, so
``|(Y_d ã)_i| ≤ ρ_i − η``. With ``V = ½ σᵀ M σ`` and ``Ṁ − 2C`` skew,

    V̇ = −σᵀ K_D σ + σᵀ Y_d ã − Σ_i ρ_i σ_i sat(σ_i/ε)
      ≤ −σᵀ K_D σ − η Σ_i |σ_i|          outside the layer (all |σ_i| ≥ ε),

so σ reaches the layer ``|σ_i| ≤ ε`` in finite time and stays in an O(ε) neighbourhood; the map
from the disturbance ``ω₂`` to σ is output strictly passive (σᵀ ω₂ ≥ σᵀ K_D σ up to the layer),
which is what the cascade theorem needs. Inside the layer the law is a high-gain linear
feedback ``ρ_i/ε`` (no chattering; a sign function would be the ε → 0 limit).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vservo.controllers._dynamic import build_regressor, positive_vector
from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    DynamicInput,
    StateBlock,
)
from vservo.controllers.gains import as_spd_matrix, as_vector

__all__ = ["SlidingMode"]


class SlidingMode(DynamicController):
    """Sliding-mode torque control with element-wise parameter-error bounds and a boundary layer.

    ``τ = Y_d â₀ − K_D σ − ρ ∘ sat(σ/ε)``, ``ρ_i = Σ_j |Y_d,ij| Δ_j + η`` (module docs).

    Parameters
    ----------
    a_d0 : array_like
        Nominal (fixed) dynamic parameters ``â₀`` (length of the regressor's parameters).
    regressor : str or dict
        ``"full"``, ``"base"`` or ``"paper_3r"`` (see :mod:`vservo.model.dynamic_regressors`).
    K_D : gain (n×n)
        Linear damping on σ [N·m·s/rad].
    delta : float or array_like, optional
        Bounds ``Δ_j ≥ |â₀,j − a_d,j|`` (a scalar applies to every parameter). Default
        ``0.5 |â₀|``: each nominal parameter within ±50 % of the truth.
    eta : float
        Margin ``η > 0`` added to every ρ_i [N·m].
    epsilon : float or array_like
        Boundary-layer width ``ε > 0`` [rad/s] (per joint or one for all).

    Notes
    -----
    Recorded diagnostics: ``sigma`` (σ) and ``switching_gain`` (ρ, N·m).
    """

    def __init__(
        self, a_d0, regressor: str | dict = "base", K_D=2.0, delta=None, eta=0.1, epsilon=0.05
    ) -> None:
        self.a_d0 = a_d0
        self.regressor = regressor
        self.K_D = K_D
        self.delta = delta
        self.eta = eta
        self.epsilon = epsilon

    def configure(self, ctx: ControllerContext) -> None:
        self.regressor_ = build_regressor(self.regressor, ctx)
        d = self.regressor_.n_params
        self.a_d0_ = as_vector(self.a_d0, d, "a_d0")
        self.K_D_ = as_spd_matrix(self.K_D, ctx.n, "K_D")
        self.delta_ = (
            0.5 * np.abs(self.a_d0_)
            if self.delta is None
            else positive_vector(self.delta, d, "delta")
        )
        eta = positive_vector(self.eta, 1, "eta", strict=True)
        self.eta_ = float(eta[0])
        self.inv_epsilon_ = 1.0 / positive_vector(self.epsilon, ctx.n, "epsilon", strict=True)

    def state_blocks(self) -> list[StateBlock]:
        return []

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        sigma = inp.v - inp.u
        Y = self.regressor_.regressor(inp.q, inp.v, inp.u, inp.u_dot)
        rho = np.abs(Y) @ self.delta_ + self.eta_
        switching = rho * np.clip(sigma * self.inv_epsilon_, -1.0, 1.0)
        tau = Y @ self.a_d0_ - self.K_D_ @ sigma - switching
        return tau, np.zeros(0), {"sigma": sigma, "switching_gain": rho}
