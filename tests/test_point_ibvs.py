"""Classical point IBVS: the textbook behaviour, eye-in-hand and eye-to-hand, through the
cascade runner and the shipped configs."""

from __future__ import annotations

import numpy as np
import pytest
from test_scene import Q_STAR, eye_in_hand, eye_to_hand

from vservo.controllers.base import ControllerContext, FeatureInput, ParameterError
from vservo.controllers.point_ibvs import PointIBVS
from vservo.controllers.velocity_servo import VelocityServo
from vservo.experiments.config import ConfigError
from vservo.experiments.experiment import experiment_from_dict, load_experiment
from vservo.kernels import compiled
from vservo.model.reference import ConstantFeatures
from vservo.model.robot import Robot
from vservo.simulation.integrators import EmbeddedRK
from vservo.simulation.metrics import point_error
from vservo.simulation.runner import CascadeRunner
from vservo.testing import check_controller

Q0 = Q_STAR + np.array([0.1, -0.08, 0.1, 0.1, -0.1, 0.2])

needs_kernels = pytest.mark.skipif(compiled is None, reason="the compiled kernels are not built")


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.1])


def servo(scene, kinematic, duration=4.0, q0=Q0):
    """Point IBVS on an ideal velocity-controlled arm (θ̇ → u within 10 ms)."""
    reference = ConstantFeatures(scene.features_at(Q_STAR))
    runner = CascadeRunner(
        scene.robot, None, None, reference, kinematic, VelocityServo(), q0, scene=scene
    )
    result = runner.run(duration, EmbeddedRK(rtol=1e-8, atol=1e-10), 0.01)
    assert result.stop_reason is None
    return result


def decay_rate(result, t0=0.5, t1=3.5) -> float:
    """The slope of log ‖e_s‖ between t0 and t1 [1/s]."""
    t, e = result.signals["t"], point_error(result.signals["e_s"])
    window = (t >= t0) & (t <= t1)
    return float(np.polyfit(t[window], np.log(e[window]), 1)[0])


@pytest.mark.parametrize("make", [eye_in_hand, eye_to_hand], ids=["in_hand", "to_hand"])
def test_current_interaction_decays_exponentially_at_the_gain(ur5, make) -> None:
    result = servo(make(ur5), PointIBVS(K_k=1.5, interaction="current"))
    assert decay_rate(result) == pytest.approx(-1.5, rel=0.01)


def off_line(result) -> np.ndarray:
    """Per point, the largest distance of its image path from the straight segment to its
    goal, relative to the segment's length."""
    s, goal = result.signals["s"], result.signals["s_d"][0]
    out = []
    for i in range(len(goal) // 2):
        path = s[:, 2 * i : 2 * i + 2]
        start, end = path[0], goal[2 * i : 2 * i + 2]
        length = np.linalg.norm(end - start)
        normal = np.array([-(end - start)[1], (end - start)[0]]) / length
        out.append(np.abs((path - start) @ normal).max() / length)
    return np.array(out)


def test_current_interaction_moves_every_point_on_a_straight_line(ur5) -> None:
    result = servo(eye_in_hand(ur5), PointIBVS(K_k=1.5, interaction="current"))
    assert off_line(result).max() < 0.005  # 0.03-0.17 % here: straight to the integration error


def test_desired_and_mean_interactions_converge_on_curved_image_paths(ur5) -> None:
    """L at the desired features (or the mean) is exact only at the goal: the error still
    vanishes at the gain's rate near it, but the points no longer travel straight (the
    textbook trade-off; measured: 2-2.8 % off line for desired, 1-1.3 % for the mean, against
    at most 0.17 % for current)."""
    straight = off_line(servo(eye_in_hand(ur5), PointIBVS(K_k=1.5), duration=8.0)).max()
    for form in ("desired", "mean"):
        result = servo(eye_in_hand(ur5), PointIBVS(K_k=1.5, interaction=form), duration=8.0)
        e = point_error(result.signals["e_s"])
        assert e[-1] < 1e-3 * e[0], form
        assert off_line(result).min() > 5.0 * straight, form
        assert decay_rate(result, 5.0, 7.5) == pytest.approx(-1.5, rel=0.01), form


def test_a_wrong_constant_depth_still_converges_but_not_at_the_gain(ur5) -> None:
    result = servo(eye_in_hand(ur5), PointIBVS(K_k=1.5, depth=0.8), duration=8.0)  # true 0.5 m
    e = point_error(result.signals["e_s"])
    assert e[-1] < 1e-3 * e[0]
    assert abs(decay_rate(result) + 1.5) > 0.01  # measured 0.022; with model depths 3e-6


@pytest.mark.parametrize("make", [eye_in_hand, eye_to_hand], ids=["in_hand", "to_hand"])
@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
def test_u_dot_is_the_rate_of_u_along_the_true_motion_when_the_model_is_exact(
    ur5, make, interaction
) -> None:
    """Whatever the law's interaction form, u̇ follows the true motion: the image velocity is
    modelled with the current features (with ``desired`` it was L(s_d) T θ̇: 1.66 relative)."""
    scene = make(ur5)
    ctrl = PointIBVS(K_k=1.5, interaction=interaction)
    ctrl.configure(ControllerContext(ur5, scene=scene))
    rng = np.random.default_rng(6)
    data, h = ur5.new_data(), 1e-5

    def u_at(q, v, s_d, s_d_dot, s_d_ddot, e):
        """u at time 0.3 + e along the true motion (the true ṡ, the reference's rates)."""
        s = scene.measure(q + e * v, v, data).s
        sd = s_d + e * s_d_dot + 0.5 * e * e * s_d_ddot
        inp = FeatureInput(q + e * v, v, s, sd, s_d_dot + e * s_d_ddot, s_d_ddot)
        return ctrl.compute(0.3 + e, np.zeros(0), inp)[0]

    for _ in range(3):
        q, v = Q0 + rng.uniform(-0.05, 0.05, 6), rng.normal(size=6)
        ref = scene.features_at(Q_STAR) + rng.normal(size=8), rng.normal(size=8), rng.normal(size=8)
        u_dot = u_at(q, v, *ref, 0.0).u_dot
        expected = (u_at(q, v, *ref, h).u - u_at(q, v, *ref, -h).u) / (2 * h)
        np.testing.assert_allclose(u_dot, expected, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize(
    "params", [{}, {"interaction": "mean", "depth": 0.9}, {"interaction": "desired"}]
)
def test_passes_check_controller(params) -> None:
    passed = check_controller(PointIBVS, params=params)
    assert "purity" in passed and "yaml_roundtrip" in passed


def test_configuration_errors_name_the_parameter(ur5) -> None:
    with pytest.raises(ParameterError, match="image-point target"):
        PointIBVS().configure(ControllerContext(ur5))
    ctx = ControllerContext(ur5, scene=eye_in_hand(ur5))
    with pytest.raises(ParameterError, match="interaction: unknown 'mixed'; valid: current"):
        PointIBVS(interaction="mixed").configure(ctx)
    with pytest.raises(ParameterError, match="depth: expected 'model' or a depth > 0 m"):
        PointIBVS(depth=-1.0).configure(ctx)
    with pytest.raises(ParameterError, match="focal"):
        PointIBVS(focal=[600.0, -1.0]).configure(ctx)


def test_the_runner_refuses_a_loop_for_other_features(ur5) -> None:
    from vservo.controllers.indirect_ibvs import IndirectAdaptiveIBVS

    scene = eye_in_hand(ur5)
    ref = ConstantFeatures(scene.features_at(Q_STAR))
    sphere_loop = IndirectAdaptiveIBVS(a_perp0=[1.0] * 6, a_z0=[1.0] * 3)
    with pytest.raises(ValueError, match="consumes sphere features but the target gives points"):
        CascadeRunner(ur5, None, None, ref, sphere_loop, VelocityServo(), Q0, scene=scene)


@pytest.mark.parametrize("name", ["ur5_eye_in_hand_point_ibvs", "ur5_eye_to_hand_points"])
def test_shipped_point_configs_converge(name) -> None:
    result = load_experiment(f"{name}.yaml").run()
    s = result.summary
    assert s["stop_reason"] is None and s["converged"]
    assert s["rms_es_window"] < 0.2 and s["peak_es"] > 50.0


def base_config() -> dict:
    import copy

    from vservo.experiments.config import load_yaml

    return copy.deepcopy(load_yaml("ur5_eye_in_hand_point_ibvs.yaml")[0])


BAD = [  # (section, what to set or None to delete, the message's pattern)
    (
        "kinematic_loop",
        {"type": "calibrated_ibvs", "params": {}},
        "kinematic_loop.type: CalibratedIBVS servoes on sphere features; an image-point target "
        "needs a point loop",
    ),
    ("camera.mount", {"frame": "hand"}, r"camera\.mount\.frame: camera mount: .*no frame 'hand'"),
    (
        "target",
        {"square": ..., "points": [[0, 0, 0]] * 4},
        "target.points: image points: points 0 and 1 coincide",
    ),
    ("target", {"square": ...}, "give exactly one of square"),
    (
        "reference",
        {"configuration": [0.6, -1.2, 1.6, -1.97, -1.57, 0.0]},
        "reference.configuration: the set-point configuration: .*outside the image",
    ),
    (
        "",
        {"sensing": {"area_noise": 0.01}},
        r"sensing\.area_noise: is for the sphere target only",
    ),
    (
        "",
        {"sensing": {"projection": "exact"}},
        r"sensing\.projection: is for the sphere target only",
    ),
    ("camera", {"position": [0, 0, 1]}, "camera.position: give the camera's pose under mount"),
    ("target", {"type": "cube"}, "target.type: 'cube' is not one of: sphere, points"),
]


@pytest.mark.parametrize(("section", "change", "message"), BAD)
def test_bad_point_configs_name_the_key(section, change, message) -> None:
    cfg = base_config()
    node = cfg
    for key in filter(None, section.split(".")):
        node = node[key]
    for key, value in change.items():
        if value is ...:
            del node[key]
        else:
            node[key] = value
    with pytest.raises(ConfigError, match=message):
        experiment_from_dict(cfg, "points.yaml")


@needs_kernels
@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
@pytest.mark.parametrize("depth", ["model", 0.7])
@pytest.mark.parametrize("make", [eye_in_hand, eye_to_hand], ids=["in_hand", "to_hand"])
def test_the_compiled_law_is_the_reference(ur5, make, depth, interaction) -> None:
    """_law through vservo/_point_ibvs.c (a one-sided Jacobi SVD) equals _law_reference
    (LAPACK's SVD) to 1e-11 relative; wrong believed intrinsics and a gain matrix included."""
    scene = make(ur5)
    K = np.diag(np.linspace(0.5, 2.0, 8)) + 0.05
    ctrl = PointIBVS(K_k=K, interaction=interaction, depth=depth, focal=[640.0, 590.0],
                     principal_point=[330.0, 250.0])  # fmt: skip
    ctrl.configure(ControllerContext(ur5, scene=scene))
    rng = np.random.default_rng(8)
    for _ in range(10):
        q = Q0 + rng.uniform(-0.05, 0.05, 6)
        s = scene.features_at(q)
        s_d, s_d_dot = s + rng.normal(0.0, 15.0, 8), rng.normal(0.0, 2.0, 8)
        fast, ref = ctrl._law(0.0, q, s, s_d, s_d_dot), ctrl._law_reference(0.0, q, s, s_d, s_d_dot)
        for got, want in zip(fast, ref, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11 * np.abs(want).max())


def test_a_state_the_compiled_law_refuses_stops_as_the_reference_does(ur5) -> None:
    """A singular Ĵ_s (here: a tolerance no Jacobian passes) gives the reference's stop."""
    from vservo.controllers.base import SingularJacobianError

    scene = eye_to_hand(ur5)
    ctrl = PointIBVS(singular_tol=0.999)
    ctrl.configure(ControllerContext(ur5, scene=scene))
    s = scene.features_at(Q0)
    messages = []
    for law in (ctrl._law, ctrl._law_reference):
        with pytest.raises(SingularJacobianError) as stop:
            law(0.2, Q0, s, s + 1.0, np.zeros(8))
        messages.append(str(stop.value))
    assert messages[0] == messages[1] and "singular" in messages[0]
