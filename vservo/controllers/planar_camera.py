"""Shared structure of the kinematic loops built on a planar camera and known kinematics.

Used by :class:`~vservo.controllers.direct_mrac_ibvs.DirectMRACIBVS` and
:class:`~vservo.controllers.variable_structure_ibvs.VariableStructureIBVS` (docs/math.md §5).

Assumption: the camera's optical axis is the base ``±z`` axis, ``R = R_x(π) R_z(φ)``
(``placement="above"``, looking down) or ``R = R_z(φ)`` (``"below"``), with unknown angle φ,
focal ``fα`` and β; the arm's kinematics ``J(θ)`` are known. The loop commands a Cartesian
target velocity ``v_c = J(θ) u`` (``u = J⁺ v_c``) built from a planar command ``ū`` and a
depth-rate command ``ż``:

    v_c = [ P ū / a_c^½ ;  s_z ż ],   P = R_2(φ0)ᵀ D,   D = diag(1, −1) above, I below,

with ``s_z = K_z[2] = −1`` above, ``+1`` below, φ0 the nominal camera angle. Then exactly

    ȧ_c  = −2 β a_c^{3/2} ż
    ṗ_xy = K0 ū − β a_c^½ (p_xy − O_c) ż,    K0 = β fα R_2(∓δ),  δ = φ − φ0

(``∓``: above/below), i.e. a 2×2 high-frequency gain that is a scaled rotation: positive
definite-like (``−K0`` times a positive definite matrix Hurwitz) iff ``cos δ > 0``.

The control laws use a **filtered centroid** ``p_f``, ``ṗ_f = (p_xy − p_f)/τ_f``, instead of the
measured ``p_xy``: then ``u`` is a function of ``(t, θ, a_c, controller state)`` only, whose
rates are all known (θ̇ and ȧ_c measured, ṗ_f and the estimates' rates from the controller), so
``u̇`` is exact without image velocity — which the dynamic cascade needs (``θ̈_r = u̇``).
For ``τ_f → 0`` the loop is the unfiltered design.
"""

from __future__ import annotations

import math

import numpy as np

from vservo.controllers.base import ControllerContext, ParameterError
from vservo.controllers.gains import as_vector

__all__ = ["PLACEMENTS", "PlanarCameraMixin", "planar_gain"]

PLACEMENTS = ("above", "below")


def planar_gain(camera, beta: float, phi0_deg: float, placement: str) -> np.ndarray:
    """The true ``K0`` (2×2) of a camera under the pre-rotation φ0 (for reporting and tests).

    Raises ``ValueError`` when the camera's optical axis is not the base ``±z`` axis.
    """
    s_z = -1.0 if placement == "above" else 1.0
    K_z = np.asarray(camera.K_z, float)
    err = float(np.abs(K_z - [0.0, 0.0, s_z]).max())
    if err > 1e-9:
        form = "R_x(pi) R_z(phi)" if placement == "above" else "R_z(phi)"
        raise ValueError(
            f"placement {placement!r} assumes a camera rotation {form} (optical axis along "
            f"base {'-' if s_z < 0 else '+'}z); the camera's optical axis is "
            f"{np.round(K_z, 6).tolist()}"
        )
    return beta * np.asarray(camera.K_perp, float)[:, :2] @ _prerotation(phi0_deg, placement)


def _prerotation(phi0_deg: float, placement: str) -> np.ndarray:
    c, s = math.cos(math.radians(phi0_deg)), math.sin(math.radians(phi0_deg))
    R2t = np.array([[c, s], [-s, c]])
    return R2t @ np.diag([1.0, -1.0]) if placement == "above" else R2t


class PlanarCameraMixin:
    """Configuration and the Cartesian command shared by the planar-camera loops."""

    def _configure_planar(self, ctx: ControllerContext) -> None:
        if self.placement not in PLACEMENTS:
            raise ParameterError(
                "placement", f"unknown {self.placement!r}; valid: {', '.join(PLACEMENTS)}"
            )
        if ctx.n < 3:
            raise ParameterError(
                "placement",
                f"needs a target velocity commandable in 3-D (n >= 3); robot {ctx.robot.name!r} "
                f"has n = {ctx.n}",
            )
        self.phi0_ = float(as_vector([self.phi0], 1, "phi0")[0])
        self.focal_ = float(as_vector([self.focal], 1, "focal")[0])
        if self.focal_ <= 0:
            raise ParameterError("focal", f"must be > 0 px, got {self.focal_}")
        self.beta_ = float(as_vector([self.beta], 1, "beta")[0])
        if self.beta_ <= 0:
            raise ParameterError("beta", f"must be > 0, got {self.beta_}")
        self.O_ = tuple(as_vector(self.principal_point, 2, "principal_point").tolist())
        tau_f = float(as_vector([self.tau_f], 1, "tau_f")[0])
        if tau_f <= 0:
            raise ParameterError("tau_f", f"filter time constant must be > 0 s, got {tau_f}")
        self.rate_f_ = 1.0 / tau_f
        for name in ("k_xy", "k_a"):
            value = float(as_vector([getattr(self, name)], 1, name)[0])
            if value <= 0:
                raise ParameterError(name, f"must be > 0 [1/s], got {value}")
            setattr(self, name + "_", value)
        tol = float(self.singular_tol)
        if not 0.0 <= tol < 1.0:
            raise ParameterError("singular_tol", f"must be in [0, 1), got {tol}")
        self.singular_tol_ = tol
        self.P_ = _prerotation(self.phi0_, self.placement)
        self.s_z_ = -1.0 if self.placement == "above" else 1.0
        self.robot_ = ctx.robot
        self.n_ = ctx.n
        self.data_ = ctx.robot.new_data()
        if ctx.initial_features is not None:
            self.p_f0_ = np.asarray(ctx.initial_features[:2], float).copy()
        else:
            self.p_f0_ = None

    def _filter_initial(self) -> np.ndarray:
        if self.p_f0 is not None:
            return as_vector(self.p_f0, 2, "p_f0")
        if self.p_f0_ is None:
            raise ParameterError("p_f0", "required when no initial measurement is known")
        return self.p_f0_

    def _cartesian(self, ub, ub_dot, z, z_dot, a, a_dot):
        """``v_c`` and ``v̇_c`` from ``ū, ż`` and their rates (module docstring)."""
        ra = a**-0.5
        ra_dot = -0.5 * a_dot * ra / a
        (p00, p01), (p10, p11) = self.P_.tolist()
        u0, u1 = ub
        d0, d1 = ub_dot
        s = self.s_z_
        v = (
            (p00 * u0 + p01 * u1) * ra,
            (p10 * u0 + p11 * u1) * ra,
            s * z,
        )
        v_dot = (
            (p00 * d0 + p01 * d1) * ra + (p00 * u0 + p01 * u1) * ra_dot,
            (p10 * d0 + p11 * d1) * ra + (p10 * u0 + p11 * u1) * ra_dot,
            s * z_dot,
        )
        return v, v_dot
