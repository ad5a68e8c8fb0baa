"""IndirectAdaptiveIBVS: u̇ without image velocity, the Lyapunov identity (43), errors."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.camera import Camera, rotation_from_sequence
from vservo.controllers import (
    ControllerContext,
    IndirectAdaptiveIBVS,
    KinematicInput,
    ParameterError,
    SingularJacobianError,
)
from vservo.kinematic_regressors import CameraOnly
from vservo.reference import SumOfSines
from vservo.robot import Robot

BETA = 0.1
PAPER_Q0 = np.array([0.0, -np.pi / 4, np.pi / 2])


@pytest.fixture(scope="module")
def paper_robot() -> Robot:
    return Robot.load("paper_3r")


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.05])


def paper_camera(phi_deg: float = 0.0) -> Camera:
    return Camera(
        focal=np.array([581.816, 581.816]),
        principal_point=np.zeros(2),
        rotation=rotation_from_sequence([("x", 180.0), ("z", phi_deg)]),
        position=np.array([0.0, 0.0, 1.0]),
    )


def paper_reference() -> SumOfSines:
    return SumOfSines(
        offset=[210.0, -60.0, 95.0],
        amplitude=[[30.0, 30.0, 3.0], [30.0, 30.0, 0.0]],
        omega=[[np.pi / 5, np.pi / 5, 0.1], [1.5 * np.pi / 5, 1.5 * np.pi / 5, 0.0]],
        phase=[[0.0, 1.6, 0.0], [0.0, 1.6, 0.0]],
    )


def make_paper_controller(robot, **overrides) -> IndirectAdaptiveIBVS:
    params = dict(
        parameterization={"type": "paper_3r", "placement": "above"},
        a_perp0=[-5.67, -4.35, 9.82, 7.53],
        a_z0=[0.027, 0.021],
        p_xyo0=[210.0, 0.0],
        K_k=2.0,
        K_o=4.0,
        gamma_perp=[0.6, 0.6, 0.2, 0.2],
        gamma_z=[3e-6, 6e-6],
        bounds_perp=[2.0, 28.28],
        bounds_z=[0.03, 0.13],
    )
    params.update(overrides)
    ctrl = IndirectAdaptiveIBVS(**params)
    ctrl.configure(ControllerContext(robot))
    return ctrl


def measure(robot, camera, q, v):
    kin = robot.target_kinematics(q, v, robot.new_data(), jacobian=True)
    p_v, a_dot = camera.measure(kin.p, kin.p_dot, BETA)
    return kin, p_v, a_dot


def inputs(robot, camera, reference, t, q, v) -> KinematicInput:
    _, p_v, a_dot = measure(robot, camera, q, v)
    return KinematicInput(q, v, p_v[:2], p_v[2], a_dot, *reference(t))


def u_dot_by_directional_difference(ctrl, robot, camera, reference, t, x, q, v, h=1e-6):
    """[U(t + h, x + h ẋ) − U(t − h, x − h ẋ)] / 2h along the known rates (math.md §4)."""
    _, x_dot, _ = ctrl.compute(t, x, inputs(robot, camera, reference, t, q, v))
    _, p_v, a_dot = measure(robot, camera, q, v)
    us = []
    for sign in (1.0, -1.0):
        ts, qs, xs = t + sign * h, q + sign * h * v, x + sign * h * x_dot
        p_d = reference(ts)
        # u depends on the area, not on the centroid: move a along its measured rate.
        inp = KinematicInput(qs, v, p_v[:2], p_v[2] + sign * h * a_dot, a_dot, *p_d)
        us.append(ctrl.compute(ts, xs, inp)[0].u)
    return (us[0] - us[1]) / (2 * h)


@pytest.mark.parametrize("case", ["paper_3r", "ur5_pseudo_inverse", "paper_on_bound"])
def test_u_dot_closed_form_matches_directional_difference(case, paper_robot, ur5):
    rng = np.random.default_rng(3)
    reference = paper_reference()
    if case == "ur5_pseudo_inverse":
        robot = ur5
        q = np.array([0.3, -1.2, 1.6, -1.9, -1.5, 0.2])
        camera = Camera(
            np.array([600.0, 590.0]),
            np.array([5.0, -3.0]),
            rotation_from_sequence([("x", 170.0), ("z", 20.0)]),
            np.array([0.4, 0.1, 1.5]),
        )
        tp, tz = CameraOnly(robot).true_parameters(camera, BETA)
        a_perp = tp + 3.0 * rng.standard_normal(6)
        a_z = tz + 0.02 * rng.standard_normal(3)
        ctrl = IndirectAdaptiveIBVS(
            a_perp, a_z, "camera_only", p_xyo0=[0.0, 0.0], gamma_perp=0.3, gamma_z=1e-4
        )
        ctrl.configure(ControllerContext(robot))
        _kin, p_v, _ = measure(robot, camera, q, np.zeros(6))
        x = np.concatenate([p_v[:2] + np.array([3.0, -2.0]), a_perp, a_z])
    else:
        robot, camera = paper_robot, paper_camera()
        q = PAPER_Q0 + np.array([0.1, 0.05, -0.1])
        ctrl = make_paper_controller(robot)
        a_perp = np.array([-5.67, -4.35, 9.82, 7.53])
        if case == "paper_on_bound":  # ‖â⊥‖ = ā: the projection is active
            a_perp = a_perp / np.linalg.norm(a_perp) * 28.28
        x = np.concatenate([[205.0, 3.0], a_perp, [0.027, 0.021]])
    v = 0.4 * rng.standard_normal(robot.n)
    t = 0.37
    ref, _x_dot, diag = ctrl.compute(t, x, inputs(robot, camera, reference, t, q, v))
    if case == "paper_on_bound":
        assert diag["projection_perp"] != 0
    fd = u_dot_by_directional_difference(ctrl, robot, camera, reference, t, x, q, v)
    np.testing.assert_allclose(ref.u_dot, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def lyapunov_check(robot, camera, ctrl, regressor_true, rng):
    """Return (V̇ from the dynamics, the right-hand side of (43)) at a random state."""
    reference = paper_reference()
    n = robot.n
    q = PAPER_Q0 + 0.15 * rng.standard_normal(n) if n == 3 else ctrl_q(robot, rng)
    v = 0.5 * rng.standard_normal(n)
    t = float(rng.uniform(0, 10))
    kin, p_v, _ = measure(robot, camera, q, v)
    a_perp_true, a_z_true = regressor_true
    a_true = np.concatenate([a_perp_true, a_z_true])
    a_hat = a_true * (1 + 0.2 * rng.standard_normal(a_true.size))
    x = np.concatenate([p_v[:2] + rng.normal(0, 5, 2), a_hat])
    inp = inputs(robot, camera, reference, t, q, v)
    ref, x_dot, _ = ctrl.compute(t, x, inp)
    u = ref.u
    sigma = v - u  # the dynamic loop's error: θ̇ = u + σ
    J_star = camera.feature_jacobian(kin.p, kin.J, BETA)
    p_d, p_d_dot, _ = reference(t)
    e_v = p_v - p_d
    e_o = x[:2] - p_v[:2]
    p_v_dot = J_star @ (u + sigma)
    omega1 = J_star @ sigma
    e_v_dot = p_v_dot - p_d_dot
    e_o_dot = x_dot[:2] - p_v_dot[:2]
    a_tilde = a_hat - a_true
    gam = ctrl.gamma_
    V_dot = e_v @ e_v_dot + e_o @ e_o_dot + a_tilde @ np.linalg.solve(gam, x_dot[2:])
    K_k, K_o = ctrl.K_k_, ctrl.K_o_
    rhs = -e_v @ K_k @ e_v - e_o @ K_o @ e_o + (e_v - np.r_[e_o, 0.0]) @ omega1
    return V_dot, rhs


def ctrl_q(robot, rng):
    return np.array([0.3, -1.2, 1.6, -1.9, -1.5, 0.2]) + 0.1 * rng.standard_normal(robot.n)


@pytest.mark.parametrize("placement", ["above", "below"])
def test_lyapunov_identity_holds_for_corrected_law(paper_robot, placement):
    rng = np.random.default_rng(11)
    R_seq = [("x", 180.0), ("z", 25.0)] if placement == "above" else [("z", 25.0)]
    position = [0.0, 0.0, 1.0] if placement == "above" else [0.0, 0.0, -1.0]
    camera = Camera(
        np.array([581.816] * 2), np.zeros(2), rotation_from_sequence(R_seq), np.array(position)
    )
    ctrl = make_paper_controller(
        paper_robot,
        parameterization={"type": "paper_3r", "placement": placement},
        bounds_perp=None,
        bounds_z=None,
        gamma_perp=[0.5, 0.7, 0.2, 0.3],
        gamma_z=[3e-3, 6e-3],
    )
    truth = ctrl.regressor_.true_parameters(camera, BETA, paper_robot)
    for _ in range(20):
        V_dot, rhs = lyapunov_check(paper_robot, camera, ctrl, truth, rng)
        assert V_dot == pytest.approx(rhs, rel=1e-9, abs=1e-9 * max(1.0, abs(rhs)))


def test_lyapunov_identity_holds_on_ur5_with_pseudo_inverse(ur5):
    rng = np.random.default_rng(5)
    camera = Camera(
        np.array([600.0, 590.0]),
        np.array([5.0, -3.0]),
        rotation_from_sequence([("x", 170.0), ("z", 20.0)]),
        np.array([0.4, 0.1, 1.5]),
    )
    truth = CameraOnly(ur5).true_parameters(camera, BETA)
    ctrl = IndirectAdaptiveIBVS(
        truth[0],
        truth[1],
        "camera_only",
        p_xyo0=[0, 0],
        gamma_perp=0.3,
        gamma_z=1e-3,
        principal_point=[5.0, -3.0],
    )
    ctrl.configure(ControllerContext(ur5))
    for _ in range(10):
        V_dot, rhs = lyapunov_check(ur5, camera, ctrl, truth, rng)
        assert V_dot == pytest.approx(rhs, rel=1e-8, abs=1e-8 * max(1.0, abs(rhs)))


def test_printed_az_law_leaves_a_residual(paper_robot):
    rng = np.random.default_rng(11)
    camera = paper_camera(25.0)
    ctrl = make_paper_controller(
        paper_robot,
        az_law="printed",
        bounds_perp=None,
        bounds_z=None,
        gamma_perp=[0.5, 0.7, 0.2, 0.3],
        gamma_z=[3e-3, 6e-3],
    )
    truth = ctrl.regressor_.true_parameters(camera, BETA, paper_robot)
    residuals = []
    for _ in range(20):
        V_dot, rhs = lyapunov_check(paper_robot, camera, ctrl, truth, rng)
        residuals.append(abs(V_dot - rhs) / max(1.0, abs(rhs)))
    assert max(residuals) > 1e-3


def test_singular_estimate_stops_with_reason(paper_robot):
    ctrl = make_paper_controller(paper_robot, bounds_perp=None)
    reference = paper_reference()
    x = np.concatenate([[210.0, 0.0], np.zeros(4), [0.027, 0.021]])  # â⊥ = 0: Ĵ* rank 1
    inp = inputs(paper_robot, paper_camera(), reference, 0.1, PAPER_Q0, np.zeros(3))
    with pytest.raises(SingularJacobianError, match=r"singular at t = 0\.1000"):
        ctrl.compute(0.1, x, inp)


@pytest.mark.parametrize(
    ("override", "param"),
    [
        ({"K_k": -1.0}, "K_k"),
        ({"K_k": [[2, 0, 0.5], [0, 2, 0], [0.5, 0, 2]]}, "K_k"),
        ({"K_o": [[1, 2], [3, 4]]}, "K_o"),
        ({"a_perp0": [1.0, 2.0]}, "a_perp0"),
        ({"bounds_z": [0.2, 0.1]}, "bounds_z"),
        ({"projection": "sphere"}, "projection"),
        ({"az_law": "new"}, "az_law"),
        ({"parameterization": "nonsense"}, "parameterization"),
        ({"singular_tol": 2.0}, "singular_tol"),
    ],
)
def test_bad_parameters_are_named(paper_robot, override, param):
    with pytest.raises(ParameterError) as info:
        make_paper_controller(paper_robot, **override)
    assert info.value.param == param


def test_observer_starts_at_measurement_by_default(paper_robot):
    ctrl = IndirectAdaptiveIBVS([-5.67, -4.35, 9.82, 7.53], [0.027, 0.021], "paper_3r")
    ctrl.configure(ControllerContext(paper_robot, initial_features=np.array([213.9, 0.0, 100.0])))
    assert ctrl.state_blocks()[0].initial.tolist() == [213.9, 0.0]
