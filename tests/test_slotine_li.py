"""SlotineLiAdaptive: passivity identity V̇_d = −σᵀK_Dσ along the true closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers import ControllerContext, DynamicInput, ParameterError, SlotineLiAdaptive
from vservo.model.dynamic_regressors import make_dynamic_regressor
from vservo.model.robot import Robot


def mass_matrix_rate(robot: Robot, q, v, h=1e-6):
    return (robot.mass_matrix(q + h * v) - robot.mass_matrix(q - h * v)) / (2 * h)


@pytest.mark.parametrize(("source", "regressor"), [("paper_3r", "paper_3r"), ("ur5", "base")])
def test_storage_function_derivative_is_minus_sigma_kd_sigma(source, regressor):
    robot = Robot.load(source)
    rng = np.random.default_rng(2)
    n = robot.n
    reg = make_dynamic_regressor(regressor, robot)
    a_true = reg.true_parameters(robot)
    d = reg.n_params
    ctrl = SlotineLiAdaptive(a_true * 1.1, reg, K_D=np.diag(rng.uniform(1, 3, n)), gamma_d=0.5)
    ctrl.configure(ControllerContext(robot))
    for _ in range(10):
        q = rng.uniform(-1.5, 1.5, n)
        v, u, u_dot = rng.standard_normal((3, n))
        a_hat = a_true + 0.3 * rng.standard_normal(d)
        tau, a_dot, diag = ctrl.compute(0.0, a_hat, DynamicInput(q, v, u, u_dot))
        sigma = diag["sigma"]
        qdd = robot.forward_dynamics(q, v, tau)
        sigma_dot = qdd - u_dot
        M = robot.mass_matrix(q)
        M_dot = mass_matrix_rate(robot, q, v)
        a_tilde = a_hat - a_true
        V_dot = sigma @ M @ sigma_dot + 0.5 * sigma @ M_dot @ sigma + a_tilde @ (a_dot / 0.5)
        expected = -sigma @ ctrl.K_D_ @ sigma
        assert V_dot == pytest.approx(expected, rel=1e-6, abs=1e-6)


def test_bad_gain_is_named():
    robot = Robot.load("paper_3r")
    with pytest.raises(ParameterError) as info:
        SlotineLiAdaptive([0.1] * 6, "paper_3r", K_D=[1.0, -1.0, 1.0]).configure(
            ControllerContext(robot)
        )
    assert info.value.param == "K_D"
    with pytest.raises(ParameterError) as info:
        SlotineLiAdaptive([0.1] * 6, "inertia").configure(ControllerContext(robot))
    assert info.value.param == "regressor"


def _bounded(robot: Robot, regressor: str, bandwidth: float | None, gamma=0.5):
    reg = make_dynamic_regressor(regressor, robot)
    ctrl = SlotineLiAdaptive(
        reg.true_parameters(robot), reg, K_D=2.0, gamma_d=gamma, adaptation_bandwidth=bandwidth
    )
    ctrl.configure(ControllerContext(robot))
    return ctrl, reg


@pytest.mark.parametrize(("source", "regressor"), [("paper_3r", "paper_3r"), ("panda", "base")])
def test_adaptation_bandwidth_scales_the_update_by_the_loop_frequency(source, regressor):
    """``â̇_d = ρ (−Γ_d Y_dᵀσ)``, ``ρ = 1 / (1 + ω²/ω_max²)``, ``ω² = tr(M⁻¹ Y Γ Yᵀ)``."""
    robot = Robot.load(source)
    rng = np.random.default_rng(5)
    n = robot.n
    plain, reg = _bounded(robot, regressor, None)
    bounded, _ = _bounded(robot, regressor, 40.0)
    a_hat = reg.true_parameters(robot) * 1.2
    rhos = []
    for scale in (0.01, 1.0, 30.0):  # slow to fast motion and reference rates
        q = rng.uniform(-1.0, 1.0, n)
        v, u, u_dot = rng.standard_normal((3, n)) * scale
        inp = DynamicInput(q, v, u, u_dot)
        tau0, rate0, _ = plain.compute(0.0, a_hat, inp)
        tau1, rate1, diag = bounded.compute(0.0, a_hat, inp)
        Y = reg.regressor(q, v, u, u_dot)
        M = robot.mass_matrix(q)
        omega2 = np.trace(np.linalg.solve(M, Y @ (0.5 * np.eye(reg.n_params)) @ Y.T))
        rho = 1.0 / (1.0 + omega2 / 40.0**2)
        # the torque law is the paper's (the plain arm's through the O(n) tree kernel, the
        # bounded one's through the formed regressor: equal to rounding)
        np.testing.assert_allclose(tau1, tau0, rtol=1e-12, atol=1e-12 * np.abs(tau0).max())
        np.testing.assert_allclose(diag["adaptation_scale"], rho, rtol=1e-10)
        np.testing.assert_allclose(rate1, rho * rate0, rtol=1e-10, atol=1e-14)
        rhos.append(rho)
    assert rhos[0] > rhos[1] > rhos[2] and rhos[2] < 0.1 * rhos[0]  # the faster, the smaller


def test_with_a_bounded_bandwidth_the_storage_rate_gains_the_unmatched_term():
    """The Lyapunov argument fails by exactly ``(1 − ρ) σᵀ Y_d ã_d`` (not sign-definite):
    ``V̇_d = −σᵀK_Dσ + (1 − ρ) σᵀY_dã_d`` along the true closed loop."""
    robot = Robot.load("paper_3r")
    rng = np.random.default_rng(8)
    ctrl, reg = _bounded(robot, "paper_3r", 5.0)
    a_true = reg.true_parameters(robot)
    signs = set()
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, 3)
        v, u, u_dot = rng.standard_normal((3, 3)) * 3.0
        a_hat = a_true + 0.3 * rng.standard_normal(reg.n_params)
        tau, a_dot, diag = ctrl.compute(0.0, a_hat, DynamicInput(q, v, u, u_dot))
        sigma, rho = diag["sigma"], diag["adaptation_scale"]
        sigma_dot = robot.forward_dynamics(q, v, tau) - u_dot
        M, M_dot = robot.mass_matrix(q), mass_matrix_rate(robot, q, v)
        a_tilde = a_hat - a_true
        V_dot = sigma @ M @ sigma_dot + 0.5 * sigma @ M_dot @ sigma + a_tilde @ (a_dot / 0.5)
        Y = reg.regressor(q, v, u, u_dot)
        unmatched = (1.0 - rho) * sigma @ Y @ a_tilde
        expected = -sigma @ ctrl.K_D_ @ sigma + unmatched
        assert V_dot == pytest.approx(expected, rel=1e-6, abs=1e-6)
        signs.add(bool(unmatched > 0))
    assert signs == {True, False}  # the extra term takes both signs: no V̇ ≤ 0 claim


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), float("inf"), "fast"])
def test_a_bad_bandwidth_is_named(bad):
    with pytest.raises(ParameterError) as info:
        SlotineLiAdaptive([0.1] * 6, "paper_3r", adaptation_bandwidth=bad).configure(
            ControllerContext(Robot.load("paper_3r"))
        )
    assert info.value.param == "adaptation_bandwidth"
