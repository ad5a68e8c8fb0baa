"""VS-MRAC dynamic loop: parameter relays instead of integral adaptation (Hsu & Costa; §5).

With the cascade reference ``θ̇_r = u``, ``θ̈_r = u̇`` and ``σ = θ̇ − u``, the Slotine-Li
adaptive law ``â̇ = −Γ Y_dᵀ σ`` is replaced by a relay on each parameter:

    s = Y_d(θ, θ̇, u, u̇)ᵀ σ
    â_j = −ā_j sgn(s_j)      (simulated as  â_j = −ā_j tanh(s_j / ε))
    τ = Y_d â − K_D σ

with relay amplitudes ``ā_j > |a_d,j|`` (upper bounds on the true parameters' magnitudes).
Closed loop: ``M σ̇ + (C + K_D) σ = Y_d (â − a_d)``; with ``V = ½ σᵀ M σ`` and ``Ṁ − 2C`` skew,

    V̇ = −σᵀ K_D σ + Σ_j s_j (â_j − a_d,j)
      = −σᵀ K_D σ − Σ_j (ā_j s_j tanh(s_j/ε) + a_d,j s_j)
      ≤ −σᵀ K_D σ − Σ_j (ā_j − |a_d,j|) |s_j| + 0.279 ε Σ_j ā_j

(using ``|s| − s tanh(s/ε) ≤ ε max_x x(1 − tanh x) ≈ 0.2785 ε``),

so the loop is output strictly passive up to an O(ε) term (exactly so for the sign relay),
as the cascade theorem needs. There is no controller state: ``â`` is an algebraic function of
``(θ, θ̇, u, u̇)``, recorded as the diagnostic ``a_relay``.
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
from vservo.controllers.gains import as_spd_matrix

__all__ = ["VSRelayAdaptive"]


class VSRelayAdaptive(DynamicController):
    """Variable-structure MRAC torque control: smoothed parameter relays (module docs).

    ``â_j = −ā_j tanh((Y_dᵀσ)_j / ε)``, ``τ = Y_d â − K_D σ``.

    Parameters
    ----------
    a_bar : float or array_like
        Relay amplitudes ``ā_j > |a_d,j|`` (a scalar applies to every parameter), in the units
        of the regressor's parameters.
    regressor : str or dict
        ``"full"``, ``"base"`` or ``"paper_3r"`` (see :mod:`vservo.model.dynamic_regressors`).
    K_D : gain (n×n)
        Damping on σ [N·m·s/rad].
    epsilon : float
        Smoothing width ``ε > 0`` of the relays, in the units of ``Y_dᵀσ`` (N·m·rad/s per unit
        parameter); ``ε → 0`` recovers the sign relay.
    """

    def __init__(self, a_bar, regressor: str | dict = "base", K_D=2.0, epsilon=0.01) -> None:
        self.a_bar = a_bar
        self.regressor = regressor
        self.K_D = K_D
        self.epsilon = epsilon

    def configure(self, ctx: ControllerContext) -> None:
        self.regressor_ = build_regressor(self.regressor, ctx)
        d = self.regressor_.n_params
        self.a_bar_ = positive_vector(self.a_bar, d, "a_bar", strict=True)
        self.K_D_ = as_spd_matrix(self.K_D, ctx.n, "K_D")
        self.inv_epsilon_ = 1.0 / float(positive_vector(self.epsilon, 1, "epsilon", True)[0])

    def state_blocks(self) -> list[StateBlock]:
        return []

    def relay_parameters(self, Y: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """``â = −ā ∘ tanh(Yᵀσ / ε)`` for a regressor value ``Y`` (n×d) and ``σ`` (n,)."""
        return -self.a_bar_ * np.tanh((sigma @ Y) * self.inv_epsilon_)

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        sigma = inp.v - inp.u
        Y = self.regressor_.regressor(inp.q, inp.v, inp.u, inp.u_dot)
        a_hat = self.relay_parameters(Y, sigma)
        tau = Y @ a_hat - self.K_D_ @ sigma
        return tau, np.zeros(0), {"sigma": sigma, "a_relay": a_hat}
