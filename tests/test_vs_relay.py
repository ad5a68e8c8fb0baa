"""VSRelayAdaptive: the relay law, its bounds, the passivity inequality, the cascade."""

from __future__ import annotations

import numpy as np
import pytest
from dynamic_helpers import assert_cascade_converged, paper_cascade, random_states, storage_rate

from vservo.controllers import ControllerContext, DynamicInput, ParameterError, VSRelayAdaptive
from vservo.controllers.registry import resolve
from vservo.model.dynamic_regressors import make_dynamic_regressor
from vservo.model.robot import Robot
from vservo.testing import check_controller

A_BAR = [0.3, 0.4, 0.02, 0.02, 15.0, 0.8]  # > |a_d| = [0.15, 0.264, 0.01, 0.0104, 9.93, 0.392]


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.load("paper_3r")


def configured(robot, **params) -> VSRelayAdaptive:
    ctrl = VSRelayAdaptive(**{"a_bar": A_BAR, "regressor": "paper_3r", **params})
    ctrl.configure(ControllerContext(robot))
    return ctrl


def test_registered_and_stateless(robot):
    assert resolve("dynamic", "vs_relay") is VSRelayAdaptive
    assert configured(robot).state_blocks() == []


def test_law_against_an_independent_computation(robot):
    """â_j = −ā_j tanh((Yᵀσ)_j/ε), τ = Y â − K_D σ; â stays inside (−ā, ā)."""
    ctrl = configured(robot, K_D=[1.0, 2.0, 3.0], epsilon=0.05)
    reg = make_dynamic_regressor("paper_3r", robot)
    for q, v, u, u_dot in random_states(robot, 20):
        tau, x_dot, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        Y, sigma = reg.regressor(q, v, u, u_dot), v - u
        s = Y.T @ sigma
        a_hat = np.array([-A_BAR[j] * np.tanh(s[j] / 0.05) for j in range(6)])
        np.testing.assert_allclose(diag["a_relay"], a_hat, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(tau, Y @ a_hat - np.diag([1.0, 2.0, 3.0]) @ sigma, atol=1e-12)
        assert np.all(np.isfinite(tau)) and x_dot.shape == (0,)
        assert np.all(np.abs(diag["a_relay"]) <= A_BAR)
        assert np.all(diag["a_relay"] * s <= 0.0)  # a relay opposes its switching function


def test_small_epsilon_approaches_the_sign_relay(robot):
    ctrl = configured(robot, epsilon=1e-9)
    reg = make_dynamic_regressor("paper_3r", robot)
    q, v, u, u_dot = next(random_states(robot, 1, seed=5))
    _, _, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
    s = reg.regressor(q, v, u, u_dot).T @ (v - u)
    np.testing.assert_allclose(diag["a_relay"], -np.array(A_BAR) * np.sign(s))


def test_passivity_inequality(robot):
    """ā_j > |a_j|: d/dt ½σᵀMσ ≤ −σᵀK_Dσ − Σ(ā_j − |a_j|)|s_j| + 0.279 ε Σ ā_j."""
    reg = make_dynamic_regressor("paper_3r", robot)
    a_true = reg.true_parameters(robot)
    eps = 0.05
    ctrl = configured(robot, K_D=2.0, epsilon=eps)
    for q, v, u, u_dot in random_states(robot, 30, seed=7):
        tau, _, _ = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        sigma = v - u
        s = reg.regressor(q, v, u, u_dot).T @ sigma
        rate = storage_rate(robot, q, v, tau, u_dot)(sigma)
        bound = (
            -2.0 * sigma @ sigma
            - (np.array(A_BAR) - np.abs(a_true)) @ np.abs(s)
            + 0.279 * eps * sum(A_BAR)
        )
        assert rate <= bound + 1e-6 * (1 + abs(bound))


@pytest.mark.parametrize(
    ("params", "name"),
    [
        ({"a_bar": [1.0] * 5}, "a_bar"),
        ({"a_bar": 0.0}, "a_bar"),
        ({"epsilon": -1.0}, "epsilon"),
        ({"regressor": "nope"}, "regressor"),
    ],
)
def test_bad_parameters_are_named(robot, params, name):
    with pytest.raises(ParameterError) as info:
        configured(robot, **params)
    assert info.value.param == name


def test_cascade_converges_on_the_paper_scenario():
    """Practical convergence: the smoothed relays leave a residual σ = O(ε), so the image
    errors settle to a small bounded residual (8 s; ≈ 1.3 px, 0.6 px over the last second)."""
    result = paper_cascade(
        "vs_relay", {"a_bar": A_BAR, "regressor": "paper_3r", "K_D": 2.0, "epsilon": 0.01}, 8.0
    )
    assert_cascade_converged(result, exy=2.0, ea=1.0, sigma=0.06)


def test_passes_the_conformance_checker():
    assert "purity" in check_controller(
        VSRelayAdaptive, params={"a_bar": A_BAR, "regressor": "paper_3r"}
    )
