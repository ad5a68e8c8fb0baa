"""Image moments of a planar polygon target: centroid, area and orientation (Chaumette 2004).

The target's points are the vertices of a simple planar polygon, in order around it. Its image
is a polygon too (a perspective projection maps lines to lines), so the moments of the imaged
region follow exactly from the imaged vertices by Green's theorem. With the vertices'
normalized image coordinates ``(x_k, y_k) = (X_k/Z_k, Y_k/Z_k)`` and
``c_k = x_k y_{k+1} − x_{k+1} y_k`` (indices cyclic)::

    m00 = ½ Σ c_k                          m10 = ⅙ Σ (x_k + x_{k+1}) c_k
    m20 = 1/12 Σ (x_k² + x_k x_{k+1} + x_{k+1}²) c_k
    m11 = 1/24 Σ (x_k y_{k+1} + 2 x_k y_k + 2 x_{k+1} y_{k+1} + x_{k+1} y_k) c_k
    m30 = 1/20 Σ (x_k³ + x_k² x_{k+1} + x_k x_{k+1}² + x_{k+1}³) c_k
    m21 = 1/60 Σ (3 x_k² y_k + 2 x_k x_{k+1} y_k + x_{k+1}² y_k
                  + x_k² y_{k+1} + 2 x_k x_{k+1} y_{k+1} + 3 x_{k+1}² y_{k+1}) c_k

(``m01``, ``m02``, ``m03``, ``m12`` by exchanging x and y), each signed by the vertices' turning
sense, which the centroid and the central moments ``μ_ij`` cancel. The features, in the units
of the other models, are::

    s = [fα_x x_g + O_x,  fα_y y_g + O_y,  fα_x fα_y a,  α]      [px, px, px², rad]

with the centroid ``x_g = m10/m00``, the area ``a = |m00|`` and the orientation of the region's
principal axis ``α = ½ atan2(2 μ11, μ20 − μ02)`` in the normalized image plane (with square
pixels, the pixel image's too). α is defined modulo π and not at all for a region whose second
moments are isotropic (``μ20 = μ02``, ``μ11 = 0``: a square, a regular polygon): such a target
is refused, and :meth:`ImageMoments.error` takes the orientation error modulo π.

**Interaction matrix** (Chaumette, "Image moments: a general and useful set of features for
visual servoing", IEEE T-RO 20(4), 2004, for a planar object ``1/Z = A x + B y + C`` in the
camera frame, ``n_ij = μ_ij / a``, ``1/Z_g = A x_g + B y_g + C``)::

    L_xg = [−1/Z_g, 0, x_g/Z_g + 4(A n20 + B n11), x_g y_g + 4 n11, −(1 + x_g² + 4 n20), y_g]
    L_yg = [0, −1/Z_g, y_g/Z_g + 4(A n11 + B n02), 1 + y_g² + 4 n02, −x_g y_g − 4 n11, −x_g]
    L_a  = [−a A, −a B, a (3/Z_g − C), 3 a y_g, −3 a x_g, 0]
    L_α  = [α_vx, α_vy, α_vz, α_wx, α_wy, −1]

with ``Δ = (μ20 − μ02)² + 4 μ11²`` and::

    α_vx = a' A + b' B,   α_vy = −c' A − a' B,   α_vz = −A α_wy + B α_wx
    α_wx = −b' x_g + a' y_g + d',   α_wy = a' x_g − c' y_g + e'
    a' = μ11 (μ20 + μ02)/Δ,   b' = (2 μ11² + μ02 (μ02 − μ20))/Δ,   c' = (2 μ11² + μ20 (μ20 − μ02))/Δ
    d' = 5 (μ12 (μ20 − μ02) + μ11 (μ03 − μ21))/Δ,   e' = 5 (μ21 (μ02 − μ20) + μ11 (μ30 − μ12))/Δ

and the pixel features' rows scaled by ``fα_x``, ``fα_y``, ``fα_x fα_y`` and 1. Checked against
``point_jacobian @ rigid_motion_map`` and finite differences of :meth:`~ImageMoments.measure`
along camera motions (tests/test_moments.py).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from vservo.model.camera import CameraError
from vservo.model.features import FEATURE_MODELS, FeatureModel, _planar_points

__all__ = ["ImageMoments"]

_ISOTROPIC_TOL = 1e-6
"""Smallest accepted ``√Δ / (μ20 + μ02)`` of the target itself (orientation defined)."""


def _edges(x: np.ndarray, y: np.ndarray):
    """The polygon's edges ``(x_k, y_k) → (x_{k+1}, y_{k+1})`` and their ``c_k``."""
    x1, y1 = np.concatenate((x[1:], x[:1])), np.concatenate((y[1:], y[:1]))
    return x, y, x1, y1, x * y1 - x1 * y


def _raw_moments(x: np.ndarray, y: np.ndarray, order: int = 3) -> dict[str, float]:
    """The signed raw moments ``m_ij``, ``i + j ≤ order`` (2 or 3), of the polygon with
    vertices (x, y)."""
    x0, y0, x1, y1, c = _edges(x, y)
    m = {
        "m00": 0.5 * c.sum(),
        "m10": ((x0 + x1) * c).sum() / 6.0,
        "m01": ((y0 + y1) * c).sum() / 6.0,
        "m20": ((x0 * x0 + x0 * x1 + x1 * x1) * c).sum() / 12.0,
        "m02": ((y0 * y0 + y0 * y1 + y1 * y1) * c).sum() / 12.0,
        "m11": ((x0 * y1 + 2.0 * x0 * y0 + 2.0 * x1 * y1 + x1 * y0) * c).sum() / 24.0,
    }
    if order < 3:
        return m
    g21 = 3 * x0 * x0 * y0 + 2 * x0 * x1 * y0 + x1 * x1 * y0
    g21 = g21 + x0 * x0 * y1 + 2 * x0 * x1 * y1 + 3 * x1 * x1 * y1
    g12 = 3 * y0 * y0 * x0 + 2 * y0 * y1 * x0 + y1 * y1 * x0
    g12 = g12 + y0 * y0 * x1 + 2 * y0 * y1 * x1 + 3 * y1 * y1 * x1
    m.update(
        m30=((x0**3 + x0 * x0 * x1 + x0 * x1 * x1 + x1**3) * c).sum() / 20.0,
        m03=((y0**3 + y0 * y0 * y1 + y0 * y1 * y1 + y1**3) * c).sum() / 20.0,
        m21=(g21 * c).sum() / 60.0,
        m12=(g12 * c).sum() / 60.0,
    )
    return m


def _moment_gradients(x: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
    """``∂m_ij/∂(x_0, y_0, x_1, ...)`` (2N,) of the order ≤ 2 raw moments."""
    x0, y0, x1, y1, c = _edges(x, y)
    # ∂c_k/∂(x_k, y_k, x_{k+1}, y_{k+1})
    dc = (y1, -x1, -y0, x0)
    # each moment is Σ g_k c_k: its g and ∂g/∂(x_k, y_k, x_{k+1}, y_{k+1})
    zero = np.zeros_like(x)
    terms = {
        "m00": (np.full_like(x, 0.5), (zero, zero, zero, zero)),
        "m10": ((x0 + x1) / 6.0, (zero + 1 / 6, zero, zero + 1 / 6, zero)),
        "m01": ((y0 + y1) / 6.0, (zero, zero + 1 / 6, zero, zero + 1 / 6)),
        "m20": (
            (x0 * x0 + x0 * x1 + x1 * x1) / 12.0,
            ((2 * x0 + x1) / 12.0, zero, (x0 + 2 * x1) / 12.0, zero),
        ),
        "m02": (
            (y0 * y0 + y0 * y1 + y1 * y1) / 12.0,
            (zero, (2 * y0 + y1) / 12.0, zero, (y0 + 2 * y1) / 12.0),
        ),
        "m11": (
            (x0 * y1 + 2 * x0 * y0 + 2 * x1 * y1 + x1 * y0) / 24.0,
            (
                (y1 + 2 * y0) / 24.0,
                (2 * x0 + x1) / 24.0,
                (2 * y1 + y0) / 24.0,
                (x0 + 2 * x1) / 24.0,
            ),
        ),
    }
    n = len(x)
    out = {}
    for name, (g, dg) in terms.items():
        grad = np.zeros((n, 2))
        per_edge = [dg[i] * c + g * dc[i] for i in range(4)]
        grad[:, 0] += per_edge[0]
        grad[:, 1] += per_edge[1]
        grad[1:, 0] += per_edge[2][:-1]  # the end of edge k is vertex k + 1
        grad[0, 0] += per_edge[2][-1]
        grad[1:, 1] += per_edge[3][:-1]
        grad[0, 1] += per_edge[3][-1]
        out[name] = grad.ravel()
    return out


def _central(m: dict[str, float]) -> tuple[float, float, float, dict[str, float]]:
    """``(a, x_g, y_g, μ)`` from the signed raw moments: the area ``|m00|``, the centroid and
    the central moments ``μ_ij`` of the region (the turning sense cancelled)."""
    sign = 1.0 if m["m00"] > 0 else -1.0
    m = {k: sign * v for k, v in m.items()}
    a = m["m00"]
    xg, yg = m["m10"] / a, m["m01"] / a
    mu = {
        "20": m["m20"] - xg * m["m10"],
        "02": m["m02"] - yg * m["m01"],
        "11": m["m11"] - xg * m["m01"],
    }
    if "m30" in m:
        mu.update({
            "30": m["m30"] - 3 * xg * m["m20"] + 2 * xg * xg * m["m10"],
            "03": m["m03"] - 3 * yg * m["m02"] + 2 * yg * yg * m["m01"],
            "21": m["m21"] - 2 * xg * m["m11"] - yg * m["m20"] + 2 * xg * xg * m["m01"],
            "12": m["m12"] - 2 * yg * m["m11"] - xg * m["m02"] + 2 * yg * yg * m["m10"],
        })  # fmt: skip
    return a, xg, yg, mu


class ImageMoments(FeatureModel):
    """Centroid, area and orientation ``s = [x_g, y_g, a, α]`` [px, px, px², rad] of a planar
    polygon target (module docs).

    Parameters
    ----------
    points : (N, 3) array_like
        The polygon's vertices in the target frame [m], N ≥ 3, coplanar, in order around a
        simple polygon whose second moments are not isotropic (a rectangle, not a square).
    focal : (2,) array_like
        ``[fα_x, fα_y]`` [px], > 0.
    principal_point : (2,) array_like
        ``[O_x, O_y]`` [px].
    """

    kind = "moments"

    def __init__(self, points: ArrayLike, focal: ArrayLike, principal_point: ArrayLike) -> None:
        points = _planar_points(points, minimum=3)
        super().__init__(points, ("x_g", "y_g", "a", "alpha"), ("px", "px", "px²", "rad"),
                         focal, principal_point)  # fmt: skip
        centred = points - points.mean(axis=0)
        _, _, axes = np.linalg.svd(centred)
        flat = centred @ axes[:2].T  # the polygon in its own plane [m]
        x, y = flat[:, 0], flat[:, 1]
        turns = np.roll(x, -1) * y - x * np.roll(y, -1)
        if not (np.all(turns > 0) or np.all(turns < 0)):
            raise CameraError(
                "image moments: the points must be the vertices of a polygon in order around "
                "it, every edge turning the same way about their centroid (a convex polygon "
                "does)",
                key="points",
            )
        _, _, _, mu = _central(_raw_moments(x, y, order=2))
        spread = math.hypot(mu["20"] - mu["02"], 2.0 * mu["11"]) / (mu["20"] + mu["02"])
        if not spread > _ISOTROPIC_TOL:
            raise CameraError(
                "image moments: the polygon's second moments are isotropic (a square or a "
                "regular polygon), so its orientation is undefined: use a rectangle or another "
                "shape with a principal axis",
                key="points",
            )

    def _normalized(self, P: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        P = self._imaged(P)
        return P[:, 0] / P[:, 2], P[:, 1] / P[:, 2], P

    def measure(self, P: ArrayLike) -> np.ndarray:
        """``[x_g, y_g, a, α]`` [px, px, px², rad] of the camera-frame vertices ``P`` [m]."""
        x, y, _ = self._normalized(P)
        a, xg, yg, mu = _central(_raw_moments(x, y, order=2))
        fx, fy = self.focal.tolist()
        ox, oy = self.principal_point.tolist()
        alpha = 0.5 * math.atan2(2.0 * mu["11"], mu["20"] - mu["02"])
        return np.array((fx * xg + ox, fy * yg + oy, fx * fy * a, alpha))

    def error(self, s: np.ndarray, s_d: np.ndarray) -> np.ndarray:
        """``s − s_d`` with the orientation error taken in ``[−π/2, π/2)`` (α is modulo π)."""
        e = np.asarray(s, float) - np.asarray(s_d, float)
        e[3] = (e[3] + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        return e

    def point_jacobian(self, P: ArrayLike) -> np.ndarray:
        """``∂s/∂vec(P)`` (4, 3N): the moments' gradients in the vertices' normalized
        coordinates, through ``∂(x_k, y_k)/∂P_k = [[1/Z, 0, −X/Z²], [0, 1/Z, −Y/Z²]]``."""
        x, y, P = self._normalized(P)
        m = _raw_moments(x, y, order=2)
        g = _moment_gradients(x, y)
        sign = 1.0 if m["m00"] > 0 else -1.0
        m = {k: sign * v for k, v in m.items()}
        g = {k: sign * v for k, v in g.items()}
        a = m["m00"]
        xg, yg = m["m10"] / a, m["m01"] / a
        dxg = (g["m10"] - xg * g["m00"]) / a
        dyg = (g["m01"] - yg * g["m00"]) / a
        mu20, mu02 = m["m20"] - xg * m["m10"], m["m02"] - yg * m["m01"]
        mu11 = m["m11"] - xg * m["m01"]
        dmu20 = g["m20"] - dxg * m["m10"] - xg * g["m10"]
        dmu02 = g["m02"] - dyg * m["m01"] - yg * g["m01"]
        dmu11 = g["m11"] - dxg * m["m01"] - xg * g["m01"]
        num, den = 2.0 * mu11, mu20 - mu02
        dalpha = 0.5 * (den * 2.0 * dmu11 - num * (dmu20 - dmu02)) / (num * num + den * den)
        fx, fy = self.focal.tolist()
        ds = np.vstack((fx * dxg, fy * dyg, fx * fy * g["m00"], dalpha))  # (4, 2N)
        X, Y, Z = P.T
        n = len(P)
        proj = np.zeros((n, 2, n, 3))
        i = np.arange(n)
        proj[i, 0, i, 0] = 1.0 / Z
        proj[i, 0, i, 2] = -X / Z**2
        proj[i, 1, i, 1] = 1.0 / Z
        proj[i, 1, i, 2] = -Y / Z**2
        return ds @ proj.reshape(2 * n, 3 * n)

    def interaction_matrix(self, P: ArrayLike) -> np.ndarray:
        """``L`` (4, 6), ``ṡ = L [v_c; ω_c]``: Chaumette's closed form (module docs), the plane
        ``1/Z = A x + B y + C`` through the camera-frame vertices. Units: px/m, px/rad (rows 1
        and 2), px²/m, px²/rad (row 3), rad/m, rad/rad (row 4)."""
        x, y, P = self._normalized(P)
        a, xg, yg, mu = _central(_raw_moments(x, y))
        # the target's plane n·P = d in the camera frame: 1/Z = (n_x x + n_y y + n_z)/d
        X, Y, Z = P.T  # Newell's normal, Σ P_k × P_{k+1}: any three vertices may be collinear
        X1, Y1, Z1 = (np.concatenate((c[1:], c[:1])) for c in (X, Y, Z))
        normal = np.array(
            (((Y - Y1) * (Z + Z1)).sum(), ((Z - Z1) * (X + X1)).sum(), ((X - X1) * (Y + Y1)).sum())
        )
        normal /= math.sqrt(float(normal @ normal))
        d = float(normal @ P.mean(axis=0))
        A, B, C = (normal / d).tolist()
        inv_zg = A * xg + B * yg + C
        n20, n02, n11 = mu["20"] / a, mu["02"] / a, mu["11"] / a
        L_xg = (-inv_zg, 0.0, xg * inv_zg + 4 * (A * n20 + B * n11), xg * yg + 4 * n11,
                -(1 + xg * xg + 4 * n20), yg)  # fmt: skip
        L_yg = (0.0, -inv_zg, yg * inv_zg + 4 * (A * n11 + B * n02), 1 + yg * yg + 4 * n02,
                -xg * yg - 4 * n11, -xg)  # fmt: skip
        L_a = (-a * A, -a * B, a * (3 * inv_zg - C), 3 * a * yg, -3 * a * xg, 0.0)
        m20, m02, m11 = mu["20"], mu["02"], mu["11"]
        delta = (m20 - m02) ** 2 + 4 * m11 * m11
        ca = m11 * (m20 + m02) / delta
        cb = (2 * m11 * m11 + m02 * (m02 - m20)) / delta
        cc = (2 * m11 * m11 + m20 * (m20 - m02)) / delta
        cd = 5 * (mu["12"] * (m20 - m02) + m11 * (mu["03"] - mu["21"])) / delta
        ce = 5 * (mu["21"] * (m02 - m20) + m11 * (mu["30"] - mu["12"])) / delta
        a_wx = -cb * xg + ca * yg + cd
        a_wy = ca * xg - cc * yg + ce
        L_alpha = (ca * A + cb * B, -cc * A - ca * B, -A * a_wy + B * a_wx, a_wx, a_wy, -1.0)
        fx, fy = self.focal.tolist()
        return np.array((L_xg, L_yg, L_a, L_alpha)) * np.array([[fx], [fy], [fx * fy], [1.0]])


FEATURE_MODELS.register("moments", ImageMoments)
