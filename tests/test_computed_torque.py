"""ComputedTorque: rnea law, σ̇ = −K_v σ exactly with nominal = plant, the cascade."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from dynamic_helpers import assert_cascade_converged, paper_cascade, random_states

from vservo.controllers import ComputedTorque, ControllerContext, DynamicInput, ParameterError
from vservo.controllers.registry import resolve
from vservo.model.robot import Robot
from vservo.testing import check_controller


@pytest.fixture(scope="module", params=["paper_3r", "ur5"])
def robot(request) -> Robot:
    return Robot.load(request.param)


def test_registered_and_stateless():
    assert resolve("dynamic", "computed_torque") is ComputedTorque
    assert ComputedTorque().param_names() == ["K_v"]


def test_law_against_mass_coriolis_gravity(robot):
    """τ = M(u̇ − K_v σ) + C(q, θ̇) θ̇ + g from CRBA, the Coriolis matrix and g separately."""
    K_v = np.diag(np.linspace(3.0, 8.0, robot.n))
    ctrl = ComputedTorque(K_v)
    ctrl.configure(ControllerContext(robot))
    for q, v, u, u_dot in random_states(robot, 10):
        tau, x_dot, _ = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        M, C, g = robot.mass_matrix(q), robot.coriolis_matrix(q, v), robot.gravity(q)
        expected = M @ (u_dot - K_v @ (v - u)) + C @ v + g
        assert np.all(np.isfinite(tau)) and x_dot.shape == (0,)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)


def test_sigma_dot_is_minus_kv_sigma_with_nominal_equal_plant(robot):
    ctrl = ComputedTorque(7.0)
    ctrl.configure(ControllerContext(robot))
    for q, v, u, u_dot in random_states(robot, 10, seed=1):
        tau, _, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
        sigma_dot = robot.forward_dynamics(q, v, tau) - u_dot
        np.testing.assert_allclose(sigma_dot, -7.0 * diag["sigma"], rtol=1e-8, atol=1e-8)


def test_a_wrong_nominal_model_breaks_the_identity():
    plant = Robot.load("paper_3r")
    model = plant.model.copy()
    model.inertias[3] = pin.Inertia(
        2.0 * model.inertias[3].mass, model.inertias[3].lever, model.inertias[3].inertia
    )
    nominal = Robot(model, plant.target_frame)
    ctrl = ComputedTorque(7.0)
    ctrl.configure(ControllerContext(nominal))
    q, v, u, u_dot = next(random_states(plant, 1))
    tau, _, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, u_dot))
    sigma_dot = plant.forward_dynamics(q, v, tau) - u_dot
    assert np.abs(sigma_dot + 7.0 * diag["sigma"]).max() > 1e-2


def test_bad_gain_is_named():
    with pytest.raises(ParameterError) as info:
        ComputedTorque([1.0, -1.0, 1.0]).configure(ControllerContext(Robot.load("paper_3r")))
    assert info.value.param == "K_v"


def test_cascade_isolates_the_kinematic_loop():
    """σ → 0 to rounding: the image errors are those of the kinematic loop alone."""
    result = paper_cascade("computed_torque", {"K_v": 10.0})
    assert_cascade_converged(result, exy=1.0, ea=0.3, sigma=1e-9)


def test_cascade_survives_the_papers_120_degree_prior():
    result = paper_cascade("computed_torque", {"K_v": 10.0}, duration=8.0, mild=False)
    assert_cascade_converged(result, exy=1.0, ea=0.3, sigma=1e-9)


def test_passes_the_conformance_checker():
    assert "purity" in check_controller(ComputedTorque, params={"K_v": 5.0})
