"""Classical (calibrated) IBVS: the feature Jacobian from a believed camera and the nominal arm.

The baseline most users know (ViSP-style choice of interaction matrix). The controller believes a
camera ``Ĉ`` (focal ``fα̂``, principal point ``Ô_c``, rotation ``R̂``, position, ``β̂``) — the
true one, or a misaligned one — and uses the nominal robot's target Jacobian ``J(θ)``.
With ``M̂ = [diag(fα̂_x, fα̂_y) R̂[0:2]; R̂[2]]`` (3×3) and, for a feature triple
``s = [s_x, s_y, s_a]``,

    S(s) = [[s_a^½, 0, −s_a^½ (s_x − Ô_x)],
            [0, s_a^½, −s_a^½ (s_y − Ô_y)],
            [0, 0, −2 s_a^{3/2}]]
    Ĵ*(θ, s) = β̂ S(s) M̂ J(θ)                                  (eq. 10 with the belief)

the control is

    ν = ṗ_d − K_k (p_v − p_d),     u = L⁺ ν       (n > 3: minimum-norm right inverse)

with the interaction matrix ``L`` evaluated at

* ``"current"``: ``L = Ĵ*(θ, p_v)`` (measured features),
* ``"desired"``: ``L = Ĵ*(θ, p_d)`` (reference features; the arm's ``J`` stays at the current θ),
* ``"mean"``:    ``L = ½ (Ĵ*(θ, p_v) + Ĵ*(θ, p_d))``.

With the true camera and ``"current"`` the closed loop is ``ė_v = −K_k e_v`` (plus the dynamic
loop's ``J* σ``). With a rotated belief ``R̂ = R R_z(δ)``-type error it is stable only while
``cos δ > 0`` (docs/math.md §5): the negative control for the adaptive schemes.

**u̇ without image velocity.** ``u`` depends on ``(t, θ, p_xy, a_c)``. ``θ̇`` and ``ȧ_c`` are
measured, the reference rates known, but ``ṗ_xy`` is not measured: the controller uses its own
model of the image velocity, ``ṗ̂_xy = [Ĵ*(θ, p_v) θ̇]_xy``. So

    u̇ = L⁺ (ν̇ − L̇ u) (+ the pseudo-inverse terms),  ν̇ = p̈_d − K_k([ṗ̂_xy; ȧ_c] − ṗ_d)
    L̇ = β̂ (Ṡ M̂ J + S M̂ J̇)

with ``Ṡ`` along ``[ṗ̂_xy; ȧ_c]`` (current) or ``ṗ_d`` (desired). This is the exact ``u̇`` when
the belief is the true camera (and the nominal arm the plant); with a wrong belief it is the
controller's best estimate (the error enters the dynamic loop as a bounded disturbance).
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
from vservo.controllers.gains import as_spd_matrix
from vservo.controllers.ibvs_common import (
    believed_beta,
    believed_camera,
    kernel_feature_inputs,
    right_inverse_and_rate,
    singular_model_error,
)
from vservo.kernels import compiled as kernels
from vservo.kernels import fits

__all__ = ["INTERACTIONS", "CalibratedIBVS"]

INTERACTIONS = ("current", "desired", "mean")


def _S(sx: float, sy: float, sa: float, Ox: float, Oy: float) -> np.ndarray:
    r = sa**0.5
    return np.array([[r, 0.0, -r * (sx - Ox)], [0.0, r, -r * (sy - Oy)], [0.0, 0.0, -2.0 * sa * r]])


def _S_dot(sx, sy, sa, vx, vy, va, Ox, Oy) -> np.ndarray:
    r = sa**0.5
    rd = 0.5 * va / r
    return np.array(
        [
            [rd, 0.0, -(rd * (sx - Ox) + r * vx)],
            [0.0, rd, -(rd * (sy - Oy) + r * vy)],
            [0.0, 0.0, -3.0 * r * va],
        ]
    )


class CalibratedIBVS(KinematicController):
    """Classical IBVS with a believed (possibly misaligned) camera and the nominal arm's J.

    Parameters
    ----------
    focal : float or (2,) array_like
        Believed ``[fα_x, fα_y]`` [px].
    rotation : [[axis, degrees], ...] or (3, 3) array_like
        Believed base → camera rotation ``R̂`` (e.g. ``[[x, 180], [z, 120]]``).
    position : (3,) array_like
        Believed optical centre [m]. The control law does not depend on it (the measured
        features carry the depth); it completes the believed camera (``camera_`` attribute).
    principal_point : (2,) array_like
        Believed ``O_c`` [px].
    beta, radius : float, optional
        Believed depth-to-area constant β [1/(m·px)] or sphere radius [m]; exactly one.
    interaction : {"current", "desired", "mean"}
        Features at which the interaction matrix is evaluated.
    K_k : gain (3×3)
        Feature tracking gain [1/s].
    singular_tol : float
        Stop the run when the Hadamard ratio of ``L`` (of ``LLᵀ`` for n > 3) drops below this.
    """

    u_dot_exact = False
    """u depends on the measured centroid (the interaction matrix at the current features):
    its u̇ uses the modelled image velocity Ĵ* θ̇ of the believed camera, exact only when the
    belief is the true camera."""

    def __init__(
        self,
        focal,
        rotation,
        position,
        principal_point=(0.0, 0.0),
        beta=None,
        radius=None,
        interaction: str = "current",
        K_k=2.0,
        singular_tol: float = 1e-6,
    ) -> None:
        self.focal = focal
        self.rotation = rotation
        self.position = position
        self.principal_point = principal_point
        self.beta = beta
        self.radius = radius
        self.interaction = interaction
        self.K_k = K_k
        self.singular_tol = singular_tol

    def configure(self, ctx: ControllerContext) -> None:
        self.camera_ = believed_camera(
            self.focal, self.principal_point, self.rotation, self.position
        )
        if (self.beta is None) == (self.radius is None):
            raise ParameterError("beta", "give exactly one of beta [1/(m px)] or radius [m]")
        self.beta_ = believed_beta(self.beta, self.radius, self.camera_)
        if self.interaction not in INTERACTIONS:
            raise ParameterError(
                "interaction",
                f"unknown {self.interaction!r}; valid: {', '.join(INTERACTIONS)}",
            )
        self.K_k_ = as_spd_matrix(self.K_k, 3, "K_k")
        tol = float(self.singular_tol)
        if not 0.0 <= tol < 1.0:
            raise ParameterError("singular_tol", f"must be in [0, 1), got {tol}")
        self.singular_tol_ = tol
        self.robot_ = ctx.robot
        self.n_ = ctx.n
        self.data_ = ctx.robot.new_data()
        self.M_ = self.beta_ * np.vstack([self.camera_.K_perp, self.camera_.K_z])
        self.O_ = tuple(self.camera_.principal_point.tolist())
        self.kernel_fits_ = ctx.n >= 3 and fits(joints=ctx.n)  # else the reference runs
        self.kernel_args_ = (
            np.ascontiguousarray(self.M_, dtype=float),
            np.ascontiguousarray(self.K_k_, dtype=float),
            np.array([*self.O_, tol]),
            INTERACTIONS.index(self.interaction),
        )

    def state_blocks(self) -> list[StateBlock]:
        return []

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
        out = np.empty(2 * n)
        f64 = np.ascontiguousarray
        singular, ratio = kernels.calibrated_ibvs(
            f64(kin.J, dtype=float),
            f64(kin.J_dot, dtype=float),
            f64(inp.v, dtype=float),
            *kernel_feature_inputs(inp),
            *self.kernel_args_,
            out,
            n,
        )
        if singular:
            raise singular_model_error(t, ratio, self.singular_tol_)
        return VelocityReference(out[:n], out[n:]), np.zeros(0), {"jacobian_ratio": ratio}

    def compute_reference(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        """The loop's equations (module docs) in numpy: the kernel's specification."""
        kin = self.robot_.target_kinematics(
            inp.q, inp.v, self.data_, jacobian=True, jacobian_dot=True
        )
        MJ = self.M_ @ kin.J
        MJd = self.M_ @ kin.J_dot
        Ox, Oy = self.O_
        px, py = inp.p_xy.tolist()
        a, a_dot = float(inp.a), float(inp.a_dot)
        p_d, p_d_dot, p_d_ddot = inp.p_d, inp.p_d_dot, inp.p_d_ddot
        S_c = _S(px, py, a, Ox, Oy)
        # the controller's model of the image velocity (ṗ_xy is not measured)
        vx, vy, _ = (S_c @ (MJ @ inp.v)).tolist()
        if self.interaction == "current":
            S = S_c
            S_dot = _S_dot(px, py, a, vx, vy, a_dot, Ox, Oy)
        else:
            S_d = _S(*p_d.tolist(), Ox, Oy)
            S_d_dot = _S_dot(*p_d.tolist(), *p_d_dot.tolist(), Ox, Oy)
            if self.interaction == "desired":
                S, S_dot = S_d, S_d_dot
            else:
                S = 0.5 * (S_c + S_d)
                S_dot = 0.5 * (_S_dot(px, py, a, vx, vy, a_dot, Ox, Oy) + S_d_dot)
        L = S @ MJ
        L_dot = S_dot @ MJ + S @ MJd
        e_v = np.array([px, py, a]) - p_d
        nu = p_d_dot - self.K_k_ @ e_v
        p_v_dot_est = np.array([vx, vy, a_dot])
        nu_dot = p_d_ddot - self.K_k_ @ (p_v_dot_est - p_d_dot)
        u, u_dot, ratio = right_inverse_and_rate(
            L, L_dot, tuple(nu.tolist()), tuple(nu_dot.tolist()), t, self.singular_tol_
        )
        return VelocityReference(u, u_dot), np.zeros(0), {"jacobian_ratio": ratio}
