"""Identifiable base of a linear parameterization, chosen the same way on every machine.

Both reductions in vservo — the base inertial parameters of a Slotine-Li regressor
(:class:`vservo.model.dynamic_regressors.BaseParameters`) and the base camera × geometry products
(:class:`vservo.model.kinematic_regressors.CameraGeometry`) — stack a regressor ``W`` (m × N) over
random samples and keep a set of independent columns ``W_1`` such that every other column is a
combination of them, ``W_2 = W_1 K``. Then ``W π = W_1 (π_1 + K π_2)``.

**The rule.** Columns are visited in their fixed order 0, 1, …, N − 1. Column ``j`` is kept
when the part of it orthogonal to the columns kept so far is larger than ``tol`` times its own
norm,

    ρ_j = ‖(I − Q Qᵀ) w_j‖ / ‖w_j‖ > tol        (Q: orthonormal basis of the kept columns)

and a column whose norm is below ``tol`` times the largest column norm counts as zero
(dependent). So the *first* independent column of each dependent group is kept: the choice is
decided by structure and the fixed column order, not by how a LAPACK kernel breaks ties
between equal pivots (pivoted QR did: on the UR5 one OpenBLAS kernel kept column 29 and
another column 9).

**Margin.** For exact dependencies ``ρ_j`` is at rounding level (≈ 1e-15) and for independent
columns it is of order one (measured: ≥ 0.48 on the UR5, Panda and 3R, ≥ 0.87 for
camera × geometry), so any ``tol`` in between gives the same answer. The selection refuses to
decide (:class:`BasisError`) when some ``ρ_j`` falls within a factor :data:`MARGIN` of ``tol``:
such a column is neither clearly dependent nor clearly independent, and rounding could flip it.

Row scaling, sample order and the number of samples change the ``ρ_j`` of independent
columns but not which columns are independent, so they do not change the selection either
(tests check 10 seeds, twice the samples, permuted and rescaled rows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MARGIN", "BasisError", "LinearBasis", "independent_columns"]

MARGIN = 1e3
"""A decision closer than this factor to the tolerance is refused as ambiguous."""


class BasisError(ValueError):
    """The rank decision is ambiguous (a column's residual is too close to the tolerance)."""


@dataclass(frozen=True)
class LinearBasis:
    """Result of :func:`independent_columns`.

    Attributes
    ----------
    independent, dependent : (r,), (N − r,) ndarray of int
        Kept / eliminated columns, each in ascending order.
    combination : (r, N − r) ndarray
        ``K`` with ``W[:, dependent] = W[:, independent] @ K``; entries below ``1e-10`` of
        its largest magnitude are set to exactly 0 (structural zeros stay zeros).
    residuals : (N,) ndarray
        ``ρ_j`` of every column (0 for zero columns), the evidence of each decision.
    """

    independent: np.ndarray
    dependent: np.ndarray
    combination: np.ndarray
    residuals: np.ndarray

    @property
    def rank(self) -> int:
        return int(self.independent.size)

    def reduce(self, full: np.ndarray) -> np.ndarray:
        """Base parameters ``π_1 + K π_2`` of full parameters ``full`` (..., N)."""
        full = np.asarray(full, float)
        return full[..., self.independent] + full[..., self.dependent] @ self.combination.T


def independent_columns(W: np.ndarray, tol: float = 1e-8, what: str = "regressor") -> LinearBasis:
    """Select independent columns of ``W`` in fixed column order (module docs).

    Parameters
    ----------
    W : (m, N) ndarray
        Stacked regressor samples, ``m ≥ N`` for a meaningful test.
    tol : float
        Relative residual threshold, ``0 < tol < 1``.
    what : str
        Name used in error messages.

    Raises
    ------
    BasisError
        A residual within a factor :data:`MARGIN` of ``tol`` (ambiguous), or bad ``tol``.
    """
    if not 0.0 < tol < 1.0:
        raise BasisError(f"{what}: tol must be in (0, 1), got {tol!r}")
    W = np.asarray(W, float)
    m, N = W.shape
    norms = np.linalg.norm(W, axis=0)
    relative_norms = norms / norms.max() if N and norms.max() > 0 else np.zeros(N)
    ambiguous = np.flatnonzero((relative_norms > tol / MARGIN) & (relative_norms < tol * MARGIN))
    if ambiguous.size:
        j = int(ambiguous[0])
        raise BasisError(
            f"{what}: column {j} is ambiguous (norm {relative_norms[j]:.3g} of the largest, within "
            f"a factor {MARGIN:g} of tol {tol:g}); rounding could flip the rank decision"
        )
    zero = relative_norms <= tol
    Q = np.zeros((m, min(m, N)))
    r = 0
    residuals = np.zeros(N)
    keep = np.zeros(N, bool)
    for j in range(N):
        if zero[j]:
            continue
        w = W[:, j]
        basis = Q[:, :r]
        resid = w - basis @ (basis.T @ w)
        resid -= basis @ (basis.T @ resid)  # second pass: orthogonal to rounding level
        size = float(np.linalg.norm(resid))
        rho = size / norms[j]
        residuals[j] = rho
        if tol / MARGIN < rho < tol * MARGIN:
            raise BasisError(
                f"{what}: column {j} is ambiguous (relative residual {rho:.3g} within a factor "
                f"{MARGIN:g} of tol {tol:g}); rounding could flip the rank decision"
            )
        if rho > tol:
            Q[:, r] = resid / size
            r += 1
            keep[j] = True
    independent = np.flatnonzero(keep)
    dependent = np.flatnonzero(~keep)
    K = np.linalg.lstsq(W[:, independent], W[:, dependent], rcond=None)[0]
    if K.size:
        K[np.abs(K) <= 1e-10 * np.abs(K).max()] = 0.0
    return LinearBasis(independent, dependent, K, residuals)
