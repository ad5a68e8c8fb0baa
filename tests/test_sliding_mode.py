"""SlidingMode: the law, the boundary layer, the sliding inequality, the cascade."""

from __future__ import annotations

import numpy as np
import pytest
from dynamic_helpers import (
    PAPER_A_D0,
    assert_cascade_converged,
    paper_cascade,
    random_states,
    storage_rate,
)

from vservo.controllers import ControllerContext, DynamicInput, ParameterError, SlidingMode
from vservo.controllers.registry import resolve
from vservo.model.dynamic_regressors import make_dynamic_regressor
from vservo.model.robot import Robot
from vservo.testing import check_controller


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.load("paper_3r")


def configured(robot, **params) -> SlidingMode:
    ctrl = SlidingMode(**{"a_d0": PAPER_A_D0, "regressor": "paper_3r", **params})
    ctrl.configure(ControllerContext(robot))
    return ctrl


def test_registered_and_stateless(robot):
    assert resolve("dynamic", "sliding_mode") is SlidingMode
    ctrl = configured(robot)
    assert ctrl.state_blocks() == [] and ctrl.initial_state().shape == (0,)
    np.testing.assert_allclose(ctrl.delta_, 0.5 * np.abs(PAPER_A_D0))  # default bounds


def test_law_against_an_independent_computation(robot):
    """τ = Y â₀ − K_D σ − ρ ∘ sat(σ/ε) with ρ_i = Σ_j |Y_ij| Δ_j + η, finite everywhere."""
    delta = np.array([0.05, 0.1, 0.01, 0.01, 2.0, 0.2])
    K_D = np.diag([1.0, 2.0, 0.5])
    eps = np.array([0.05, 0.1, 0.2])
    ctrl = configured(robot, K_D=K_D, delta=delta, eta=0.3, epsilon=eps)
    reg = make_dynamic_regressor("paper_3r", robot)
    for q, v, u, u_dot in random_states(robot, 20):
        tau, x_dot, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        Y = reg.regressor(q, v, u, u_dot)
        sigma = v - u
        rho = np.array([sum(abs(Y[i, j]) * delta[j] for j in range(6)) + 0.3 for i in range(3)])
        sat = np.array([max(-1.0, min(1.0, sigma[i] / eps[i])) for i in range(3)])
        expected = Y @ np.array(PAPER_A_D0) - K_D @ sigma - rho * sat
        assert np.all(np.isfinite(tau)) and x_dot.shape == (0,)
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(diag["switching_gain"], rho, rtol=1e-12)


def test_boundary_layer(robot):
    """Outside the layer the switching term is ±ρ; inside it is linear, ρ σ/ε; at σ = 0 none."""
    ctrl = configured(robot, K_D=1e-9, eta=0.5, epsilon=0.1)
    q, u, u_dot = np.array([0.2, -0.5, 1.0]), np.array([0.1, -0.2, 0.3]), np.zeros(3)
    base, _, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, u, u, u_dot))
    nominal = make_dynamic_regressor("paper_3r", robot).regressor(q, u, u, u_dot) @ PAPER_A_D0
    np.testing.assert_allclose(base, nominal, atol=1e-12)  # σ = 0: no switching, no damping
    for scale, inside in ((0.05, True), (0.5, False), (5.0, False)):
        sigma = scale * np.array([1.0, -1.0, 0.5])
        v = u + sigma
        tau, _, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        Y = make_dynamic_regressor("paper_3r", robot).regressor(q, v, u, u_dot)
        switching = Y @ PAPER_A_D0 - tau - 1e-9 * sigma
        expected = diag["switching_gain"] * (sigma / 0.1 if inside else np.sign(sigma))
        np.testing.assert_allclose(switching, expected, rtol=1e-9, atol=1e-12)


def test_sliding_inequality_outside_the_layer(robot):
    """With Δ_j ≥ |â₀,j − a_j| and every |σ_i| ≥ ε: d/dt ½σᵀMσ ≤ −σᵀK_Dσ − η Σ|σ_i|."""
    reg = make_dynamic_regressor("paper_3r", robot)
    a_true = reg.true_parameters(robot)
    delta = np.abs(np.array(PAPER_A_D0) - a_true) * 1.01
    eta, eps = 0.2, 0.02
    ctrl = configured(robot, K_D=2.0, delta=delta, eta=eta, epsilon=eps)
    checked = 0
    for q, v, u, u_dot in random_states(robot, 40, seed=3):
        sigma = v - u
        if np.any(np.abs(sigma) < eps):
            continue
        tau, _, _ = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        rate = storage_rate(robot, q, v, tau, u_dot)(sigma)
        bound = -2.0 * sigma @ sigma - eta * np.abs(sigma).sum()
        assert rate <= bound + 1e-6 * (1 + abs(bound))
        checked += 1
    assert checked >= 20


@pytest.mark.parametrize(
    ("params", "name"),
    [({"delta": -1.0}, "delta"), ({"eta": 0.0}, "eta"), ({"epsilon": [0.1, 0.0, 0.1]}, "epsilon")],
)
def test_bad_parameters_are_named(robot, params, name):
    with pytest.raises(ParameterError) as info:
        configured(robot, **params)
    assert info.value.param == name


def test_cascade_converges_on_the_paper_scenario():
    result = paper_cascade("sliding_mode", {"a_d0": PAPER_A_D0, "regressor": "paper_3r"})
    assert_cascade_converged(result, exy=1.0, ea=0.4, sigma=0.02)


def test_passes_the_conformance_checker():
    assert "purity" in check_controller(
        SlidingMode, params={"a_d0": PAPER_A_D0, "regressor": "paper_3r"}
    )
