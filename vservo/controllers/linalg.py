"""Small dense linear algebra for the hot loop (3×3 systems), cheaper than ``np.linalg``.

``np.linalg.solve`` on a 3×3 system costs ≈ 7 µs of call overhead; the adjugate on Python
floats costs ≈ 1 µs, and one inverse serves several right-hand sides (u and u̇ share Ĵ*).
The caller checks conditioning first with the Hadamard ratio returned by :func:`inverse3`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Inverse3", "inverse3", "matvec3"]

Inverse3 = tuple[float, float, float, float, float, float, float, float, float]


def inverse3(A: np.ndarray) -> tuple[Inverse3 | None, float]:
    """Inverse of a 3×3 matrix (row-major tuple) and its rows' Hadamard ratio.

    The Hadamard ratio ``|det A| / (‖a₁‖‖a₂‖‖a₃‖)`` over the rows is 1 for orthogonal rows
    and 0 when singular; it is invariant to scaling each row, so it measures the loss of
    rank of a feature Jacobian whose rows have different units. The inverse is ``None`` when
    ``det A = 0``.
    """
    (a, b, c), (d, e, f), (g, h, i) = A.tolist()
    c0 = e * i - f * h
    c1 = f * g - d * i
    c2 = d * h - e * g
    det = a * c0 + b * c1 + c * c2
    norms = ((a * a + b * b + c * c) * (d * d + e * e + f * f) * (g * g + h * h + i * i)) ** 0.5
    ratio = abs(det) / norms if norms > 0.0 else 0.0
    if det == 0.0:
        return None, ratio
    k = 1.0 / det
    inv = (
        c0 * k, (c * h - b * i) * k, (b * f - c * e) * k,
        c1 * k, (a * i - c * g) * k, (c * d - a * f) * k,
        c2 * k, (b * g - a * h) * k, (a * e - b * d) * k,
    )  # fmt: skip
    return inv, ratio


def matvec3(M: Inverse3, y0: float, y1: float, y2: float) -> np.ndarray:
    """``M y`` for a row-major 3×3 tuple ``M`` (from :func:`inverse3`)."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = M
    return np.array(
        [m0 * y0 + m1 * y1 + m2 * y2, m3 * y0 + m4 * y1 + m5 * y2, m6 * y0 + m7 * y1 + m8 * y2]
    )
