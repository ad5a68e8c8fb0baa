"""Parameter projection (paper eq. 34-36, corrected reading of docs/math.md §3).

The adaptation update ``g = â̇`` is projected onto the tangent plane of the sphere
``‖â‖ = const`` when it would push ``â`` out of the annulus ``a̲ ≤ ‖â‖ ≤ ā``:

    Λ(g, â) = g − (âᵀg / âᵀâ) â                      (Euclidean)
    Λ_Γ(g, â) = g − (âᵀg / âᵀΓâ) Γ â                 (Γ-weighted)

applied when ``‖â‖ ≥ ā and âᵀg > 0`` (outer bound) or ``‖â‖ ≤ a̲ and âᵀg < 0`` (inner
bound). Both give ``âᵀΛ = 0``, so ``‖â‖`` is constant while a bound is active. The
Γ-weighted form keeps ``V̇ ≤ 0`` on the outer bound for a non-scalar Γ (with ``g = Γφ``,
``ãᵀΓ⁻¹Λ_Γ ≤ ãᵀφ``); the inner bound is a heuristic with no proof.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PROJECTION_KINDS", "project_update"]

PROJECTION_KINDS = ("euclidean", "gamma")


def project_update(
    a: np.ndarray,
    g: np.ndarray,
    lower: float,
    upper: float,
    gamma: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """Project the update ``g`` of the estimate ``a`` (eq. 35-36).

    Parameters
    ----------
    a : (p,) current estimate.
    g : (p,) unprojected update ``â̇``.
    lower, upper : norm bounds ``a̲ < ā``.
    gamma : (p, p), optional
        Adaptation gain for the Γ-weighted form; ``None`` gives the Euclidean form.

    Returns
    -------
    update : (p,) projected update (``g`` itself when no bound is active).
    active : int
        ``+1`` outer bound active, ``-1`` inner bound active, ``0`` none.
    """
    norm2 = float(a @ a)
    ag = float(a @ g)
    if ag > 0.0 and norm2 >= upper * upper:
        active = 1
    elif ag < 0.0 and norm2 <= lower * lower:
        active = -1
    else:
        return g, 0
    if gamma is None:
        return g - (ag / norm2) * a, active
    ga = gamma @ a
    return g - (ag / float(a @ ga)) * ga, active
