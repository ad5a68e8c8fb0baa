"""DirectMRACIBVS: conformance, matching, u̇ vs directional difference, convergence for
|φ − φ0| < 90°, and the negative control φ0 = 120° (the paper's prior)."""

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

from vservo.controllers import DirectMRACIBVS, ParameterError
from vservo.controllers.direct_mrac_ibvs import mrac_true_parameters
from vservo.controllers.planar_camera import planar_gain
from vservo.controllers.registry import resolve
from vservo.experiments.experiment import load_experiment
from vservo.model.camera import Camera, rotation_from_sequence
from vservo.model.robot import Robot
from vservo.testing import check_controller

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper_3r_direct_mrac.yaml"
NOMINAL = dict(focal=500.0, beta=0.08)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.load("paper_3r")


@pytest.mark.parametrize("placement", ["above", "below"])
def test_check_controller(robot, placement):
    assert resolve("kinematic", "direct_mrac_ibvs") is DirectMRACIBVS
    check_controller(DirectMRACIBVS, robot, dict(NOMINAL, phi0=30.0, placement=placement))


def test_check_controller_on_ur5():
    ur5 = Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.05])
    check_controller(DirectMRACIBVS(**NOMINAL), ur5)


@pytest.mark.parametrize(("placement", "phi", "phi0"), [("above", 0.0, 30.0), ("below", 50.0, 0.0)])
def test_matching_parameters_give_the_reference_model(robot, placement, phi, phi0):
    """With ϑ = ϑ* and p_f = p_xy the image moves exactly as ṗ_xy = ν_xy, ȧ = ν_a."""
    if placement == "above":
        camera = paper_camera(phi)
    else:
        camera = Camera(
            np.array([FOCAL, FOCAL]),
            np.zeros(2),
            rotation_from_sequence([("z", phi)]),
            np.array([0.0, 0.0, -1.0]),
        )
    ctrl = configured(
        DirectMRACIBVS, robot, **NOMINAL, phi0=phi0, placement=placement, p_f0=[0.0, 0.0]
    )
    truth = ctrl.true_state(robot, camera, BETA)
    reference = paper_reference()
    q = PAPER_Q0 + np.array([0.1, 0.05, -0.1])
    inp = inputs(robot, camera, reference, 0.4, q, np.zeros(3))
    x = np.concatenate([inp.p_xy, truth["theta1"], truth["theta2"], truth["theta_a"]])
    u = ctrl.compute(0.4, x, inp)[0].u
    kin, p_v, _ = measure(robot, camera, q, np.zeros(3))
    p_v_dot = camera.feature_jacobian(kin.p, kin.J, BETA) @ u
    nu = inp.p_d_dot - 2.0 * (p_v - inp.p_d)
    np.testing.assert_allclose(p_v_dot, nu, rtol=1e-9, atol=1e-9)


def test_sdu_factor_is_positive_definite_iff_cos_delta_positive():
    for delta in (0.0, 30.0, 80.0, 100.0, 120.0, -60.0):
        K0 = planar_gain(paper_camera(delta), BETA, 0.0, "above")
        u12 = (K0[0, 1] - K0[1, 0]) / K0[0, 0]
        S = K0 @ np.linalg.inv([[1.0, u12], [0.0, 1.0]])
        np.testing.assert_allclose(S, S.T, atol=1e-9)
        assert (np.linalg.eigvalsh(S).min() > 0) == (np.cos(np.radians(delta)) > 0)
        assert u12 == pytest.approx(-2 * np.tan(np.radians(-delta)), abs=1e-9)  # K0 ∝ R2(−δ)
    assert mrac_true_parameters(58.0 * np.eye(2), 0.1)["theta2"][1] == pytest.approx(1 / 58.0)


def test_u_dot_matches_directional_difference(robot):
    rng = np.random.default_rng(1)
    reference = paper_reference()
    camera = paper_camera(20.0)
    ctrl = configured(DirectMRACIBVS, robot, **NOMINAL, phi0=10.0, p_f0=[0.0, 0.0])
    for _ in range(3):
        q = PAPER_Q0 + 0.1 * rng.standard_normal(3)
        v = 0.4 * rng.standard_normal(3)
        x = ctrl.initial_state() * (1 + 0.2 * rng.standard_normal(12))
        t = float(rng.uniform(0, 10))
        inp = inputs(robot, camera, reference, t, q, v)
        x[:2] = inp.p_xy + rng.normal(0, 3, 2)
        # u depends on the filtered centroid (a state), not on p_xy: no image velocity needed
        ref = ctrl.compute(t, x, inp)[0]
        fd = u_dot_by_directional_difference(ctrl, reference, t, x, inp)
        np.testing.assert_allclose(ref.u_dot, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def _run(phi0, duration=20.0):
    data = paper_config("direct_mrac_ibvs", dict(NOMINAL, phi0=float(phi0)), duration)
    data["simulation"] = {"duration": duration, "integrator": "adaptive", "metrics_window": 5.0}
    return run_config(data).summary


def test_converges_with_a_30_degree_prior_error_and_wrong_intrinsics():
    # true φ = 0, fα = 581.8, β = 0.1; nominal φ0 = 30°, fα̂ = 500, β̂ = 0.08
    s = _run(30.0)
    assert s["stop_reason"] is None and s["converged"]
    assert s["rms_exy_window"] < 1.0  # measured 0.36 px
    assert abs(s["rms_ea_window"]) < 0.05  # measured 0.006 px²
    assert s["peak_exy"] < 5.0  # the initial error (3.9 px)


def test_negative_control_prior_rotated_by_120_degrees_does_not_converge():
    """cos δ < 0: S is indefinite, the MRAC argument fails and so does the loop (it leaves
    the workspace within a second: step-size underflow / singular J)."""
    s = _run(120.0, duration=10.0)
    assert not s["converged"]
    assert s["stop_reason"] is not None or s["rms_exy_window"] > 10.0
    assert s["peak_exy"] > 20.0


def test_true_state_warns_for_a_non_planar_camera(robot):
    ctrl = configured(DirectMRACIBVS, robot, **NOMINAL, p_f0=[0.0, 0.0])
    tilted = Camera(
        np.array([FOCAL] * 2),
        np.zeros(2),
        rotation_from_sequence([("x", 160.0)]),
        np.array([0.0, 0.0, 1.0]),
    )
    with pytest.warns(UserWarning, match="optical axis"):
        assert ctrl.true_state(robot, tilted, BETA) == {}


def test_bad_parameters_are_named(robot):
    for override, param in [
        (dict(placement="side"), "placement"),
        (dict(focal=-1.0), "focal"),
        (dict(tau_f=0.0), "tau_f"),
        (dict(gamma1=[1, 2]), "gamma1"),
        (dict(k_xy=0.0), "k_xy"),
        (dict(theta2_0=[1.0]), "theta2_0"),
    ]:
        with pytest.raises(ParameterError) as info:
            configured(DirectMRACIBVS, robot, **dict(NOMINAL, p_f0=[0, 0], **override))
        assert info.value.param == param, override


def test_config_runs():
    exp = load_experiment(CONFIG)
    assert isinstance(exp.kinematic, DirectMRACIBVS)
    exp.duration = 1.0
    assert exp.run().summary["stop_reason"] is None


@pytest.mark.parametrize("arm", ["paper_3r", "ur5"])
def test_the_compiled_loop_is_the_python_reference(robot, arm):
    """The kernel (vservo._kernels.mrac_ibvs) against compute_reference, at random states,
    for n = 3 (J inverted) and n = 6 (J⁺ = Jᵀ(JJᵀ)⁻¹ and its rate)."""
    kernels = pytest.importorskip("vservo._kernels", reason="the compiled kernels are not built")
    assert kernels.mrac_ibvs is not None
    if arm == "ur5":
        arm_robot = Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.05])
        q0 = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.2])
    else:
        arm_robot, q0 = robot, PAPER_Q0
    rng = np.random.default_rng(3)
    reference = paper_reference()
    camera = paper_camera(20.0)
    ctrl = configured(DirectMRACIBVS, arm_robot, **NOMINAL, phi0=10.0, p_f0=[0.0, 0.0])
    for _ in range(20):
        q = q0 + 0.1 * rng.standard_normal(q0.size)
        v = 0.4 * rng.standard_normal(q0.size)
        x = ctrl.initial_state() * (1 + 0.2 * rng.standard_normal(12))
        t = float(rng.uniform(0, 10))
        inp = inputs(arm_robot, camera, reference, t, q, v)
        x[:2] = inp.p_xy + rng.normal(0, 3, 2)
        (ref, x_dot, diag), (ref_p, x_dot_p, diag_p) = (
            ctrl.compute(t, x, inp),
            ctrl.compute_reference(t, x, inp),
        )
        for fast, python in ((ref.u, ref_p.u), (ref.u_dot, ref_p.u_dot), (x_dot, x_dot_p)):
            np.testing.assert_allclose(fast, python, rtol=1e-9, atol=1e-9 * np.abs(python).max())
        np.testing.assert_allclose(diag["e_f"], diag_p["e_f"], rtol=1e-12)
        assert diag["jacobian_ratio"] == pytest.approx(diag_p["jacobian_ratio"], rel=1e-12)


def test_the_compiled_loop_stops_on_a_singular_jacobian_as_the_reference_does(robot):
    from vservo.controllers import SingularJacobianError

    ctrl = configured(DirectMRACIBVS, robot, **NOMINAL, singular_tol=0.999, p_f0=[0.0, 0.0])
    inp = inputs(robot, paper_camera(0.0), paper_reference(), 0.5, PAPER_Q0, np.zeros(3))
    messages = []
    for compute in (ctrl.compute, ctrl.compute_reference):
        with pytest.raises(SingularJacobianError) as err:
            compute(0.5, ctrl.initial_state(), inp)
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "singular at t = 0.5000 s" in messages[0]
