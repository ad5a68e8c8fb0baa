"""Classical image-based visual servoing on any feature model of a point target, in joint space.

ViSP's ``vpServo`` idea for vservo's feature models (:mod:`vservo.model.features`): whatever the
features ``s`` (m,) of the target's camera-frame points ``P`` — image points, image moments
(:mod:`vservo.model.moments`), a plugin's — the model gives their interaction matrix ``L(P)``
(``ṡ = L [v_c; ω_c]``) and the mounts the relative camera twist Jacobian ``T(θ)``
(:mod:`vservo.model.mounts`), so the feature Jacobian is ``Ĵ_s = L(P̂) T(θ)`` (m × n) and

    ν = ṡ_d − K_k e(s, s_d),     u = Ĵ_s⁺ ν          (least squares, Moore-Penrose)

with ``e`` the model's error (:meth:`~vservo.model.features.FeatureModel.error`: ``s − s_d``, an
angle taken modulo its period) and ``P̂`` the target's points in the camera frame of the
believed scene at the current θ (the nominal robot's mounts, the believed intrinsics): the true
depths when the model is exact. With the true model and ``e`` in the range of ``J_s``, the loop
``θ̇ = u`` gives ``ė = −K_k e``.

**u̇ without image velocity.** ``u`` depends on the measured ``s``, whose rate is not measured;
the loop models it as ``ŝ̇ = Ĵ_s θ̇`` (the interaction matrix at the current points: the image
moves with the features it has) and differentiates ``u`` along ``(t, θ, s, s_d, ṡ_d)`` moving at
``(1, θ̇, ŝ̇, ṡ_d, s̈_d)`` by a forward difference (one extra evaluation of the law, relative
error ≈ 1e-7). It is the rate of ``u`` along the true motion when the model is exact (so
``u_dot_exact = False``); :class:`~vservo.controllers.point_ibvs.PointIBVS` differentiates its
own law the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vservo.controllers.base import (
    ControllerContext,
    FeatureInput,
    KinematicController,
    ParameterError,
    SingularJacobianError,
    StateBlock,
    VelocityReference,
)
from vservo.controllers.gains import as_spd_matrix

__all__ = ["FeatureIBVS"]

_H = 1e-7  # step [s] of the u̇ forward difference (error ≈ h|ü| + ε|u|/h: 1e-7 relative)


class FeatureIBVS(KinematicController):
    """Classical IBVS on any point-target feature model (module docs).

    Parameters
    ----------
    K_k : gain (m × m)
        Feature gain [1/s] (a number: ``K_k I``).
    focal, principal_point : (2,) array_like, optional
        Believed intrinsics ``[fα_x, fα_y]``, ``O`` [px]; default the scene's (calibrated).
    singular_tol : float
        Stop the run when ``σ_min / σ_max`` of ``Ĵ_s`` drops below this.
    """

    features = "any"
    """Any point-target feature model: the loop reads the model's own interaction matrix."""
    u_dot_exact = False
    """u depends on the measured features; its u̇ uses the modelled image velocity Ĵ_s θ̇."""

    def __init__(
        self, K_k=1.0, focal=None, principal_point=None, singular_tol: float = 1e-6
    ) -> None:
        self.K_k = K_k
        self.focal = focal
        self.principal_point = principal_point
        self.singular_tol = singular_tol

    def configure(self, ctx: ControllerContext) -> None:
        scene = ctx.scene
        if scene is None:
            raise ParameterError(
                "features",
                f"{type(self).__name__} needs a point target (target: {{type: points}}) whose "
                "feature model gives its interaction matrix",
            )
        truth = scene.features
        focal = truth.focal if self.focal is None else self.focal
        centre = truth.principal_point if self.principal_point is None else self.principal_point
        try:
            self.features_ = truth.with_intrinsics(focal, centre)
        except ValueError as exc:  # a CameraError names the intrinsic
            raise ParameterError(getattr(exc, "key", None) or "focal", str(exc)) from None
        self.m_ = truth.size
        self.K_k_ = as_spd_matrix(self.K_k, self.m_, "K_k")
        tol = float(self.singular_tol)
        if not 0.0 <= tol < 1.0:
            raise ParameterError("singular_tol", f"must be in [0, 1), got {tol}")
        self.singular_tol_ = tol
        self.view_ = scene.view
        self.data_ = ctx.robot.new_data()
        self.zero_v_ = np.zeros(ctx.n)

    def state_blocks(self) -> list[StateBlock]:
        return []

    def _law(self, t, q, s, s_d, s_d_dot) -> tuple[np.ndarray, np.ndarray, float]:
        """``(u, Ĵ_s, σ_max/σ_min)`` at one point of the known-rate path (module docs)."""
        kin = self.view_.kinematics(q, self.zero_v_, self.data_, jacobian=True)
        J = self.features_.interaction_matrix(kin.P) @ kin.twist
        U, sv, Vt = np.linalg.svd(J, full_matrices=False)
        if not sv[-1] > self.singular_tol_ * sv[0]:
            raise SingularJacobianError(
                f"feature Jacobian singular (σ_min/σ_max = {sv[-1] / sv[0]:.2e}) at t = {t:.4f} s"
            )
        nu = s_d_dot - self.K_k_ @ self.features_.error(s, s_d)
        u = Vt.T @ ((U.T @ nu) / sv)
        return u, J, float(sv[0] / sv[-1])

    def compute(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        q, v = inp.q, inp.v
        u, J_image, cond = self._law(t, q, inp.s, inp.s_d, inp.s_d_dot)
        s_dot = J_image @ v  # the model's image velocity (ṡ is not measured)
        h = _H
        s_d = inp.s_d + h * inp.s_d_dot + 0.5 * h * h * inp.s_d_ddot
        s_d_dot = inp.s_d_dot + h * inp.s_d_ddot
        u_ahead = self._law(t + h, q + h * v, inp.s + h * s_dot, s_d, s_d_dot)[0]
        u_dot = (u_ahead - u) / h
        return VelocityReference(u, u_dot), np.zeros(0), {"jacobian_cond": cond}
