"""Validation of controller parameters: gain matrices, vectors and bounds.

Gains in YAML may be a scalar ``k`` (meaning ``k I``), a list (a diagonal) or a full matrix;
all are returned as symmetric positive-definite ``ndarray`` s or rejected with a
:class:`~vservo.controllers.base.ParameterError` naming the parameter.
"""

from __future__ import annotations

import numpy as np

from vservo.controllers.base import ParameterError

__all__ = ["as_bounds", "as_spd_matrix", "as_vector"]


def as_vector(value, size: int, name: str) -> np.ndarray:
    """A finite float vector of length ``size``."""
    try:
        vec = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, f"expected {size} numbers, got {value!r}") from exc
    if vec.shape != (size,):
        raise ParameterError(name, f"expected {size} numbers, got shape {vec.shape}")
    if not np.all(np.isfinite(vec)):
        raise ParameterError(name, f"must be finite, got {vec.tolist()}")
    return vec


def as_spd_matrix(value, size: int, name: str) -> np.ndarray:
    """A symmetric positive-definite ``size×size`` matrix from a scalar, diagonal or matrix."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, f"expected a number, list or matrix, got {value!r}") from exc
    if arr.ndim == 0:
        mat = float(arr) * np.eye(size)
    elif arr.shape == (size,):
        mat = np.diag(arr)
    elif arr.shape == (size, size):
        mat = arr.copy()
    else:
        raise ParameterError(
            name,
            f"expected a scalar, {size} diagonal entries or a {size}x{size} matrix, "
            f"got shape {arr.shape}",
        )
    if not np.all(np.isfinite(mat)):
        raise ParameterError(name, "must be finite")
    if not np.allclose(mat, mat.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(mat).max())):
        raise ParameterError(name, "must be symmetric")
    if np.linalg.eigvalsh(mat).min() <= 0.0:
        raise ParameterError(
            name,
            f"must be positive definite (got eigenvalues "
            f"{np.round(np.linalg.eigvalsh(mat), 6).tolist()})",
        )
    return mat


def as_bounds(value, name: str) -> tuple[float, float]:
    """Norm bounds ``[lower, upper]`` with ``0 ≤ lower < upper``."""
    try:
        lower, upper = (float(b) for b in value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, f"expected [lower, upper], got {value!r}") from exc
    if not (np.isfinite(lower) and np.isfinite(upper)) or lower < 0.0 or lower >= upper:
        raise ParameterError(name, f"need 0 <= lower < upper, got [{lower}, {upper}]")
    return lower, upper
