"""PDGravity: τ = −K_D σ + g, its storage identity, the cascade."""

from __future__ import annotations

import numpy as np
import pytest
from dynamic_helpers import assert_cascade_converged, paper_cascade, random_states, storage_rate

from vservo.controllers import ControllerContext, DynamicInput, ParameterError, PDGravity
from vservo.controllers.registry import resolve
from vservo.model.robot import Robot
from vservo.testing import check_controller


@pytest.fixture(scope="module", params=["paper_3r", "ur5"])
def robot(request) -> Robot:
    return Robot.load(request.param)


def test_registered_and_stateless():
    assert resolve("dynamic", "pd_gravity") is PDGravity
    assert PDGravity().state_blocks() == []


def test_law_and_storage_identity(robot):
    """τ = −K_D σ + g(q); along the plant d/dt ½σᵀMσ = −σᵀK_Dσ − σᵀ(M u̇ + C u)."""
    K_D = np.diag(np.linspace(1.0, 4.0, robot.n))
    ctrl = PDGravity(K_D)
    ctrl.configure(ControllerContext(robot))
    for q, v, u, u_dot in random_states(robot, 10):
        tau, x_dot, _ = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        sigma = v - u
        assert np.all(np.isfinite(tau)) and x_dot.shape == (0,)
        np.testing.assert_allclose(tau, robot.gravity(q) - K_D @ sigma, atol=1e-12)
        M, C = robot.mass_matrix(q), robot.coriolis_matrix(q, v)
        expected = -sigma @ K_D @ sigma - sigma @ (M @ u_dot + C @ u)
        assert storage_rate(robot, q, v, tau, u_dot)(sigma) == pytest.approx(
            expected, rel=1e-6, abs=1e-6
        )


def test_holds_still_against_gravity(robot):
    ctrl = PDGravity(3.0)
    ctrl.configure(ControllerContext(robot))
    q, zero = np.full(robot.n, 0.3), np.zeros(robot.n)
    tau, _, _ = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, zero, zero, zero))
    np.testing.assert_allclose(robot.forward_dynamics(q, zero, tau), zero, atol=1e-9)


def test_bad_gain_is_named():
    with pytest.raises(ParameterError) as info:
        PDGravity(-1.0).configure(ControllerContext(Robot.load("paper_3r")))
    assert info.value.param == "K_D"


def test_cascade_converges_on_the_paper_scenario():
    """No feedforward: σ = O(K_D⁻¹(M u̇ + C u)) stays, so the errors are a bounded residual.
    K_D is per joint (the 3R's last link is light: M's smallest eigenvalue ≈ 0.0096 kg·m²)."""
    result = paper_cascade("pd_gravity", {"K_D": [5.0, 5.0, 0.5]})
    assert_cascade_converged(result, exy=1.5, ea=0.5, sigma=0.03)


def test_passes_the_conformance_checker():
    assert "purity" in check_controller(PDGravity, params={"K_D": [5.0, 5.0, 0.5]})
