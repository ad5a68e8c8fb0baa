"""Uncalibrated adaptive point IBVS with the depth-independent interaction matrix.

The scheme of Liu, Wang, Wang & Lam ("Uncalibrated visual servoing of robots using a
depth-independent interaction matrix", IEEE T-RO 22(4), 2006) and its eye-in-hand follow-ups
(Wang, Liu et al.), written as a **kinematic loop** so that it runs in cascade with any dynamic
loop (Slotine-Li among them) through the same interfaces as the paper's sphere scheme.

**The unknowns, linearly.** For both mounts, take the points in the frame ``f`` that carries
the camera (``universe`` for eye-to-hand): ``r_i(θ) = R_fᵀ (p_i − o_f)``, known from the
nominal kinematics and the target's geometry, with ``ṙ_i = J_r,i(θ) θ̇``. The camera is
fixed in ``f`` (``p_cam = R_cf (r − c_f)``), so with the intrinsics ``K`` the projection is

    z_i [y_i; 1] = M [r_i; 1],      M = K [R_cf | −R_cf c_f]   (3 × 4, unknown)

and, writing ``M = [M̄ | m]`` with rows ``m_k`` of ``M̄``,

    z_i ẏ_i = (M̄_12 − y_i m̄_3ᵀ) ṙ_i =: D_i(y_i, θ) θ̇      (depth-independent: no z_i)
    ż_i    = m̄_3ᵀ ṙ_i

— both **linear in M**. Eye-to-hand, M holds the intrinsics and the camera's pose; eye-in-hand,
the intrinsics and the hand-eye pose (the target's points known in the world). M is defined up
to scale: the controller fixes ``m_34`` at its prior value and estimates the other 11 entries.
It works in image coordinates centred at the prior principal point (a fixed change of
coordinates, so that the third row is not weighted by ~300 px offsets).

**The law** (regulation to ``s_d``, ``e_i = y_i − y_di``; gains ``K`` n×n, ``Γ`` 11×11, ``K_p``):

    g = Σ_i (D̂_iᵀ + ½ ĉ_iᵀ e_iᵀ) e_i,   ĉ_i = m̂̄_3ᵀ J_r,i,   u = −K g
    M̂̇ = Γ (w − K_p Σ_i W_iᵀ ρ̂_i)

with ``w`` the regressor of ``Σ_i e_iᵀ (D_i θ̇ + ½ ż_i e_i)`` (rows ``k = 1, 2`` of M̄:
``e_ik ṙ_i``; row 3: ``(½ ‖e_i‖² − e_iᵀ y_i) ṙ_i``) and ``ρ̂_i = (M̂_12 − y_i m̂_3ᵀ)[r_i; 1]`` the
projection residual of point i under the estimate (zero for the true M), ``W_i`` its regressor
(Liu et al.'s on-line projection-error term, here at the current image).

**Lyapunov.** With ``V = ½ Σ_i z_i ‖e_i‖² + ½ M̃ᵀ Γ⁻¹ M̃`` (``M̃ = M̂ − M``, the true M scaled to
the same ``m_34``, so ``z_i`` is the true depth in that scale) and ``θ̇ = u + σ``:

    V̇ = −gᵀ K g + gᵀ σ − K_p Σ_i ‖W_i M̃‖²

exactly (``tests/test_adaptive_point_ibvs.py`` checks it along simulated trajectories). So with
``θ̇ = u`` V never increases, the estimates stay bounded and ``g → 0``; in cascade with
Slotine-Li (``V̇_d = −σᵀ K_D σ``) the sum decreases when ``4 λ_min(K) λ_min(K_D) > 1``
(complete the square on ``gᵀσ``). ``g = 0`` gives ``e = 0`` when the 2N × n matrix
``[D̂_i + ½ e_i ĉ_i]`` has rank 2N, i.e. N ≤ n/2 points; with more points (4 on a 6-joint arm)
e → 0 is local, as in the paper by Liu et al.

**u̇** needs the image velocity, which is not measured: the loop uses its estimate
``ŷ̇_i = D̂_i θ̇ / ẑ_i`` with ``ẑ_i = m̂_3ᵀ [r_i; 1]`` and differentiates ``u`` along the known
rates (θ̇, ``ŷ̇``, ``M̂̇``) by a forward difference (``u_dot_exact = False``).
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
    StopSimulation,
    VelocityReference,
)
from vservo.controllers.gains import as_spd_matrix
from vservo.controllers.ibvs_common import believed_camera
from vservo.kernels import compiled as kernels
from vservo.model.mounts import CameraMount, View
from vservo.model.scene import PointScene

__all__ = ["AdaptivePointIBVS", "projection_matrix"]

_H = 1e-7  # step [s] of the u̇ forward difference
_DAMPING = 1e-2  # μ / λ_max(D̂₀ᵀD̂₀) of the preconditioner (the weak modes' gain is bounded)
_FIXED = 11  # index of m_34 in the row-major 3×4 M: fixed (the scale)


def _lost_orientation(z_min: float) -> StopSimulation:
    """The stop when an estimated depth ``ẑ_i`` is not > 0 (its smallest, ``z_min`` [m])."""
    return StopSimulation(
        f"estimated depth of a point ≤ 0 ({z_min:.3g}): the estimate of M lost the camera's "
        "orientation"
    )


def projection_matrix(focal, principal_point, rotation, position) -> np.ndarray:
    """``M = K [R_cf | −R_cf c_f]`` (3×4) of a camera in its mount frame (intrinsics fα [px],
    O [px], frame → camera rotation ``R_cf``, optical centre ``c_f`` [m] in the frame)."""
    fx, fy = np.asarray(focal, float)
    ox, oy = np.asarray(principal_point, float)
    K = np.array([[fx, 0.0, ox], [0.0, fy, oy], [0.0, 0.0, 1.0]])
    R = np.asarray(rotation, float)
    return K @ np.column_stack([R, -R @ np.asarray(position, float)])


class AdaptivePointIBVS(KinematicController):
    """Uncalibrated adaptive point IBVS, depth-independent interaction matrix (module docs).

    Parameters
    ----------
    focal, principal_point : (2,) array_like
        The prior intrinsics fα̂ [px], Ô [px].
    rotation : [[axis, degrees], ...] or (3, 3) array_like
        The prior frame → camera rotation ``R̂_cf`` (world → camera eye-to-hand, hand → camera
        eye-in-hand).
    position : (3,) array_like
        The prior optical centre ``ĉ_f`` in the mount frame [m]; its depth component sets the
        scale (``m_34``), which must have the true one's sign.
    K_k : gain (n×n)
        With ``precondition`` (default): about the rate [1/s] near the start,
        ``K = S^½ K_k S^½``, ``S = ẑ₀ (D̂₀ᵀ D̂₀ + μ I)⁻¹``, ``μ = 0.01 λ_max(D̂₀ᵀ D̂₀)`` (for a
        number K_k simply ``K_k S``), with ``D̂₀`` (2N × n) and
        the mean estimated depth ``ẑ₀`` of the prior at the initial configuration and image — a
        constant SPD matrix, so the Lyapunov argument holds as it stands. It turns the transpose
        law into a damped Gauss-Newton one near the start; the transpose law's weakest modes
        are ~10⁵ times slower than its strongest on the UR5 scenes, and μ bounds how much they
        are raised (μ = 1e-3 λ_max lets the quadratic term of g drive them: 31 px after 20 s
        instead of 0.2 px). Without it, ``K = K_k`` directly [rad/s per px²·m].
    precondition : bool
        Scale K as above.
    gamma : gain (11×11)
        Adaptation gain Γ, in the order of M's rows without ``m_34``: ``m_11..m_14, m_21..m_24,
        m_31..m_33``. The first two rows scale with fα [px], the third is dimensionless: a
        number γ means the balanced diagonal ``[γ]*8 + [γ/(fα̂_x fα̂_y)]*3``; a list or matrix
        is used as given.
    K_p : float
        Gain of the projection-error term (≥ 0; 0 switches it off).
    """

    features = "points"
    u_dot_exact = False
    """u depends on the measured points; u̇ uses the estimated image velocity D̂ θ̇ / ẑ."""

    def __init__(
        self,
        focal,
        rotation,
        position,
        principal_point=(0.0, 0.0),
        K_k=1.0,
        precondition: bool = True,
        gamma=10.0,
        K_p=1.0,
    ) -> None:
        self.focal = focal
        self.rotation = rotation
        self.position = position
        self.principal_point = principal_point
        self.K_k = K_k
        self.precondition = precondition
        self.gamma = gamma
        self.K_p = K_p

    def configure(self, ctx: ControllerContext) -> None:
        scene = ctx.scene
        if scene is None:
            raise ParameterError(
                "features", "AdaptivePointIBVS needs an image-point target (target: {type: points})"
            )
        prior = believed_camera(self.focal, self.principal_point, self.rotation, self.position)
        # image coordinates centred at the prior principal point Ô (a fixed change of
        # coordinates, y' = y − Ô, M' = [[1, 0, −Ô_x], [0, 1, −Ô_y], [0, 0, 1]] M): the rows of
        # M' then have comparable sensitivities
        self.centre_ = prior.principal_point
        M0 = projection_matrix(prior.focal, (0.0, 0.0), prior.rotation, prior.position)
        if abs(M0[2, 3]) < 1e-9:
            raise ParameterError(
                "position",
                "the mount frame's origin is in the prior camera's focal plane (m_34 = 0): the "
                "scale of M cannot be fixed there",
            )
        self.M0_ = M0
        self.m_hat_names_ = [f"m_{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3, 4)][:_FIXED]
        self.n_ = ctx.n
        self.K_k_ = as_spd_matrix(self.K_k, ctx.n, "K_k")
        gamma = self.gamma
        if np.ndim(gamma) == 0:  # γ: the balanced diagonal (the third row of M is ~1/fα)
            focal = float(np.prod(prior.focal))
            gamma = [float(gamma)] * 8 + [float(gamma) / focal] * 3
        self.gamma_ = as_spd_matrix(gamma, _FIXED, "gamma")
        self.gamma_c_ = np.ascontiguousarray(self.gamma_, float)  # what the kernel reads
        K_p = float(self.K_p)
        if not (np.isfinite(K_p) and K_p >= 0):
            raise ParameterError("K_p", f"must be ≥ 0, got {self.K_p!r}")
        self.K_p_ = K_p
        # the points in the camera's mount frame: a view from that frame itself
        self.geometry_ = View(ctx.robot, CameraMount(scene.camera.frame), scene.target,
                              scene.features.points)  # fmt: skip
        self.n_points_ = len(scene.features.points)
        self.centres_ = np.tile(self.centre_, self.n_points_)  # Ô for every point's (u, v)
        self.data_ = ctx.robot.new_data()
        self.zero_v_ = np.zeros(ctx.n)
        if self.precondition:
            self.K_k_ = self._preconditioned(ctx)
        self.K_k_c_ = np.ascontiguousarray(self.K_k_, float)

    def _preconditioned(self, ctx: ControllerContext) -> np.ndarray:
        """``K_k ẑ₀ (D̂₀ᵀ D̂₀)⁻¹`` at the initial configuration and image (the prior's M̂)."""
        if ctx.q0 is None or ctx.initial_features is None:
            raise ParameterError(
                "precondition", "needs the initial configuration and image (the runner's)"
            )
        s0 = np.asarray(ctx.initial_features, float) - self.centres_
        _, A, J_r, r, _, _ = self._parts(np.asarray(ctx.q0, float), self.M0_, s0, s0)
        D = (A @ J_r).reshape(-1, self.n_)
        z0 = float(np.mean(np.column_stack([r, np.ones(len(r))]) @ self.M0_[2]))
        DtD = D.T @ D
        if not z0 > 0 or np.linalg.cond(DtD) > 1e12:
            raise ParameterError(
                "precondition",
                f"the prior sees the target behind the camera or degenerate at q0 (ẑ₀ = "
                f"{z0:.3g} m, cond D̂₀ᵀD̂₀ = {np.linalg.cond(DtD):.3g}): give K_k as a matrix "
                "with precondition: false",
            )
        mu = _DAMPING * np.linalg.eigvalsh(DtD)[-1]
        # S^½ K_k S^½ with S = ẑ₀ (D̂₀ᵀD̂₀ + μI)⁻¹: symmetric positive definite for any SPD K_k
        w, V = np.linalg.eigh(DtD + mu * np.eye(self.n_))
        S_half = (V / np.sqrt(w)) @ V.T * np.sqrt(z0)
        K = S_half @ self.K_k_ @ S_half
        return 0.5 * (K + K.T)  # exact symmetry against rounding

    def state_blocks(self) -> list[StateBlock]:
        return [StateBlock("m_hat", np.delete(self.M0_.ravel(), _FIXED))]

    def true_state(self, plant, camera, beta) -> dict[str, np.ndarray]:
        """The true M in the loop's image coordinates (centred at the prior's principal point)
        and the prior's scale (``m_34`` equal), from the true scene."""
        scene = camera  # for an image-point loop the runner passes the true PointScene
        if not isinstance(scene, PointScene):
            return {}
        mount = scene.camera
        centre = scene.features.principal_point - self.centre_
        M = projection_matrix(scene.features.focal, centre, mount.rotation, mount.position)
        if M[2, 3] * self.M0_[2, 3] <= 0:
            raise ValueError("the true m_34 has the other sign: no common scale")
        return {"m_hat": np.delete((M * (self.M0_[2, 3] / M[2, 3])).ravel(), _FIXED)}

    def _full(self, x: np.ndarray) -> np.ndarray:
        """The 3×4 estimate M̂ from the state: its 11 free entries, then ``m_34`` (fixed)."""
        M = np.empty(12)
        M[:_FIXED] = x
        M[_FIXED] = self.M0_[2, 3]
        return M.reshape(3, 4)

    def _parts(self, q: np.ndarray, M: np.ndarray, s: np.ndarray, s_d: np.ndarray):
        """``(g, A, J_r, r, e, y)``: the law's vector g and the per-point pieces at (q, M̂, s)."""
        kin = self.geometry_.kinematics(q, self.zero_v_, self.data_, jacobian=True)
        r, J_r = kin.P, kin.dP_dq.reshape(len(kin.P), 3, -1)
        y = s.reshape(-1, 2)
        e = y - s_d.reshape(-1, 2)
        m3 = M[2, :3]
        A = M[None, :2, :3] - y[:, :, None] * m3[None, None, :]  # (N, 2, 3): M̄_12 − y m̄_3ᵀ
        D = A @ J_r  # (N, 2, n)
        c = m3 @ J_r  # (N, n)
        g = np.einsum("ikn,ik->n", D, e) + 0.5 * np.einsum("in,i->n", c, np.sum(e * e, axis=1))
        return g, A, J_r, r, e, y

    def _rates(self, q, v, M, s, s_d):
        """``(u, Ṁ̂ (11), ŷ̇, g)`` at one point of the known-rate path: :meth:`_rates_reference`
        through the compiled kernel (``vservo/_point_ibvs.c``) when the kernels are built,
        the same to rounding."""
        if kernels is None:
            return self._rates_reference(q, v, M, s, s_d)
        kin = self.geometry_.kinematics(q, self.zero_v_, self.data_, jacobian=True)
        n, N = self.n_, self.n_points_
        u, g, M_dot, y_dot = np.empty(n), np.empty(n), np.empty(_FIXED), np.empty((N, 2))
        z_min = kernels.point_rates(
            self.K_k_c_, self.gamma_c_, self.K_p_, np.ascontiguousarray(M, float).ravel(),
            np.ascontiguousarray(kin.P).ravel(), np.ascontiguousarray(kin.dP_dq),
            np.ascontiguousarray(s, float),
            np.ascontiguousarray(s_d, float), np.ascontiguousarray(v, float), u, M_dot, y_dot, g,
        )  # fmt: skip
        if not z_min > 0:
            raise _lost_orientation(z_min)
        return u, M_dot, y_dot, g

    def _rates_reference(self, q, v, M, s, s_d):
        """``(u, Ṁ̂ (11), ŷ̇, g)`` in numpy, the law of the module docs: the specification the
        compiled kernel is tested against."""
        g, A, J_r, r, e, y = self._parts(q, M, s, s_d)
        u = -self.K_k_ @ g
        r_dot = J_r @ v  # (N, 3)
        w = np.zeros((3, 4))
        w[0, :3] = e[:, 0] @ r_dot
        w[1, :3] = e[:, 1] @ r_dot
        w[2, :3] = (0.5 * np.sum(e * e, axis=1) - np.sum(e * y, axis=1)) @ r_dot
        rh = np.column_stack([r, np.ones(len(r))])  # [r_i; 1]
        if self.K_p_:
            rho = (M[:2] @ rh.T).T - y * (rh @ M[2])[:, None]  # (N, 2) projection residuals
            w[0] -= self.K_p_ * rho[:, 0] @ rh
            w[1] -= self.K_p_ * rho[:, 1] @ rh
            w[2] += self.K_p_ * np.sum(rho * y, axis=1) @ rh
        M_dot = self.gamma_ @ np.delete(w.ravel(), _FIXED)
        z_hat = rh @ M[2]
        if not np.all(z_hat > 0):
            raise _lost_orientation(z_hat.min())
        y_dot = np.einsum("ikj,ij->ik", A, r_dot) / z_hat[:, None]
        return u, M_dot, y_dot, g

    def compute(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        q, v = inp.q, inp.v
        M = self._full(x)
        s, s_d = inp.s - self.centres_, inp.s_d - self.centres_
        u, M_dot, y_dot, g = self._rates(q, v, M, s, s_d)
        h = _H
        M_ahead = self._full(x + h * M_dot)
        s_d = s_d + h * inp.s_d_dot + 0.5 * h * h * inp.s_d_ddot
        u_ahead = self._rates(q + h * v, v, M_ahead, s + h * y_dot.ravel(), s_d)[0]
        u_dot = (u_ahead - u) / h
        return VelocityReference(u, u_dot), M_dot, {"lyapunov_g": g}
