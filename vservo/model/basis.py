"""Identifiable base of a linear parameterization, chosen the same way on every machine.

Both reductions in vservo — the base inertial parameters of a Slotine-Li regressor
(:class:`vservo.model.dynamic_regressors.BaseParameters`) and the base camera × geometry products
(:class:`vservo.model.kinematic_regressors.CameraGeometry`) — stack a regressor ``W`` (m × N) over
random samples and keep a set of independent columns ``W_1`` such that every other column is a
combination of them, ``W_2 = W_1 K``. Then ``W π = W_1 (π_1 + K π_2)``.

**The rule.** Columns are visited in their fixed order 0, 1, …, N − 1. Column ``j`` is kept
when the part of it orthogonal to the columns kept so far is larger than ``tol`` times the
largest column norm,

    σ_j = ‖(I − Q Qᵀ) w_j‖ / max_k ‖w_k‖ > tol        (Q: orthonormal basis of the kept columns)

and a column whose own norm is below ``tol`` times the largest counts as zero (dependent). So the
*first* independent column of each dependent group is kept: the choice is decided by
structure and the fixed column order, not by how a LAPACK kernel breaks ties between equal
pivots (pivoted QR did: on the UR5 one OpenBLAS kernel kept column 29 and another column 9).

**Why the largest norm.** Rounding leaves every entry of ``W`` an error of order ε times the
largest entries it was computed from, whatever the column, so a structural dependency (or a
structural zero) shows a residual of order ε · max ‖w_k‖; a tiny column that is really there
(a URDF joint axis tilted by 1e-6 rad: the SO-101's first link, σ ≈ 1.3e-6) is far above it.
Measured over the 49 example-robot-data models with at least 3 joints (free flyer and
grippers locked): dependent σ ≤ 2.4e-16 for 47, 1.4e-13 for ANYmal + Kinova; independent
σ ≥ 1.8e-2 for all but the SO-101 (1.3e-6) and Romeo (1.2e-9 to 7e-8, refused below). The
relative residual ``ρ_j = ‖(I − Q Qᵀ) w_j‖ / ‖w_j‖`` of each column (:attr:`LinearBasis.
residuals`) is kept as evidence: ≥ 0.48 for the independent columns of the UR5, Panda and 3R.

**Margin.** Any ``tol`` between the rounding level and the smallest independent σ gives the
same answer. The selection refuses to decide (:class:`BasisError`) when some ``σ_j`` falls
within a factor :data:`MARGIN` of ``tol``: such a column is neither clearly dependent nor
clearly independent, and rounding could flip it. The refusal names the way out: the full
parameterization, which needs no rank decision.

Row scaling, sample order and the number of samples change the ``σ_j`` of independent
columns but not which columns are independent, so they do not change the selection either
(tests check 10 seeds, twice the samples, permuted and rescaled rows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_TOL", "MARGIN", "BasisError", "LinearBasis", "independent_columns"]

MARGIN = 1e2
"""A decision closer than this factor to the tolerance is refused as ambiguous."""

DEFAULT_TOL = 1e-10
"""Default ``tol``: with :data:`MARGIN` the refused band is σ in (1e-12, 1e-8), four decades
above the rounding level (module docs)."""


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
        ``ρ_j``, the residual of every column relative to its own norm (0 for zero columns;
        the decision compares ``σ_j = ρ_j ‖w_j‖ / max_k ‖w_k‖`` with ``tol``).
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


def independent_columns(
    W: np.ndarray, tol: float = DEFAULT_TOL, what: str = "regressor", remedy: str = ""
) -> LinearBasis:
    """Select independent columns of ``W`` in fixed column order (module docs).

    Parameters
    ----------
    W : (m, N) ndarray
        Stacked regressor samples, ``m ≥ N`` for a meaningful test.
    tol : float
        Residual threshold relative to the largest column norm, ``0 < tol < 1``.
    what : str
        Name used in error messages.
    remedy : str
        What the caller can do instead, appended to the ambiguity message.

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
    largest = float(norms.max()) if N and norms.max() > 0 else 1.0
    relative_norms = norms / largest
    ambiguous = np.flatnonzero((relative_norms > tol / MARGIN) & (relative_norms < tol * MARGIN))
    if ambiguous.size:
        j = int(ambiguous[0])
        raise BasisError(
            f"{what}: column {j} is ambiguous (norm {relative_norms[j]:.3g} of the largest, within "
            f"a factor {MARGIN:g} of tol {tol:g}): rounding could flip the rank decision{remedy}"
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
        residuals[j] = size / norms[j]
        sigma = size / largest
        if tol / MARGIN < sigma < tol * MARGIN:
            raise BasisError(
                f"{what}: column {j} is ambiguous (residual {sigma:.3g} of the largest column "
                f"norm, within a factor {MARGIN:g} of tol {tol:g}): rounding could flip the rank "
                f"decision{remedy}"
            )
        if sigma > tol:
            Q[:, r] = resid / size
            r += 1
            keep[j] = True
    independent = np.flatnonzero(keep)
    dependent = np.flatnonzero(~keep)
    K = np.linalg.lstsq(W[:, independent], W[:, dependent], rcond=None)[0]
    if K.size:
        K[np.abs(K) <= 1e-10 * np.abs(K).max()] = 0.0
    return LinearBasis(independent, dependent, K, residuals)
