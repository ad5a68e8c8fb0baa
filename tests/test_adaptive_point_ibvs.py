"""The uncalibrated adaptive point scheme: its Lyapunov identity, its true parameters, the
plugin contract, and convergence from a wrong camera, eye-in-hand and eye-to-hand."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_scene import Q_STAR, eye_in_hand, eye_to_hand

from vservo.controllers.adaptive_point_ibvs import AdaptivePointIBVS
from vservo.controllers.base import ControllerContext, FeatureInput, ParameterError
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict, load_experiment
from vservo.kernels import compiled
from vservo.model.robot import Robot
from vservo.simulation.metrics import point_error
from vservo.testing import check_controller

Q0 = Q_STAR + np.array([0.1, -0.08, 0.1, 0.1, -0.1, 0.2])
PRIORS = {  # wrong intrinsics and a wrong camera pose in its mount frame
    "eye_in_hand": {
        "focal": [720.0, 690.0],
        "principal_point": [300.0, 255.0],
        "rotation": [["z", 15.0], ["x", 5.0]],
        "position": [0.0, 0.0, 0.03],
    },
    "eye_to_hand": {
        "focal": [720.0, 690.0],
        "principal_point": [300.0, 255.0],
        "rotation": [["x", 180.0], ["z", 15.0], ["y", 5.0]],
        "position": [0.55, 0.15, 0.95],
    },
}
SCENES = {"eye_in_hand": eye_in_hand, "eye_to_hand": eye_to_hand}
GAMMA = [10.0] * 8 + [10.0 / 600.0**2] * 3

needs_kernels = pytest.mark.skipif(compiled is None, reason="the compiled kernels are not built")


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.1])


def configured(ur5, kind, **params) -> tuple[AdaptivePointIBVS, object]:
    scene = SCENES[kind](ur5)
    ctrl = AdaptivePointIBVS(**PRIORS[kind], gamma=GAMMA, **params)
    s0 = scene.measure(Q0, np.zeros(6), ur5.new_data()).s
    ctrl.configure(ControllerContext(ur5, initial_features=s0, scene=scene, q0=Q0))
    return ctrl, scene


def lyapunov(ctrl, scene, q, m_hat, s_d, truth) -> float:
    """V = ½ Σ z_i ‖e_i‖² + ½ M̃ᵀ Γ⁻¹ M̃, the true depths in the estimate's scale."""
    kin = ctrl.geometry_.kinematics(q, np.zeros(6), ctrl.data_)
    M = np.insert(truth, 11, ctrl.M0_[2, 3]).reshape(3, 4)
    z = np.column_stack([kin.P, np.ones(len(kin.P))]) @ M[2]
    e = (scene.features_at(q) - s_d).reshape(-1, 2)
    err = m_hat - truth
    return 0.5 * float(z @ np.sum(e * e, axis=1)) + 0.5 * err @ np.linalg.solve(ctrl.gamma_, err)


@pytest.mark.parametrize("kind", SCENES)
@pytest.mark.parametrize("K_p", [0.0, 1.0])
def test_lyapunov_identity_holds_at_random_states(ur5, kind, K_p) -> None:
    """dV/dt along (θ̇, M̂̇) equals −gᵀKg + gᵀσ − K_p Σ‖W_i M̃‖², σ = θ̇ − u, exactly."""
    ctrl, scene = configured(ur5, kind, K_k=3.0, K_p=K_p)
    truth = ctrl.true_state(ur5, scene, None)["m_hat"]
    rng = np.random.default_rng(17)
    data, h = ur5.new_data(), 1e-6
    for _ in range(4):
        q, v = Q0 + rng.uniform(-0.05, 0.05, 6), 0.3 * rng.normal(size=6)
        m_hat = truth * (1.0 + 0.2 * rng.normal(size=11))
        s_d = scene.features_at(Q_STAR)
        s = scene.measure(q, v, data).s
        ref, m_dot, diag = ctrl.compute(0.0, m_hat, FeatureInput(q, v, s, s_d, 0 * s, 0 * s))
        fd = (
            lyapunov(ctrl, scene, q + h * v, m_hat + h * m_dot, s_d, truth)
            - lyapunov(ctrl, scene, q - h * v, m_hat - h * m_dot, s_d, truth)
        ) / (2 * h)
        g, sigma = diag["lyapunov_g"], v - ref.u
        M = ctrl._full(m_hat)
        kin = ctrl.geometry_.kinematics(q, np.zeros(6), ctrl.data_)
        rh = np.column_stack([kin.P, np.ones(len(kin.P))])
        y = (s - np.tile(ctrl.centre_, 4)).reshape(-1, 2)
        rho = (M[:2] @ rh.T).T - y * (rh @ M[2])[:, None]  # W_i M̃: the estimate's residuals
        expected = -g @ ctrl.K_k_ @ g + g @ sigma - K_p * float(np.sum(rho * rho))
        assert fd == pytest.approx(expected, rel=1e-5, abs=1e-6 * abs(g @ ctrl.K_k_ @ g))


@pytest.mark.parametrize("kind", SCENES)
def test_true_state_is_the_true_projection_in_the_prior_scale(ur5, kind) -> None:
    ctrl, scene = configured(ur5, kind)
    m = ctrl.true_state(ur5, scene, None)["m_hat"]
    M = np.insert(m, 11, ctrl.M0_[2, 3]).reshape(3, 4)
    kin = ctrl.geometry_.kinematics(Q0, np.zeros(6), ctrl.data_)
    zy = np.column_stack([kin.P, np.ones(4)]) @ M.T  # z_i [y_i; 1], centred coordinates
    y = zy[:, :2] / zy[:, 2:] + ctrl.centre_
    np.testing.assert_allclose(y.ravel(), scene.features_at(Q0), rtol=0, atol=1e-9)
    assert np.all(zy[:, 2] > 0)  # the prior's scale keeps the depths positive


def test_preconditioning_makes_the_first_step_a_damped_gauss_newton_one(ur5) -> None:
    ctrl, _ = configured(ur5, "eye_in_hand", K_k=3.0)
    raw, _ = configured(ur5, "eye_in_hand", K_k=3.0e-5, precondition=False)
    for c in (ctrl, raw):
        assert np.all(np.linalg.eigvalsh(c.K_k_) > 0)
    eig = np.linalg.eigvalsh(ctrl.K_k_)
    assert eig[-1] / eig[0] < 200  # μ = 0.01 λ_max bounds the spread to ~100 (plus K_k)


@pytest.mark.parametrize("params", [{}, {"precondition": False, "K_k": 1e-5, "K_p": 1.0}])
def test_passes_check_controller(params) -> None:
    prior = {"focal": [560.0, 600.0], "rotation": [["x", 180.0], ["z", 10.0]],
             "position": [0.0, 0.0, 1.2]}  # fmt: skip
    passed = check_controller(AdaptivePointIBVS, params={**prior, **params})
    assert {"purity", "yaml_roundtrip", "true_state"} <= set(passed)


def test_configuration_errors_name_the_parameter(ur5) -> None:
    scene = eye_in_hand(ur5)
    ctx = ControllerContext(ur5, initial_features=scene.features_at(Q0), scene=scene, q0=Q0)
    prior = dict(PRIORS["eye_in_hand"])
    with pytest.raises(ParameterError, match="position: the mount frame's origin is in the"):
        AdaptivePointIBVS(**{**prior, "position": [0.0, 0.0, 0.0]}).configure(ctx)
    with pytest.raises(ParameterError, match=r"rotation: .*not a rotation matrix"):
        AdaptivePointIBVS(**{**prior, "rotation": np.diag([1.0, 1.0, 2.0]).tolist()}).configure(ctx)
    with pytest.raises(ParameterError, match=r"focal: .*must be > 0"):
        AdaptivePointIBVS(**{**prior, "focal": [600.0, -1.0]}).configure(ctx)
    with pytest.raises(ParameterError, match="precondition: needs the initial configuration"):
        AdaptivePointIBVS(**prior).configure(ControllerContext(ur5, scene=scene))
    with pytest.raises(ParameterError, match="image-point target"):
        AdaptivePointIBVS(**prior).configure(ControllerContext(ur5))


def test_shipped_eye_in_hand_config_converges_from_the_wrong_camera() -> None:
    """ur5_eye_in_hand_points.yaml: intrinsics 15-20 % long, principal point 15-20 px off,
    hand-eye rotation 15° + 5° off, in cascade with Slotine-Li (links 25 % heavy)."""
    result = load_experiment("ur5_eye_in_hand_points.yaml").run()
    s = result.summary
    assert s["stop_reason"] is None and s["converged"]
    assert s["rms_es_window"] < 0.5  # measured 0.218 px (147 px at t = 0)
    assert not s["over_effort_limit"]
    truth = np.array(s["true_parameters"]["m_hat"])
    m = result.signals["m_hat"]
    start, end = (np.linalg.norm(m[k] - truth) / np.linalg.norm(truth) for k in (0, -1))
    assert end < 0.6 * start  # measured 1.03 -> 0.52: better, not exact (no full excitation)


def test_eye_to_hand_converges_from_the_wrong_camera() -> None:
    cfg = copy.deepcopy(load_yaml("ur5_eye_to_hand_points.yaml")[0])
    cfg["kinematic_loop"] = {
        "type": "adaptive_point_ibvs",
        "params": {**PRIORS["eye_to_hand"], "K_k": 3.0, "gamma": GAMMA, "K_p": 1.0},
    }
    cfg["simulation"]["duration"] = 10.0
    result = experiment_from_dict(cfg, "<eye-to-hand adaptive>").run()
    e = point_error(result.signals["e_s"])
    assert result.stop_reason is None
    assert e[0] > 50.0 and e[-1] < 0.5, (e[0], e[-1])


def test_a_matrix_gain_stays_positive_definite_when_preconditioned(ur5) -> None:
    K_k = np.diag([3.0, 1.0, 0.5, 2.0, 1.0, 4.0]) + 0.3 * np.ones((6, 6))  # SPD, not diagonal
    ctrl, _ = configured(ur5, "eye_in_hand", K_k=K_k.tolist())
    np.testing.assert_allclose(ctrl.K_k_, ctrl.K_k_.T, atol=0)
    assert np.all(np.linalg.eigvalsh(ctrl.K_k_) > 0)
    scalar, _ = configured(ur5, "eye_in_hand", K_k=3.0)
    three, _ = configured(ur5, "eye_in_hand", K_k=(3.0 * np.eye(6)).tolist())
    np.testing.assert_allclose(three.K_k_, scalar.K_k_, rtol=1e-12)


@needs_kernels
@pytest.mark.parametrize("kind", SCENES)
@pytest.mark.parametrize("K_p", [0.0, 1.0])
def test_the_compiled_rates_are_the_reference(ur5, kind, K_p) -> None:
    """_rates through vservo/_point_ibvs.c equals _rates_reference (numpy) to 1e-12 relative,
    and a lost orientation (an estimated depth ≤ 0) stops both with the same reason."""
    from vservo.controllers.base import StopSimulation

    ctrl, scene = configured(ur5, kind, K_k=3.0, K_p=K_p)
    truth = ctrl.true_state(ur5, scene, None)["m_hat"]
    rng = np.random.default_rng(23)
    for _ in range(20):
        q, v = Q0 + rng.uniform(-0.1, 0.1, 6), rng.normal(size=6)
        M = ctrl._full(truth * (1.0 + 0.2 * rng.normal(size=11)))
        s = scene.measure(q, v, ur5.new_data()).s - ctrl.centres_
        s_d = scene.features_at(Q_STAR) - ctrl.centres_
        for got, want in zip(ctrl._rates(q, v, M, s, s_d), ctrl._rates_reference(q, v, M, s, s_d),
                             strict=True):  # fmt: skip
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    M = ctrl._full(truth)
    M[2] *= -1.0  # every estimated depth negative
    reasons = []
    for rates in (ctrl._rates, ctrl._rates_reference):
        with pytest.raises(StopSimulation) as stop:
            rates(Q0, np.zeros(6), M, s, s_d)
        reasons.append(str(stop.value))
    assert reasons[0] == reasons[1] and "lost the camera's orientation" in reasons[0]
