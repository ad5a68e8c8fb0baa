"""VelocityServo: ideal (σ̇ = −σ/τ_min) and first-order-lag (θ̈ = (u − θ̇)/T) servos."""

from __future__ import annotations

import numpy as np
import pytest
from dynamic_helpers import assert_cascade_converged, paper_cascade, random_states

from vservo.controllers import ControllerContext, DynamicInput, ParameterError, VelocityServo
from vservo.controllers.registry import resolve
from vservo.model.robot import Robot
from vservo.testing import check_controller


@pytest.fixture(scope="module", params=["paper_3r", "ur5"])
def robot(request) -> Robot:
    return Robot.load(request.param)


def test_registered_and_stateless():
    assert resolve("dynamic", "velocity_servo") is VelocityServo
    assert VelocityServo().get_params() == {"time_constant": 0.0, "tau_min": 0.01}


def test_ideal_servo_tracks_the_reference_acceleration(robot):
    ctrl = VelocityServo(0.0, tau_min=0.02)
    ctrl.configure(ControllerContext(robot))
    for q, v, u, u_dot in random_states(robot, 10):
        tau, x_dot, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        M, C, g = robot.mass_matrix(q), robot.coriolis_matrix(q, v), robot.gravity(q)
        np.testing.assert_allclose(tau, M @ (u_dot - (v - u) / 0.02) + C @ v + g, atol=1e-9)
        qdd = robot.forward_dynamics(q, v, tau)
        np.testing.assert_allclose(qdd - u_dot, -diag["sigma"] / 0.02, rtol=1e-8, atol=1e-8)
        assert x_dot.shape == (0,)
    # σ = 0: θ̈ = u̇ exactly (θ̇ = u is preserved)
    tau, _, _ = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, u, u, u_dot))
    np.testing.assert_allclose(robot.forward_dynamics(q, u, tau), u_dot, rtol=1e-8, atol=1e-8)


def test_lagged_servo_is_first_order(robot):
    ctrl = VelocityServo(time_constant=0.05)
    ctrl.configure(ControllerContext(robot))
    for q, v, u, u_dot in random_states(robot, 10, seed=4):
        tau, _, _ = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        qdd = robot.forward_dynamics(q, v, tau)
        np.testing.assert_allclose(qdd, (u - v) / 0.05, rtol=1e-8, atol=1e-8)
        # the lagged servo sees the command only, not its rate
        tau2, _, _ = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, 10 * u_dot))
        np.testing.assert_array_equal(tau, tau2)


@pytest.mark.parametrize(
    ("params", "name"),
    [
        ({"time_constant": -0.1}, "time_constant"),
        ({"tau_min": 0.0}, "tau_min"),
        ({"time_constant": "fast"}, "time_constant"),
    ],
)
def test_bad_parameters_are_named(params, name):
    with pytest.raises(ParameterError) as info:
        VelocityServo(**params).configure(ControllerContext(Robot.load("paper_3r")))
    assert info.value.param == name


def test_ideal_servo_cascade_converges():
    result = paper_cascade("velocity_servo", {})
    assert_cascade_converged(result, exy=1.0, ea=0.3, sigma=1e-6)


def test_lagged_servo_cascade_converges():
    result = paper_cascade("velocity_servo", {"time_constant": 0.01})
    assert_cascade_converged(result, exy=1.0, ea=0.3, sigma=0.01)


@pytest.mark.parametrize("time_constant", [0.0, 0.02])
def test_passes_the_conformance_checker(time_constant):
    assert "purity" in check_controller(VelocityServo, params={"time_constant": time_constant})
