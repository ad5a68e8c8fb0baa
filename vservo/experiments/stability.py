"""Will fixed-step RK4 be stable for this cascade? A check before the run, a hint after it.

The dynamic loop closes ``M(q) σ̇ ≈ −K_D σ`` on the tracking error σ = θ̇ − u (Slotine-Li,
PD + gravity, sliding mode and VS relays all have this damping term; computed torque imposes
``σ̇ = −K_v σ`` exactly). Its fastest mode decays at the largest generalized eigenvalue
``λ_max`` of ``K_D v = λ M(q0) v`` [1/s]. RK4 is stable on the negative real axis for
``λ h ≤ 2.785``, so a step ``h > 2.785 / λ_max`` blows that mode up within a few steps — on
an arm with a light wrist (small ``M_ii``) long before anything visual happens, and the run
then stops with a misleading reason (a singular Ĵ*, a non-finite state). :func:`rk4_limit`
gives the largest stable step; the CLI warns before such a run and names the likely cause
when it stops early.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from vservo.controllers.gains import as_spd_matrix
from vservo.experiments.experiment import Experiment
from vservo.simulation.integrators import RK4

__all__ = ["RK4_REAL_AXIS", "fastest_mode", "rk4_hint", "rk4_limit", "stiffness_hint"]

RK4_REAL_AXIS = 2.785
"""RK4's stability limit ``|λ h|`` on the negative real axis."""


def fastest_mode(exp: Experiment) -> tuple[float, int | None] | None:
    """``(λ_max [1/s], joint index)`` of the dynamic loop's σ dynamics at q0: the largest
    generalized eigenvalue of ``K_D v = λ M(q0) v`` and the joint with the largest share of its
    eigenvector ``v`` (None for computed torque's ``K_v``, which has no mass matrix in it), or
    None when the loop has no such damping gain (``K_D``, or ``K_v`` of computed torque)."""
    params = exp.dynamic.get_params()
    n = exp.nominal.n
    if "K_D" in params:
        K = as_spd_matrix(params["K_D"], n, "K_D")
        M = pin.crba(exp.nominal.model, exp.nominal.new_data(), exp.q0)
        M = np.triu(M) + np.triu(M, 1).T
        L = np.linalg.cholesky(M)  # K x = λ M x  ⇔  (L⁻¹ K L⁻ᵀ) y = λ y, x = L⁻ᵀ y
        values, vectors = np.linalg.eigh(np.linalg.solve(L, np.linalg.solve(L, K).T))
        mode = np.linalg.solve(L.T, vectors[:, -1])
        return float(values[-1]), int(np.argmax(np.abs(mode)))
    if "K_v" in params:
        return float(np.linalg.eigvalsh(as_spd_matrix(params["K_v"], n, "K_v")).max()), None
    return None


def rk4_limit(exp: Experiment) -> tuple[float, float] | None:
    """``(λ_max [1/s], largest stable RK4 step [s])`` of the dynamic loop's σ dynamics at q0,
    or None when the loop has no such damping gain (``K_D``, or ``K_v`` of computed torque)."""
    mode = fastest_mode(exp)
    if mode is None:
        return None
    return mode[0], RK4_REAL_AXIS / mode[0]


def stiffness_hint(exp: Experiment) -> str | None:
    """What makes an adaptive run of ``exp`` crawl, for
    :attr:`vservo.simulation.integrators.EmbeddedRK.stiffness_hint`: the fastest mode of the σ
    dynamics and its joint, and the gain rule of ``vservo init``; None without a damping gain."""
    mode = fastest_mode(exp)
    if mode is None:
        return None
    lam, joint = mode
    if joint is None:
        return f"the dynamic loop's fastest mode is λ_max(K_v) = {lam:.3g} 1/s: lower K_v"
    name = exp.nominal.joint_names[joint]
    M = pin.crba(exp.nominal.model, exp.nominal.new_data(), exp.q0)
    K = as_spd_matrix(exp.dynamic.get_params()["K_D"], exp.nominal.n, "K_D")
    return (
        f"the dynamic loop's fastest mode is λ_max(M(q0)^-1 K_D) = {lam:.3g} 1/s, mostly joint "
        f"{name!r} (K_D = {K[joint, joint]:.3g} N m s/rad against M_ii = {M[joint, joint]:.3g} "
        "kg m²): scale K_D to the inertia (vservo init's rule: M_ii(q0) / 0.05 s)"
    )


def rk4_hint(exp: Experiment) -> str | None:
    """Why RK4 at the experiment's step is unstable and what to do, or None when it is not."""
    if not isinstance(exp.integrator, RK4):
        return None
    limit = rk4_limit(exp)
    if limit is None or exp.integrator.dt <= limit[1]:
        return None
    lam, h_max = limit
    return (
        f"RK4 at dt = {exp.integrator.dt * 1e3:g} ms is unstable for the dynamic loop's fastest "
        f"mode (eigenvalue {lam:.3g} 1/s of M(q0)^-1 K_D: needs dt <= {h_max * 1e3:.3g} ms); "
        "use a smaller dt, smaller gains on the light joints, or integrator: adaptive"
    )
