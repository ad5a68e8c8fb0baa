"""Small dense linear algebra for the hot loop (3×3 systems), cheaper than ``np.linalg``.

``np.linalg.solve`` on a 3×3 system costs ≈ 7 µs of call overhead; Cramer's rule on Python
floats costs ≈ 1.5 µs and is exact enough for the well-conditioned systems a control law may
use (the caller checks conditioning first with :func:`hadamard_ratio3`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["det3", "hadamard_ratio3", "solve3"]


def det3(A: np.ndarray) -> float:
    """Determinant of a 3×3 matrix."""
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def hadamard_ratio3(A: np.ndarray) -> float:
    """``|det A| / (‖a₁‖‖a₂‖‖a₃‖)`` over the rows: 1 for orthogonal rows, 0 when singular.

    Scale-invariant per row, so it measures the loss of rank of a feature Jacobian whose rows
    have different units (px/rad and px/rad for the centroid, px/rad for the area).
    """
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    norms = ((a * a + b * b + c * c) * (d * d + e * e + f * f) * (g * g + h * h + i * i)) ** 0.5
    return abs(det) / norms if norms > 0.0 else 0.0


def solve3(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Solve ``A x = y`` for a 3×3 ``A`` by Cramer's rule (caller guarantees ``det A ≠ 0``)."""
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    y0, y1, y2 = y.tolist()
    c0 = e * i - f * h
    c1 = f * g - d * i
    c2 = d * h - e * g
    inv_det = 1.0 / (a * c0 + b * c1 + c * c2)
    return np.array(
        [
            (c0 * y0 + (c * h - b * i) * y1 + (b * f - c * e) * y2) * inv_det,
            (c1 * y0 + (a * i - c * g) * y1 + (c * d - a * f) * y2) * inv_det,
            (c2 * y0 + (b * g - a * h) * y1 + (a * e - b * d) * y2) * inv_det,
        ]
    )
