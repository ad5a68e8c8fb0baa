"""Shared pieces of the IBVS kinematic loops: a believed camera, the right inverse and its rate.

Right inverse of a 3×n feature Jacobian ``A`` (n ≥ 3) and its time derivative along known
rates, used by every kinematic loop of the family (``u = A⁺ ν``):

    n = 3:  u = A⁻¹ ν,                  u̇ = A⁻¹ (ν̇ − Ȧ u)
    n > 3:  w = (A Aᵀ)⁻¹ ν,  u = Aᵀ w,   u̇ = Ȧᵀ w + A⁺ (ν̇ − Ȧ u − A Ȧᵀ w)

(the minimum-norm solution, Remark 3 of the paper).
"""

from __future__ import annotations

import math

import numpy as np

from vservo.controllers.base import ParameterError, SingularJacobianError
from vservo.controllers.gains import as_vector
from vservo.controllers.linalg import inverse3, matvec3
from vservo.model.camera import Camera, CameraError, SphereTarget, rotation_from_sequence

__all__ = ["believed_beta", "believed_camera", "parse_rotation", "right_inverse_and_rate"]


def parse_rotation(value, name: str = "rotation") -> np.ndarray:
    """A rotation from ``[[axis, degrees], ...]`` (composed left to right) or a 3×3 matrix."""
    if (
        isinstance(value, (list, tuple))
        and value
        and all(
            isinstance(r, (list, tuple)) and len(r) == 2 and isinstance(r[0], str) for r in value
        )
    ):
        try:
            return rotation_from_sequence([(str(a), float(d)) for a, d in value], degrees=True)
        except (CameraError, TypeError, ValueError) as exc:
            raise ParameterError(name, str(exc)) from exc
    try:
        R = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(
            name, f"expected [[axis, degrees], ...] or a 3x3 matrix, got {value!r}"
        ) from exc
    if R.shape != (3, 3):
        raise ParameterError(
            name, f"expected [[axis, degrees], ...] or a 3x3 matrix, got shape {R.shape}"
        )
    return R


def believed_camera(focal, principal_point, rotation, position) -> Camera:
    """The controller's camera model, with parameter errors named."""
    focal_v = np.asarray(focal, dtype=float)
    if focal_v.ndim == 0:
        focal_v = np.array([float(focal_v)] * 2)
    focal_v = as_vector(focal_v, 2, "focal")
    pp = as_vector(principal_point, 2, "principal_point")
    pos = as_vector(position, 3, "position")
    R = parse_rotation(rotation)
    try:
        return Camera(focal_v, pp, R, pos)
    except CameraError as exc:
        raise ParameterError(exc.key or "rotation", str(exc)) from exc


def believed_beta(beta, radius, camera: Camera) -> float:
    """β from exactly one of ``beta`` [1/(m·px)] or ``radius`` [m]."""
    try:
        target = SphereTarget(
            radius=None if radius is None else float(radius),
            beta=None if beta is None else float(beta),
        )
    except (CameraError, TypeError, ValueError) as exc:
        raise ParameterError("beta" if beta is not None else "radius", str(exc)) from exc
    value = target.beta_for(camera)
    if not (math.isfinite(value) and value > 0):
        raise ParameterError("beta", f"must be finite and > 0, got {value}")
    return value


def singular_model_error(t: float, ratio: float, tol: float) -> SingularJacobianError:
    """The stop of a loop whose feature Jacobian model's Hadamard ratio fell below ``tol``."""
    return SingularJacobianError(
        f"feature Jacobian model singular at t = {t:.4f} s (Hadamard ratio {ratio:.2e} < {tol:.0e})"
    )


def kernel_feature_inputs(inp) -> tuple:
    """``(p_xy, a, ȧ, p_d, ṗ_d, p̈_d)`` of a sphere loop's input as the planar-camera kernels
    read them (C-contiguous float64 arrays, floats)."""
    f64 = np.ascontiguousarray
    return (
        f64(inp.p_xy, dtype=float),
        float(inp.a),
        float(inp.a_dot),
        f64(inp.p_d, dtype=float),
        f64(inp.p_d_dot, dtype=float),
        f64(inp.p_d_ddot, dtype=float),
    )


def right_inverse_and_rate(
    A: np.ndarray,
    A_dot: np.ndarray,
    nu: tuple[float, float, float],
    nu_dot: tuple[float, float, float],
    t: float,
    tol: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """``u = A⁺ν`` and ``u̇`` (module docstring) and the Hadamard ratio of ``A`` (``AAᵀ``).

    Raises :class:`SingularJacobianError` when the ratio is below ``tol``.
    """
    n = A.shape[1]
    M = A if n == 3 else A @ A.T
    inv, ratio = inverse3(M)
    if not ratio >= tol:
        raise singular_model_error(t, ratio, tol)
    if n == 3:
        u = matvec3(inv, *nu)
        r0, r1, r2 = (A_dot @ u).tolist()
        u_dot = matvec3(inv, nu_dot[0] - r0, nu_dot[1] - r1, nu_dot[2] - r2)
        return u, u_dot, ratio
    w = matvec3(inv, *nu)
    u = A.T @ w
    Adt_w = A_dot.T @ w
    r0, r1, r2 = (A_dot @ u + A @ Adt_w).tolist()
    u_dot = Adt_w + A.T @ matvec3(inv, nu_dot[0] - r0, nu_dot[1] - r1, nu_dot[2] - r2)
    return u, u_dot, ratio
