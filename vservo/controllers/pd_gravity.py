"""PD + gravity compensation dynamic loop (baseline).

With the cascade reference and ``σ = θ̇ − u``:

    τ = −K_D σ + ĝ(θ)

with ``ĝ`` the **nominal** robot's generalized gravity. The closed loop (nominal = plant) is
``M θ̈ + C θ̇ = −K_D σ``, i.e. ``M σ̇ + (C + K_D) σ = −(M u̇ + C u)``: σ is not driven to zero
but to ``O(‖K_D⁻¹‖ ‖M u̇ + C u‖)``, so the kinematic loop sees a bounded disturbance
``ω₁ = J* σ`` that shrinks as ``K_D`` grows. With ``V = ½ σᵀ M σ``,
``V̇ = −σᵀ K_D σ − σᵀ(M u̇ + C u)``. No feedforward, no adaptation, no state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    DynamicInput,
    StateBlock,
)
from vservo.controllers.gains import as_spd_matrix

__all__ = ["PDGravity"]


class PDGravity(DynamicController):
    """PD on the velocity error plus nominal gravity: ``τ = −K_D σ + g(θ)`` (module docs).

    Parameters
    ----------
    K_D : gain (n×n)
        Damping on σ [N·m·s/rad].
    """

    def __init__(self, K_D=20.0) -> None:
        self.K_D = K_D

    def configure(self, ctx: ControllerContext) -> None:
        self.K_D_ = as_spd_matrix(self.K_D, ctx.n, "K_D")
        self.model_ = ctx.robot.model
        self.data_ = ctx.robot.new_data()

    def state_blocks(self) -> list[StateBlock]:
        return []

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        sigma = inp.v - inp.u
        gravity = pin.computeGeneralizedGravity(self.model_, self.data_, inp.q)
        tau = gravity - self.K_D_ @ sigma
        return tau, np.zeros(0), {"sigma": sigma}
