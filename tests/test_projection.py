"""Projection (eq. 34-36): tangent updates on the bounds, untouched inside."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers.projection import project_update


@pytest.mark.parametrize("weighted", [False, True])
def test_outer_bound_update_is_tangent_and_only_when_pushing_out(weighted):
    rng = np.random.default_rng(0)
    gamma = np.diag(rng.uniform(0.1, 3.0, 4)) if weighted else None
    for _ in range(50):
        a = rng.standard_normal(4)
        a *= 10.0 * (1 + 1e-12) / np.linalg.norm(a)
        g = rng.standard_normal(4)
        out, active = project_update(a, g, 2.0, 10.0, gamma)
        if a @ g > 0:
            assert active == 1
            assert abs(a @ out) < 1e-12 * np.linalg.norm(g)
        else:
            assert active == 0
            assert out is g


def test_inner_bound_and_interior():
    a = np.array([1.0, 0.0])
    out, active = project_update(a, np.array([-1.0, 2.0]), 1.0, 5.0)
    assert active == -1
    np.testing.assert_allclose(out, [0.0, 2.0])
    out, active = project_update(np.array([3.0, 0.0]), np.array([-1.0, 2.0]), 1.0, 5.0)
    assert active == 0


def test_gamma_weighted_projection_keeps_lyapunov_decrease():
    """On the outer bound with ‖a_true‖ ≤ ā: ãᵀΓ⁻¹Λ_Γ(Γφ) ≤ ãᵀφ (math.md §3)."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        gamma = np.diag(rng.uniform(0.1, 5.0, 3))
        a = rng.standard_normal(3)
        a *= 4.0 / np.linalg.norm(a)
        a_true = rng.standard_normal(3)
        a_true *= rng.uniform(0.0, 4.0) / np.linalg.norm(a_true)
        phi = rng.standard_normal(3)
        out, _active = project_update(a, gamma @ phi, 0.5, 4.0, gamma)
        a_tilde = a - a_true
        assert a_tilde @ np.linalg.solve(gamma, out) <= a_tilde @ phi + 1e-12
