"""Computed-torque dynamic loop with the nominal model (baseline; docs/math.md §5).

With the cascade reference ``θ̇_r = u``, ``θ̈_r = u̇`` and ``σ = θ̇ − u``:

    τ = M̂(θ) (u̇ − K_v σ) + Ĉ(θ, θ̇) θ̇ + ĝ(θ)

evaluated in one call of Pinocchio's recursive Newton-Euler algorithm on the **nominal** robot
(``rnea(q, θ̇, u̇ − K_v σ)``). When the nominal model equals the plant, ``θ̈ = u̇ − K_v σ``, i.e.

    σ̇ = −K_v σ     exactly,

so σ decays exponentially and the cascade reduces to the kinematic loop with an exponentially
vanishing ``ω₁ = J* σ``: this isolates the kinematic loop. With a wrong nominal model the
residual ``M̃ (u̇ − K_v σ) + C̃ θ̇ + g̃`` enters as a disturbance (no adaptation, no state).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vservo.controllers._dynamic import NominalDynamics
from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    DynamicInput,
    StateBlock,
)
from vservo.controllers.gains import as_spd_matrix

__all__ = ["ComputedTorque"]


class ComputedTorque(DynamicController):
    """Computed torque ``τ = M(u̇ − K_v σ) + C θ̇ + g`` with the nominal model (module docs).

    Parameters
    ----------
    K_v : gain (n×n)
        Velocity-error gain [1/s]: with nominal = plant, ``σ̇ = −K_v σ``.
    """

    def __init__(self, K_v=10.0) -> None:
        self.K_v = K_v

    def configure(self, ctx: ControllerContext) -> None:
        self.K_v_ = as_spd_matrix(self.K_v, ctx.n, "K_v")
        self.dynamics_ = NominalDynamics(ctx.robot)

    def state_blocks(self) -> list[StateBlock]:
        return []

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        sigma = inp.v - inp.u
        tau = self.dynamics_.inverse(inp.q, inp.v, inp.u_dot - self.K_v_ @ sigma)
        return tau, np.zeros(0), {"sigma": sigma}
