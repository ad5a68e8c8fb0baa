"""SlotineLiAdaptive: passivity identity V̇_d = −σᵀK_Dσ along the true closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers import ControllerContext, DynamicInput, ParameterError, SlotineLiAdaptive
from vservo.dynamic_regressors import make_dynamic_regressor
from vservo.robot import Robot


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
