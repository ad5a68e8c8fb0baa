"""A plugin feature model and a loop that consumes it, for the feature-model family's tests.

Importable as ``feature_plugins`` when ``tests/`` is on ``sys.path`` (pytest puts it there), so
a config can name ``feature_plugins:NormalizedPoints`` and ``feature_plugins:JacobianIBVS``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from vservo.controllers.base import (
    ControllerContext,
    FeatureInput,
    KinematicController,
    ParameterError,
    StateBlock,
    VelocityReference,
)
from vservo.model.features import FeatureModel, rigid_motion_map

__all__ = ["JacobianIBVS", "NormalizedPoints"]


class NormalizedPoints(FeatureModel):
    """``s = g [X_0/Z_0, Y_0/Z_0, X_1/Z_1, ...]``: normalized image coordinates times ``gain``
    (dimensionless), a feature model of a kind no built-in loop consumes."""

    kind = "normalized_points"

    def __init__(
        self, points: ArrayLike, focal: ArrayLike, principal_point: ArrayLike, gain: float = 1.0
    ) -> None:
        pts = np.asarray(points, float)
        names = tuple(f"{axis}{i}" for i in range(len(pts)) for axis in "xy")
        super().__init__(pts, names, ("1",) * len(names), focal, principal_point)
        self.gain = float(gain)

    def measure(self, P: ArrayLike) -> np.ndarray:
        P = self._imaged(P)
        return self.gain * (P[:, :2] / P[:, 2:3]).ravel()

    def point_jacobian(self, P: ArrayLike) -> np.ndarray:
        P = self._imaged(P)
        n = len(P)
        X, Y, Z = P.T
        J = np.zeros((n, 2, n, 3))
        i = np.arange(n)
        J[i, 0, i, 0] = 1.0 / Z
        J[i, 0, i, 2] = -X / Z**2
        J[i, 1, i, 1] = 1.0 / Z
        J[i, 1, i, 2] = -Y / Z**2
        return self.gain * J.reshape(2 * n, 3 * n)

    def interaction_matrix(self, P: ArrayLike) -> np.ndarray:
        return self.point_jacobian(P) @ rigid_motion_map(P)


class JacobianIBVS(KinematicController):
    """``u = J_s⁺ (ṡ_d − λ (s − s_d))`` with the true feature Jacobian ``J_s(θ)`` of the scene:
    a loop for any feature model (here its kind is ``normalized_points``); ``u̇`` from the
    modelled error rate ``J_s θ̇ − ṡ_d`` (``J̇_s`` neglected, so not exact)."""

    features = "normalized_points"
    u_dot_exact = False  # u depends on the measured s directly

    def __init__(self, gain: float = 1.0) -> None:
        self.gain = gain

    def configure(self, ctx: ControllerContext) -> None:
        if ctx.scene is None:
            raise ParameterError("features", "needs a point target")
        self.scene_, self.data_ = ctx.scene, ctx.robot.new_data()
        self.zero_ = np.zeros(ctx.n)

    def state_blocks(self) -> list[StateBlock]:
        return []

    def compute(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        J = self.scene_.measure(inp.q, self.zero_, self.data_, jacobian=True).jacobian
        J_pinv = np.linalg.pinv(J)
        u = J_pinv @ (inp.s_d_dot - self.gain * (inp.s - inp.s_d))
        # u̇ from the model ė ≈ J θ̇ − ṡ_d (no image velocity; J̇ neglected)
        u_dot = J_pinv @ (inp.s_d_ddot - self.gain * (J @ inp.v - inp.s_d_dot))
        return VelocityReference(u, u_dot), np.zeros(0), {}
