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

__all__ = ["RK4_REAL_AXIS", "rk4_hint", "rk4_limit"]

RK4_REAL_AXIS = 2.785
"""RK4's stability limit ``|λ h|`` on the negative real axis."""


def rk4_limit(exp: Experiment) -> tuple[float, float] | None:
    """``(λ_max [1/s], largest stable RK4 step [s])`` of the dynamic loop's σ dynamics at q0,
    or None when the loop has no such damping gain (``K_D``, or ``K_v`` of computed torque)."""
    params = exp.dynamic.get_params()
    n = exp.nominal.n
    if "K_D" in params:
        K = as_spd_matrix(params["K_D"], n, "K_D")
        M = pin.crba(exp.nominal.model, exp.nominal.new_data(), exp.q0)
        M = np.triu(M) + np.triu(M, 1).T
        L = np.linalg.cholesky(M)  # K x = λ M x  ⇔  (L⁻¹ K L⁻ᵀ) y = λ y
        lam = float(np.linalg.eigvalsh(np.linalg.solve(L, np.linalg.solve(L, K).T)).max())
    elif "K_v" in params:
        lam = float(np.linalg.eigvalsh(as_spd_matrix(params["K_v"], n, "K_v")).max())
    else:
        return None
    return lam, RK4_REAL_AXIS / lam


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
