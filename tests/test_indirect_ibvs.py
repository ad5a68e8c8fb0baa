"""IndirectAdaptiveIBVS: u̇ without image velocity, the Lyapunov identity (43), errors."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers import (
    ControllerContext,
    FeatureInput,
    IndirectAdaptiveIBVS,
    ParameterError,
    SingularJacobianError,
)
from vservo.model.camera import Camera, rotation_from_sequence
from vservo.model.kinematic_regressors import CameraOnly
from vservo.model.reference import SumOfSines
from vservo.model.robot import Robot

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


def inputs(robot, camera, reference, t, q, v) -> FeatureInput:
    _, p_v, a_dot = measure(robot, camera, q, v)
    return FeatureInput.sphere(q, v, p_v[:2], p_v[2], a_dot, *reference(t))


def u_dot_by_directional_difference(ctrl, robot, camera, reference, t, x, q, v, h=1e-6):
    """[U(t + h, x + h ẋ) − U(t − h, x − h ẋ)] / 2h along the known rates (math.md §4)."""
    _, x_dot, _ = ctrl.compute(t, x, inputs(robot, camera, reference, t, q, v))
    _, p_v, a_dot = measure(robot, camera, q, v)
    us = []
    for sign in (1.0, -1.0):
        ts, qs, xs = t + sign * h, q + sign * h * v, x + sign * h * x_dot
        p_d = reference(ts)
        # u depends on the area, not on the centroid: move a along its measured rate.
        inp = FeatureInput.sphere(qs, v, p_v[:2], p_v[2] + sign * h * a_dot, a_dot, *p_d)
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


# --------------------------------------------------------------------------- options (issue 3)
UR5_CAMERA = Camera(
    np.array([600.0, 590.0]),
    np.array([5.0, -3.0]),
    rotation_from_sequence([("x", 170.0), ("z", 20.0)]),
    np.array([0.4, 0.1, 1.5]),
)
UR5_Q = np.array([0.3, -1.2, 1.6, -1.9, -1.5, 0.2])
NULLSPACE = {
    "type": "joint_centering",
    "gain": [1.0, 0.5, 2.0, 1.0, 1.0, 3.0],
    "q_center": [0.1] * 6,
}
DAMPED = {"type": "damped", "lambda": [20.0, 30.0, 50.0]}
HADAMARD = {"type": "hadamard", "min_ratio": 0.999}  # always active: exercises the projection


def ur5_controller(ur5, **options):
    rng = np.random.default_rng(4)
    tp, tz = CameraOnly(ur5).true_parameters(UR5_CAMERA, BETA)
    a_perp = tp + 3.0 * rng.standard_normal(6)
    a_z = tz + 0.02 * rng.standard_normal(3)
    ctrl = IndirectAdaptiveIBVS(
        a_perp.tolist(),
        a_z.tolist(),
        "camera_only",
        p_xyo0=[0.0, 0.0],
        gamma_perp=[0.3, 0.2, 0.3, 0.4, 0.3, 0.2],
        gamma_z=1e-4,
        principal_point=[5.0, -3.0],
        **options,
    )
    ctrl.configure(ControllerContext(ur5))
    return ctrl


OPTION_CASES = {
    "ur5_nullspace": ("ur5", {"nullspace": NULLSPACE}),
    "ur5_damped": ("ur5", {"safeguard": DAMPED}),
    "ur5_hadamard": ("ur5", {"safeguard": HADAMARD}),
    "ur5_all": ("ur5", {"nullspace": NULLSPACE, "safeguard": [DAMPED, HADAMARD]}),
    "paper_damped": ("paper", {"safeguard": DAMPED}),
    "paper_hadamard": ("paper", {"safeguard": HADAMARD}),
    "paper_damped_hadamard_on_bound": ("paper", {"safeguard": [HADAMARD, DAMPED]}),
}


def option_case(case, paper_robot, ur5):
    robot_name, options = OPTION_CASES[case]
    rng = np.random.default_rng(8)
    if robot_name == "ur5":
        robot, camera, q = ur5, UR5_CAMERA, UR5_Q
        ctrl = ur5_controller(ur5, **options)
        _kin, p_v, _ = measure(robot, camera, q, np.zeros(6))
        x = np.concatenate([p_v[:2] + np.array([3.0, -2.0]), ctrl.initial_state()[2:]])
    else:
        robot, camera = paper_robot, paper_camera()
        q = PAPER_Q0 + np.array([0.1, 0.05, -0.1])
        ctrl = make_paper_controller(robot, **options)
        a_perp = np.array([-5.67, -4.35, 9.82, 7.53])
        if case.endswith("on_bound"):
            a_perp = a_perp / np.linalg.norm(a_perp) * 28.28
        x = np.concatenate([[205.0, 3.0], a_perp, [0.027, 0.021]])
    v = 0.4 * rng.standard_normal(robot.n)
    if "hadamard" in case:  # find a state where the update would lower the ratio
        reference = paper_reference()
        inp = inputs(robot, camera, reference, 0.37, q, v)
        for _ in range(50):
            if ctrl.compute(0.37, x, inp)[2]["projection_ratio"] == 1:
                break
            x = x.copy()
            x[:2] = inp.p_xy + rng.normal(0.0, 300.0, 2)  # flips the sign of e_xy − e_o
            if not case.endswith("on_bound"):
                x[2:] *= 1 + 0.05 * rng.standard_normal(x.size - 2)
        else:
            raise AssertionError("no state with an active ratio projection found")
    return robot, camera, ctrl, q, v, x


@pytest.mark.parametrize("case", sorted(OPTION_CASES))
def test_u_dot_matches_directional_difference_with_options(case, paper_robot, ur5):
    robot, camera, ctrl, q, v, x = option_case(case, paper_robot, ur5)
    reference = paper_reference()
    t = 0.37
    ref, _x_dot, diag = ctrl.compute(t, x, inputs(robot, camera, reference, t, q, v))
    if "hadamard" in case:
        assert diag["projection_ratio"] == 1
    if case.endswith("on_bound"):
        assert diag["projection_perp"] != 0
    fd = u_dot_by_directional_difference(ctrl, robot, camera, reference, t, x, q, v)
    np.testing.assert_allclose(ref.u_dot, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_nullspace_task_keeps_the_image_task_and_moves_in_the_null_space(ur5):
    reference = paper_reference()
    plain = ur5_controller(ur5)
    task = ur5_controller(ur5, nullspace=NULLSPACE)
    x = np.concatenate([[3.0, -2.0], plain.initial_state()[2:]])
    inp = inputs(ur5, UR5_CAMERA, reference, 0.2, UR5_Q, np.zeros(6))
    u0 = plain.compute(0.2, x, inp)[0].u
    u1 = task.compute(0.2, x, inp)[0].u
    # Ĵ* of the controller, column by column (eq. 31): Ĵ* e_j = (u with ν = e_j ...) — use the
    # fact that both solve Ĵ* u = ν: the difference is in the null space of Ĵ*.
    B_perp, B_z, _, _ = plain.regressor_.tensors(UR5_Q, np.zeros(6))
    a_perp, a_z = x[2:8], x[8:]
    Jp, jz = np.einsum("p,ipn->in", a_perp, B_perp), a_z @ B_z
    sa = inp.a**0.5
    rox, roy = x[0] - 5.0, x[1] + 3.0
    J_hat = np.vstack([sa * (Jp[0] - rox * jz), sa * (Jp[1] - roy * jz), -2 * inp.a * sa * jz])
    np.testing.assert_allclose(J_hat @ (u1 - u0), 0.0, atol=1e-9 * np.abs(J_hat).max())
    z = np.array(NULLSPACE["gain"]) * (np.array(NULLSPACE["q_center"]) - UR5_Q)
    P = np.eye(6) - np.linalg.pinv(J_hat) @ J_hat
    np.testing.assert_allclose(u1 - u0, P @ z, rtol=1e-8, atol=1e-10)


def test_hadamard_projection_does_not_lower_the_ratio_through_the_estimates(ur5, paper_robot):
    reference = paper_reference()
    for case in ("ur5_hadamard", "paper_hadamard"):
        robot, camera, ctrl, q, v, x = option_case(case, paper_robot, ur5)
        inp = inputs(robot, camera, reference, 0.37, q, v)
        _, x_dot, diag = ctrl.compute(0.37, x, inp)

        def ratio(a_hat, ctrl=ctrl, x=x, inp=inp):
            return ctrl.compute(0.37, np.concatenate([x[:2], a_hat]), inp)[2]["jacobian_ratio"]

        h = 1e-6
        slope = (ratio(x[2:] + h * x_dot[2:]) - ratio(x[2:] - h * x_dot[2:])) / (2 * h)
        assert abs(slope) < 1e-6 * (1 + np.abs(x_dot[2:]).max())
        assert diag["projection_ratio"] == 1


def test_damped_inverse_survives_a_singular_estimate(paper_robot):
    reference = paper_reference()
    x = np.concatenate([[210.0, 0.0], np.zeros(4), [0.027, 0.021]])  # â⊥ = 0: Ĵ* rank 1
    inp = inputs(paper_robot, paper_camera(), reference, 0.1, PAPER_Q0, np.zeros(3))
    ctrl = make_paper_controller(paper_robot, bounds_perp=None, safeguard=DAMPED)
    ref, _, diag = ctrl.compute(0.1, x, inp)
    assert np.all(np.isfinite(ref.u)) and np.all(np.isfinite(ref.u_dot))
    assert diag["jacobian_ratio"] < 1e-12  # the undamped estimate is singular


def test_options_off_keep_the_paper_law(paper_robot):
    """Explicit ``None`` options are the paper's law, bit for bit."""
    reference = paper_reference()
    a = make_paper_controller(paper_robot)
    b = make_paper_controller(paper_robot, nullspace=None, safeguard=None)
    assert not b.extended_ and b.min_ratio_ is None
    x = np.concatenate([[205.0, 3.0], [-5.67, -4.35, 9.82, 7.53], [0.027, 0.021]])
    inp = inputs(paper_robot, paper_camera(), reference, 0.5, PAPER_Q0, np.full(3, 0.1))
    (u0, ud0), xd0, _ = a.compute(0.5, x, inp)
    (u1, ud1), xd1, _ = b.compute(0.5, x, inp)
    assert np.array_equal(u0, u1) and np.array_equal(ud0, ud1) and np.array_equal(xd0, xd1)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"nullspace": {"type": "joint_centering", "gain": 1.0}}, "n > 3"),
        ({"nullspace": {"type": "posture"}}, "joint_centering"),
        ({"safeguard": {"type": "damped", "lambda": -1.0}}, "lambda"),
        ({"safeguard": {"type": "hadamard", "min_ratio": 2.0}}, "min_ratio"),
        ({"safeguard": {"type": "clip"}}, "damped"),
    ],
)
def test_bad_options_are_named(paper_robot, options, message):
    with pytest.raises(ParameterError, match=message) as info:
        make_paper_controller(paper_robot, **options)
    assert info.value.param == next(iter(options))


def test_check_controller_with_options(ur5, paper_robot):
    from vservo.testing import check_controller

    params = dict(
        parameterization={"type": "paper_3r", "placement": "above"},
        a_perp0=[-5.67, -4.35, 9.82, 7.53],
        a_z0=[0.027, 0.021],
        p_xyo0=[210.0, 0.0],
        safeguard=[DAMPED, {"type": "hadamard", "min_ratio": 0.05}],
    )
    passed = check_controller(IndirectAdaptiveIBVS, paper_robot, params)
    assert "options" in passed  # every documented value, area_rate: model among them
    ctrl = IndirectAdaptiveIBVS(
        [58.0, 0, 0, 0, -58.0, 0], [0, 0, -0.1], nullspace=NULLSPACE, safeguard=DAMPED
    )
    check_controller(ctrl, ur5)


def test_model_area_rate_replaces_the_measured_one(paper_robot):
    """area_rate: model uses ȧ ≈ −2 a^{3/2} ĵ_z θ̇ from the estimate, whatever is measured."""
    camera, reference = paper_camera(), paper_reference()
    q = PAPER_Q0 + np.array([0.1, 0.05, -0.1])
    v = np.array([0.3, -0.2, 0.4])
    x = np.concatenate([[205.0, 3.0], [-5.67, -4.35, 9.82, 7.53], [0.027, 0.021]])
    inp = inputs(paper_robot, camera, reference, 0.4, q, v)
    model = make_paper_controller(paper_robot, area_rate="model")
    measured = make_paper_controller(paper_robot)
    B_z = model.regressor_.tensors(q, v)[1]
    a_dot_model = -2.0 * inp.a**1.5 * float((x[6:] @ B_z) @ v)
    rates = (np.array([np.nan, np.nan, r]) for r in (123.0, a_dot_model))
    wrong, modelled = (inp._replace(s_rate=r) for r in rates)
    ref_model, xd_model, _ = model.compute(0.4, x, wrong)
    ref_meas, xd_meas, _ = measured.compute(0.4, x, modelled)
    np.testing.assert_allclose(ref_model.u_dot, ref_meas.u_dot, rtol=1e-12)
    np.testing.assert_array_equal(ref_model.u, ref_meas.u)
    np.testing.assert_array_equal(xd_model, xd_meas)
    assert not np.allclose(ref_model.u_dot, measured.compute(0.4, x, inp)[0].u_dot)
    with pytest.raises(ParameterError) as info:
        make_paper_controller(paper_robot, area_rate="filtered")
    assert info.value.param == "area_rate"


def test_paper_scenario_converges_with_the_model_area_rate():
    from vservo.experiments.experiment import load_experiment
    from vservo.simulation.integrators import make_integrator

    exp = load_experiment()
    exp.kinematic.set_params(area_rate="model")
    exp.integrator = make_integrator("adaptive")
    s = exp.run().summary
    assert s["stop_reason"] is None
    assert s["rms_exy_window"] <= 0.5 and s["rms_ea_window"] <= 0.15
