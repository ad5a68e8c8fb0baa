"""CalibratedIBVS: conformance, u̇ vs directional difference, convergence, negative control."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from kinematic_scenarios import (
    BETA,
    FOCAL,
    PAPER_Q0,
    configured,
    inputs,
    measure,
    paper_camera,
    paper_config,
    paper_reference,
    run_config,
    u_dot_by_directional_difference,
)

from vservo.controllers import CalibratedIBVS, ParameterError
from vservo.controllers.registry import resolve
from vservo.experiments.experiment import load_experiment
from vservo.model.camera import Camera, rotation_from_sequence
from vservo.model.robot import Robot
from vservo.testing import check_controller

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper_3r_calibrated.yaml"


def belief(phi_deg: float = 0.0, **overrides) -> dict:
    params = dict(
        focal=[FOCAL, FOCAL],
        rotation=[["x", 180.0], ["z", float(phi_deg)]],
        position=[0.0, 0.0, 1.0],
        beta=BETA,
    )
    params.update(overrides)
    return params


@pytest.fixture(scope="module")
def paper_robot() -> Robot:
    return Robot.load("paper_3r")


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.05])


UR5_Q = np.array([0.3, -1.2, 1.6, -1.9, -1.5, 0.2])
UR5_CAMERA = Camera(
    np.array([600.0, 590.0]),
    np.array([5.0, -3.0]),
    rotation_from_sequence([("x", 170.0), ("z", 20.0)]),
    np.array([0.4, 0.1, 1.5]),
)
UR5_BELIEF = dict(
    focal=[600.0, 590.0],
    principal_point=[5.0, -3.0],
    rotation=[["x", 170.0], ["z", 20.0]],
    position=[0.4, 0.1, 1.5],
    beta=BETA,
)


@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
def test_check_controller(interaction, paper_robot):
    assert resolve("kinematic", "calibrated_ibvs") is CalibratedIBVS
    check_controller(CalibratedIBVS, paper_robot, belief(interaction=interaction))


def test_check_controller_on_ur5(ur5):
    check_controller(CalibratedIBVS(**UR5_BELIEF), ur5)


def test_true_camera_current_interaction_inverts_the_true_jacobian(paper_robot, ur5):
    reference = paper_reference()
    for robot, camera, params, q in (
        (paper_robot, paper_camera(), belief(), PAPER_Q0 + 0.1),
        (ur5, UR5_CAMERA, UR5_BELIEF, UR5_Q),
    ):
        ctrl = configured(CalibratedIBVS, robot, **params)
        inp = inputs(robot, camera, reference, 0.3, q, np.zeros(robot.n))
        u = ctrl.compute(0.3, np.zeros(0), inp)[0].u
        kin, p_v, _ = measure(robot, camera, q, np.zeros(robot.n))
        J_star = camera.feature_jacobian(kin.p, kin.J, BETA)
        nu = inp.p_d_dot - 2.0 * (p_v - inp.p_d)
        np.testing.assert_allclose(J_star @ u, nu, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
@pytest.mark.parametrize("case", ["paper_true", "paper_misaligned", "ur5_pseudo_inverse"])
def test_u_dot_matches_directional_difference(case, interaction, paper_robot, ur5):
    """With the true camera, u̇ is the exact derivative along the true image velocity; with a
    wrong belief it is the derivative along the controller's own model of it."""
    rng = np.random.default_rng(7)
    reference = paper_reference()
    if case == "ur5_pseudo_inverse":
        robot, camera, params, q = ur5, UR5_CAMERA, UR5_BELIEF, UR5_Q
    else:
        robot, camera, q = paper_robot, paper_camera(), PAPER_Q0 + np.array([0.1, 0.05, -0.1])
        params = belief(0.0 if case == "paper_true" else 40.0)
    ctrl = configured(CalibratedIBVS, robot, **dict(params, interaction=interaction))
    v = 0.4 * rng.standard_normal(robot.n)
    t = 0.37
    inp = inputs(robot, camera, reference, t, q, v)
    kin, _, _ = measure(robot, camera, q, v)
    if case == "paper_misaligned":
        # the controller's model of the image velocity at the measured features: Ĵ*(θ, p_v) θ̇
        S = np.array([[1, 0, -inp.p_xy[0]], [0, 1, -inp.p_xy[1]]]) * inp.a**0.5
        p_xy_dot = S @ (ctrl.M_ @ kin.J @ v)
    else:
        p_xy_dot = camera.feature_jacobian(kin.p, kin.J, BETA)[:2] @ v
    ref = ctrl.compute(t, np.zeros(0), inp)[0]
    fd = u_dot_by_directional_difference(ctrl, reference, t, np.zeros(0), inp, p_xy_dot)
    np.testing.assert_allclose(ref.u_dot, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def _run(phi_deg, interaction="current", duration=10.0):
    data = paper_config("calibrated_ibvs", belief(phi_deg, interaction=interaction), duration)
    data["simulation"] = {"duration": duration, "integrator": "adaptive", "metrics_window": 5.0}
    return run_config(data).summary


@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
def test_true_camera_converges(interaction):
    s = _run(0.0, interaction)
    assert s["stop_reason"] is None
    assert s["rms_exy_window"] < 1e-3 and abs(s["rms_ea_window"]) < 1e-3  # measured ≈ 4e-5 px
    assert s["peak_exy"] < 5.0  # the initial error, 3.9 px


def test_misalignment_degrades_then_fails():
    """30°: bounded but a steady tracking error (≈ 7.5 px, the rotated feedforward);
    120° (the paper's prior): no convergence — the run leaves the valid region."""
    s30 = _run(30.0)
    assert s30["stop_reason"] is None
    assert 2.0 < s30["rms_exy_window"] < 15.0
    s120 = _run(120.0)
    assert not s120["converged"]
    assert s120["stop_reason"] is not None or s120["rms_exy_window"] > 20.0


def test_bad_parameters_are_named(paper_robot):
    cases = [
        (dict(interaction="median"), "interaction"),
        (dict(rotation=[[1, 0, 0], [0, 1, 0], [0, 0, 2]]), "rotation"),
        (dict(rotation=[["w", 10.0]]), "rotation"),
        (dict(focal=[-1.0, 2.0]), "focal"),
        (dict(radius=0.01), "beta"),  # both beta and radius
        (dict(K_k=-1.0), "K_k"),
    ]
    for override, param in cases:
        with pytest.raises(ParameterError) as info:
            configured(CalibratedIBVS, paper_robot, **belief(**override))
        assert info.value.param == param, override
    ctrl = configured(CalibratedIBVS, paper_robot, **belief(beta=None, radius=0.0097))
    assert ctrl.beta_ == pytest.approx(0.1, rel=2e-3)


def test_config_runs():
    exp = load_experiment(CONFIG)
    assert isinstance(exp.kinematic, CalibratedIBVS)
    exp.duration = 1.0
    assert exp.run().summary["stop_reason"] is None


@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
@pytest.mark.parametrize("case", ["paper_misaligned", "ur5_pseudo_inverse"])
def test_the_compiled_loop_is_the_python_reference(case, interaction, paper_robot, ur5):
    """The kernel (vservo._kernels.calibrated_ibvs) against compute_reference at random
    states: n = 3 (L inverted) and n = 6 (L⁺ and its rate), every interaction."""
    pytest.importorskip("vservo._kernels", reason="the compiled kernels are not built")
    rng = np.random.default_rng(11)
    reference = paper_reference()
    if case == "ur5_pseudo_inverse":
        robot, camera, params, q0 = ur5, UR5_CAMERA, UR5_BELIEF, UR5_Q
    else:
        robot, camera, params, q0 = paper_robot, paper_camera(), belief(40.0), PAPER_Q0
    ctrl = configured(CalibratedIBVS, robot, **dict(params, interaction=interaction))
    for _ in range(20):
        q = q0 + 0.1 * rng.standard_normal(robot.n)
        v = 0.4 * rng.standard_normal(robot.n)
        t = float(rng.uniform(0.0, 10.0))
        inp = inputs(robot, camera, reference, t, q, v)
        (ref, x_dot, diag), (ref_p, x_dot_p, diag_p) = (
            ctrl.compute(t, np.zeros(0), inp),
            ctrl.compute_reference(t, np.zeros(0), inp),
        )
        for fast, python in ((ref.u, ref_p.u), (ref.u_dot, ref_p.u_dot)):
            np.testing.assert_allclose(fast, python, rtol=1e-9, atol=1e-9 * np.abs(python).max())
        assert x_dot.size == x_dot_p.size == 0
        assert diag["jacobian_ratio"] == pytest.approx(diag_p["jacobian_ratio"], rel=1e-12)


def test_the_compiled_loop_stops_on_a_singular_jacobian_as_the_reference_does(paper_robot):
    from vservo.controllers import SingularJacobianError

    ctrl = configured(CalibratedIBVS, paper_robot, **belief(0.0), singular_tol=0.999)
    inp = inputs(paper_robot, paper_camera(), paper_reference(), 0.5, PAPER_Q0, np.zeros(3))
    messages = []
    for compute in (ctrl.compute, ctrl.compute_reference):
        with pytest.raises(SingularJacobianError) as err:
            compute(0.5, np.zeros(0), inp)
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "singular at t = 0.5000 s" in messages[0]
