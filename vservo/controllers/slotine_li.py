"""Slotine-Li adaptive dynamic loop (paper eq. 19-22 with the cascade choice 27).

With the cascade reference ``θ̇_r = u`` and ``θ̈_r = u̇`` (eq. 27 with 20; θ_d and λ_d
cancel out of the closed loop, docs/math.md §4):

    σ = θ̇ − u
    τ = Y_d(θ, θ̇, u, u̇) â_d − K_D σ                                                (21)
    â̇_d = −Γ_d Y_dᵀ σ                                                              (22)

where ``Y_d(θ, θ̇, v_r, a_r) a_d = M(θ) a_r + C(θ, θ̇) v_r + g(θ)`` with the Christoffel C
(:mod:`vservo.model.dynamic_regressors`). The closed loop
``M σ̇ + (C + K_D) σ = Y_d ã_d`` is output strictly passive from ``ω₂`` to σ with storage
``V_d = ½(σᵀMσ + ã_dᵀΓ_d⁻¹ã_d)``: ``V̇_d = −σᵀK_Dσ`` (Theorem 2), using ``Ṁ − 2C`` skew.

**Bounded adaptation bandwidth** (``adaptation_bandwidth: ω_max`` [rad/s], off by default).
Linearized, the estimate and the arm's inertia form a loop ``M σ̇ ≈ Y_d ã_d``,
``ã̇_d = −Γ_d Y_dᵀ σ`` of frequency ``ω``, ``ω² ≤ tr(M⁻¹ Y_d Γ_d Y_dᵀ)``, which grows with the
reference rates (``Y_d`` holds ``u̇``). A digital controller that updates ``â_d`` by forward
Euler every ``T`` seconds amplifies that loop once ``ω T`` is no longer small. With the option
on, the update is scaled,

    â̇_d = −ρ Γ_d Y_dᵀ σ,   ρ = 1 / (1 + ω̂² / ω_max²),   ω̂² = tr(M̂⁻¹ Y_d Γ_d Y_dᵀ)

with ``M̂`` the nominal model's inertia (``pin.computeMinverse``): ``ρ ≈ 1`` (the law above)
while ``ω̂ ≪ ω_max`` and ``ω̂_eff ≤ ω_max`` otherwise. The torque law is unchanged. The price is
the proof: ``V̇_d = −σᵀK_Dσ + (1 − ρ) σᵀY_d ã_d``, not sign-definite, so Theorem 2 covers the
run only while ``ρ = 1``; it is a step-size bound for a sampled implementation (``ω_max`` of
a fraction of the control rate, e.g. 300 rad/s at 1 kHz), not a continuous-time improvement.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from vservo.controllers._dynamic import build_regressor
from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    DynamicInput,
    ParameterError,
    StateBlock,
)
from vservo.controllers.gains import as_spd_matrix, as_vector
from vservo.kernels import compiled as kernels
from vservo.kernels import fits
from vservo.model.dynamic_regressors import BaseParameters, FullInertial, Paper3RDynamics

__all__ = ["SlotineLiAdaptive"]

_NONE = np.zeros(0)  # no correction term, all columns (kernels.slotine_li)


class SlotineLiAdaptive(DynamicController):
    """Slotine-Li adaptive torque control in cascade with a kinematic loop.

    Parameters
    ----------
    a_d0 : array_like
        Initial dynamic parameter estimate ``â_d(0)`` (length of the regressor's parameters).
    regressor : str or dict
        ``"full"`` (10 standard inertial parameters per body), ``"base"`` (base parameters,
        by a fixed-order rank test) or ``"paper_3r"`` (the paper's 6), or
        ``{type: ..., <options>}``.
    K_D : gain (n×n)
        Damping on σ [N·m·s/rad].
    gamma_d : gain (d×d)
        Adaptation gain Γ_d.
    adaptation_bandwidth : float, optional
        ``ω_max`` [rad/s] of the bounded-bandwidth update (module docs); None = the law as
        printed. Diagnostic ``adaptation_scale`` = ρ.
    """

    def __init__(
        self,
        a_d0,
        regressor: str | dict = "base",
        K_D=2.0,
        gamma_d=1.0,
        adaptation_bandwidth: float | None = None,
    ) -> None:
        self.a_d0 = a_d0
        self.regressor = regressor
        self.K_D = K_D
        self.gamma_d = gamma_d
        self.adaptation_bandwidth = adaptation_bandwidth

    def configure(self, ctx: ControllerContext) -> None:
        self.regressor_ = build_regressor(self.regressor, ctx)
        d = self.regressor_.n_params
        self.a_d0_ = as_vector(self.a_d0, d, "a_d0")
        self.K_D_ = np.ascontiguousarray(as_spd_matrix(self.K_D, ctx.n, "K_D"), dtype=float)
        self.gamma_d_ = np.ascontiguousarray(as_spd_matrix(self.gamma_d, d, "gamma_d"), dtype=float)
        self.paper3r_kernel_ = kernels is not None and type(self.regressor_) is Paper3RDynamics
        # the standard parameterizations reach the kernel as their two polarized terms, with
        # the base parameters' column selection (not subclasses: they may change the regressor)
        self.polarized_ = None
        self.kernel_fits_ = fits(parameters=d)  # slotine_li's limit (else numpy's two lines)
        if self.kernel_fits_ and type(self.regressor_) in (FullInertial, BaseParameters):
            base = type(self.regressor_) is BaseParameters
            full = self.regressor_._full if base else self.regressor_
            columns = self.regressor_.independent_columns if base else []
            self.polarized_ = (full, np.ascontiguousarray(columns, dtype=np.int64))
        # a tree of 1-DoF joints: Y â and Yᵀσ in O(n) without Y (vservo/_rigid_body.c),
        # which takes a diagonal Γ_d as its diagonal
        tree = self.polarized_ is not None and fits(tree_joints=ctx.n, tree_parameters=d)
        self.tree_ = self.polarized_[0].tree if tree else None
        G = self.gamma_d_
        diagonal = not np.any(G - np.diag(np.diag(G)))
        self.gamma_kernel_ = np.ascontiguousarray(np.diag(G)) if diagonal else G
        self.omega2_max_ = None
        self.kernel_ready_ = False  # kernel_step applies (set below)
        if self.adaptation_bandwidth is not None:
            try:
                w = float(self.adaptation_bandwidth)
            except (TypeError, ValueError):
                w = float("nan")
            if not (np.isfinite(w) and w > 0):
                raise ParameterError("adaptation_bandwidth", f"must be > 0 rad/s, got {w}")
            self.omega2_max_ = w * w
            self.model_ = ctx.robot.model
            self.data_ = ctx.robot.new_data()
            # tr(M⁻¹ W) for a symmetric W from the upper triangle Pinocchio fills:
            # weights 2 above the diagonal, 1 on it, 0 below
            n = ctx.n
            self.trace_weights_ = 2.0 * np.triu(np.ones((n, n)), 1) + np.eye(n)
        else:
            self.kernel_ready_ = self.paper3r_kernel_ or self.polarized_ is not None

    def state_blocks(self) -> list[StateBlock]:
        return [StateBlock("a_d", self.a_d0_)]

    def true_state(self, plant, camera, beta) -> dict[str, np.ndarray]:
        return {"a_d": self.regressor_.true_parameters(plant)}

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        if self.kernel_ready_:  # the regressor's terms and (21)-(22) through the kernels
            f64 = np.ascontiguousarray
            q, v, u = f64(inp.q, dtype=float), f64(inp.v, dtype=float), f64(inp.u, dtype=float)
            tau, a_d_dot = np.empty(q.size), np.empty(x.size)
            if self.paper3r_kernel_ or self.tree_ is not None:  # their kernels write σ
                sigma, halves = np.empty(q.size), (_NONE, _NONE)
            else:
                sigma, halves = v - u, (0.5 * (v + u), 0.5 * (v - u))
            step = self._kernel_step(u, f64(inp.u_dot, dtype=float), sigma, *halves, tau)
            step(q, v, f64(x, dtype=float), a_d_dot)
            return tau, a_d_dot, {"sigma": sigma}
        sigma = inp.v - inp.u
        Y = self.regressor_.regressor(inp.q, inp.v, inp.u, inp.u_dot)
        if not self.kernel_fits_:
            tau = Y @ x - self.K_D_ @ sigma  # (21)
            a_d_dot = -(self.gamma_d_ @ (sigma @ Y))  # (22)
        else:  # the same two lines, compiled (the kernel reads Y itself)
            tau, a_d_dot = np.empty(sigma.size), np.empty(x.size)
            kernels.slotine_li(
                _NONE,
                np.ascontiguousarray(sigma, dtype=float),
                self.K_D_,
                self.gamma_d_,
                tau,
                np.ascontiguousarray(Y, dtype=float),
                _NONE,
                np.ascontiguousarray(x, dtype=float),
                a_d_dot,
            )
        diagnostics = {"sigma": sigma}
        if self.omega2_max_ is not None:
            Minv_upper = pin.computeMinverse(self.model_, self.data_, inp.q)
            W = Y @ self.gamma_d_ @ Y.T
            omega2 = float(np.einsum("ij,ij,ij->", Minv_upper, self.trace_weights_, W))
            rho = 1.0 / (1.0 + omega2 / self.omega2_max_)
            a_d_dot *= rho
            diagnostics["adaptation_scale"] = rho
        return tau, a_d_dot, diagnostics

    def kernel_step(
        self,
        u: np.ndarray,
        u_dot: np.ndarray,
        sigma: np.ndarray,
        half_sum: np.ndarray,
        half_difference: np.ndarray,
        tau: np.ndarray,
        fill: bool = True,
    ) -> Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None] | None:
        """(21)-(22) through the kernels as ``step(q, v, â_d, â̇_d)`` (:meth:`_kernel_step`),
        or None when they do not apply: no kernel for this regressor or option, or a subclass
        that overrides :meth:`compute` (its law is then not the kernel's).

        ``fill``: the step writes ``σ = v − u`` and ``(v ± u)/2`` itself where its kernel does
        not (the digital tick); False: the caller writes them before each call (the compiled
        cascade, whose kinematic kernel does).
        """
        if not self.kernel_ready_ or type(self).compute is not SlotineLiAdaptive.compute:
            return None
        step = self._kernel_step(u, u_dot, sigma, half_sum, half_difference, tau)
        if not fill or self.paper3r_kernel_ or self.tree_ is not None:  # σ written by them
            return step
        subtract, add, multiply = np.subtract, np.add, np.multiply

        def filled(q: np.ndarray, v: np.ndarray, a_d: np.ndarray, a_d_dot: np.ndarray) -> None:
            subtract(v, u, out=sigma)
            add(v, u, out=half_sum)
            multiply(half_sum, 0.5, out=half_sum)
            multiply(sigma, 0.5, out=half_difference)
            step(q, v, a_d, a_d_dot)

        return filled

    def _kernel_step(
        self,
        u: np.ndarray,
        u_dot: np.ndarray,
        sigma: np.ndarray,
        half_sum: np.ndarray,
        half_difference: np.ndarray,
        tau: np.ndarray,
    ) -> Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]:
        """(21)-(22) through the kernels as ``step(q, v, â_d, â̇_d)``, on buffers bound once:
        :meth:`compute`'s kernel path, and the compiled cascade's hot path, which fills the
        bound buffers before each call. Only when :attr:`kernel_ready_`.

        ``u`` [rad/s], ``u_dot`` [rad/s²], ``sigma = v − u``, ``half_sum = (v + u)/2`` and
        ``half_difference = (v − u)/2`` [rad/s] are read at each call (the paper 3R's kernel and
        the tree kernel write σ themselves); ``tau`` [N·m] and ``â̇_d`` are written. Every array
        is float64 and C-contiguous.
        """
        K_D, gamma = self.K_D_, self.gamma_d_
        if self.paper3r_kernel_:  # the regressor and (21)-(22) in one call
            return functools.partial(kernels.slotine_li_paper3r, u, u_dot, K_D, gamma, tau, sigma)
        full, columns = self.polarized_
        if self.tree_ is not None:  # Y â and Yᵀσ in one O(n) pass, σ written
            return functools.partial(
                kernels.slotine_li_tree, self.tree_, columns, u, u_dot, K_D, self.gamma_kernel_,
                tau, sigma,
            )  # fmt: skip
        # Y's two polarized terms and its columns, to C
        Y_g, Y_0, zero = full.polarized_functions()
        update = functools.partial(kernels.slotine_li, columns, sigma, K_D, gamma, tau)

        def step(q: np.ndarray, v: np.ndarray, a_d: np.ndarray, a_d_dot: np.ndarray) -> None:
            update(Y_g(q, half_sum, u_dot), Y_0(q, half_difference, zero), a_d, a_d_dot)

        return step
