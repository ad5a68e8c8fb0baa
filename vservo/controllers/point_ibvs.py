"""Classical image-based visual servoing on image points, in joint space.

The baseline every visual-servoing user knows (Chaumette & Hutchinson, "Visual servo
control, Part I", IEEE RAM 2006), for a camera on the hand (eye-in-hand) or watching the
hand (eye-to-hand): with the features ``s = [u_0, v_0, ...]`` of N points, the interaction
matrix ``L(s, Z)`` (``ṡ = L [v_c; ω_c]``,
:meth:`vservo.model.features.ImagePoints.interaction_matrix`)
and the relative camera twist Jacobian ``T(θ)`` of the nominal arm and mounts
(:mod:`vservo.model.mounts`), the feature Jacobian is ``Ĵ_s = L̂ T(θ)`` (2N × n) and

    ν = ṡ_d − K_k (s − s_d),     u = Ĵ_s⁺ ν          (least squares, Moore-Penrose)

with ``L̂`` evaluated at

* ``"current"``: ``L(s, Ẑ)`` — the measured features;
* ``"desired"``: ``L(s_d, Ẑ)`` — the reference features;
* ``"mean"``:    ``½ (L(s, Ẑ) + L(s_d, Ẑ))`` (Malis 2004);

and the depths ``Ẑ`` either from the believed scene at the current θ (``depth: model``: the
true depths when the model is exact) or one constant for every point (``depth: 0.8``).

With the true model, ``"current"`` and ``e = s − s_d`` in the range of ``J_s``, the closed loop
``θ̇ = u`` gives ``ė = −K_k e``: every point moves on a straight image line to its goal, and
‖e‖ decays as ``exp(−K_k t)``. Away from that (other forms, wrong depths, e outside the range
of ``J_s`` for N > 3 points) it converges only locally — the textbook behaviour,
tests/test_point_ibvs.py checks both.

**u̇ without image velocity.** ``u`` depends on the measured ``s``, whose rate is not measured;
the controller uses its own model of the image velocity, ``ŝ̇ = L(s, Ẑ) T(θ) θ̇`` — the
interaction matrix at the *current* features whatever form the law uses (the image moves with
the features it has, not with the reference's; ``Ĵ_s θ̇`` of the ``desired`` form was off by
166 %), and differentiates ``u`` along
``(t, θ, s, s_d, ṡ_d)`` moving at ``(1, θ̇, ŝ̇, ṡ_d, s̈_d)`` by a forward difference (one
extra evaluation of the law; relative error ≈ 1e-7): the compute of
:class:`~vservo.controllers.feature_ibvs.FeatureIBVS`, which this loop specializes with its
interaction forms and depth options. Exact when the model is (so ``u_dot_exact = False``).
"""

from __future__ import annotations

import numpy as np

from vservo.controllers.base import ControllerContext, ParameterError, SingularJacobianError
from vservo.controllers.feature_ibvs import FeatureIBVS
from vservo.kernels import compiled as kernels
from vservo.kernels import fits

__all__ = ["INTERACTIONS", "PointIBVS"]

INTERACTIONS = ("current", "desired", "mean")


class PointIBVS(FeatureIBVS):
    """Classical point IBVS, eye-in-hand or eye-to-hand (module docs): :class:`FeatureIBVS`'s
    compute on its own law.

    Parameters
    ----------
    K_k, focal, principal_point, singular_tol
        As for :class:`FeatureIBVS` (``K_k`` 2N × 2N).
    interaction : {"current", "desired", "mean"}
        Features at which the interaction matrix is evaluated.
    depth : "model" or float
        Point depths ``Ẑ``: from the believed scene at the current θ, or one constant [m].
    """

    features = "points"

    def __init__(
        self,
        K_k=1.0,
        interaction: str = "current",
        depth="model",
        focal=None,
        principal_point=None,
        singular_tol: float = 1e-6,
    ) -> None:
        super().__init__(K_k, focal, principal_point, singular_tol)
        self.interaction = interaction
        self.depth = depth

    def configure(self, ctx: ControllerContext) -> None:
        if ctx.scene is None:
            raise ParameterError(
                "features", "PointIBVS needs an image-point target (target: {type: points})"
            )
        if self.interaction not in INTERACTIONS:
            raise ParameterError(
                "interaction", f"unknown {self.interaction!r}; valid: {', '.join(INTERACTIONS)}"
            )
        if self.depth == "model":
            self.depth_ = None
        else:
            try:
                depth = float(self.depth)
            except (TypeError, ValueError):
                depth = float("nan")
            if not (np.isfinite(depth) and depth > 0):
                raise ParameterError(
                    "depth", f"expected 'model' or a depth > 0 m, got {self.depth!r}"
                )
            self.depth_ = depth
        super().configure(ctx)  # believed intrinsics, K_k, singular_tol, the view
        # what the compiled law reads (vservo/_point_ibvs.c), when it takes the sizes
        self.kernel_fits_ = fits(joints=ctx.n, point_features=self.m_)
        self.kernel_intrinsics_ = np.array([*self.features_.focal, *self.features_.principal_point])
        self.kernel_mode_ = INTERACTIONS.index(self.interaction)
        self.K_k_c_ = np.ascontiguousarray(self.K_k_, float)
        if self.depth_ is not None:
            self.depths_ = np.full(len(self.features_.points), self.depth_)

    def _interaction_at(self, s: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """``L(s, Ẑ)``: the points back-projected at depths ``Ẑ`` through the believed
        intrinsics, ``P̂_i = Ẑ_i [(u_i − O_x)/fα_x, (v_i − O_y)/fα_y, 1]``."""
        f, c = self.features_.focal, self.features_.principal_point
        uv = s.reshape(-1, 2)
        P = np.column_stack([(uv - c) / f, np.ones(len(uv))]) * Z[:, None]
        return self.features_.interaction_matrix(P)

    def _law(self, t, q, s, s_d, s_d_dot) -> tuple[np.ndarray, np.ndarray, float]:
        """``(u, Ĵ_image, σ_max/σ_min)`` at one point of the known-rate path, ``Ĵ_image =
        L(s, Ẑ) T`` the modelled image-velocity Jacobian (``Ĵ_s`` itself in the ``current``
        form; :meth:`_image_jacobian` otherwise): :meth:`_law_reference`
        through the compiled kernel (``vservo/_point_ibvs.c``: its SVD a one-sided Jacobi one)
        when the kernels are built, the same to rounding. A state the kernel does not take (a
        depth not > 0, fewer features than joints, Ĵ_s singular within the tolerance) goes to
        the reference, which raises the stop with its reason."""
        if not self.kernel_fits_:
            return self._law_reference(t, q, s, s_d, s_d_dot)
        kin = self.view_.kinematics(q, self.zero_v_, self.data_, jacobian=True)
        Z = kin.P[:, 2] if self.depth_ is None else self.depths_
        n = len(q)
        u, J = np.empty(n), np.empty((self.m_, n))
        f64 = np.ascontiguousarray
        status, s_min, s_max = kernels.point_ibvs_law(
            self.kernel_intrinsics_, self.K_k_c_, self.kernel_mode_, f64(s, dtype=float),
            f64(s_d, dtype=float), f64(s_d_dot, dtype=float), f64(Z, dtype=float),
            f64(kin.twist, dtype=float), u, J,
        )  # fmt: skip
        if status or not s_min > self.singular_tol_ * s_max:
            return self._law_reference(t, q, s, s_d, s_d_dot)
        return u, self._image_jacobian(s, Z, kin.twist, J), s_max / s_min

    def _image_jacobian(
        self, s: np.ndarray, Z: np.ndarray, twist: np.ndarray, J_law: np.ndarray
    ) -> np.ndarray:
        """``L(s, Ẑ) T``: how the measured features move with θ̇ in the model (the law's own
        ``Ĵ_s = J_law`` when it is built from the current features)."""
        if self.interaction == "current":
            return J_law
        return self._interaction_at(s, Z) @ twist

    def _law_reference(self, t, q, s, s_d, s_d_dot) -> tuple[np.ndarray, np.ndarray, float]:
        """``(u, Ĵ_image, σ_max/σ_min)`` in numpy (LAPACK's SVD), the law of the module docs:
        the specification the compiled kernel is tested against."""
        kin = self.view_.kinematics(q, self.zero_v_, self.data_, jacobian=True)
        Z = kin.P[:, 2] if self.depth_ is None else np.full(kin.P.shape[0], self.depth_)
        if self.interaction == "current":
            L = self._interaction_at(s, Z)
        elif self.interaction == "desired":
            L = self._interaction_at(s_d, Z)
        else:
            L = 0.5 * (self._interaction_at(s, Z) + self._interaction_at(s_d, Z))
        J = L @ kin.twist
        U, sv, Vt = np.linalg.svd(J, full_matrices=False)
        if not sv[-1] > self.singular_tol_ * sv[0]:
            raise SingularJacobianError(
                f"point-feature Jacobian singular (σ_min/σ_max = {sv[-1] / sv[0]:.2e}) at "
                f"t = {t:.4f} s"
            )
        nu = s_d_dot - self.K_k_ @ (s - s_d)
        u = Vt.T @ ((U.T @ nu) / sv)
        return u, self._image_jacobian(s, Z, kin.twist, J), float(sv[0] / sv[-1])
