"""The runner's sensors (vservo.simulation.sensors): the sphere's and the image points' frames
carry the
configured noise, outliers and quantization, refuse what a feature type has no meaning for,
and measure exactly what the continuous cascade measures."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from test_scene import FEATURES, Q_STAR, eye_to_hand

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict, load_experiment
from vservo.model.robot import Robot
from vservo.simulation.sensing import SensingError, SensingOptions
from vservo.simulation.sensors import PointSensor, SphereSensor


@pytest.fixture(scope="module")
def paper():
    return load_experiment()


def sphere(exp, **options) -> SphereSensor:
    return SphereSensor(
        exp.plant, exp.camera, exp.target, SensingOptions(**options), exp.plant.new_data()
    )


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.1])


def points(robot, **options) -> PointSensor:
    return PointSensor(eye_to_hand(robot), SensingOptions(**options), robot.new_data())


# ------------------------------------------------------------------ sphere
def test_sphere_measure_is_the_cameras_law_7(paper) -> None:
    sensor = sphere(paper)
    v = np.array([0.1, -0.2, 0.3])
    s, a_dot, kin = sensor.measure(paper.q0, v)
    want = paper.camera.measure(kin.p, kin.p_dot, paper.target.beta_for(paper.camera))
    np.testing.assert_array_equal(s, want[0])
    assert a_dot == want[1]


def test_sphere_noise_std_matches_the_configured_one(paper) -> None:
    sensor = sphere(paper, frame_rate=100.0, pixel_noise=0.5, area_noise=0.02, seed=3)
    rng = np.random.Generator(np.random.PCG64(3))
    true = sensor.measure(paper.q0, np.zeros(3))[0]
    draws = np.array([sensor.capture(0.0, paper.q0, np.zeros(3), rng).s for _ in range(4000)])
    err = draws - true
    assert np.std(err[:, 0]) == pytest.approx(0.5, rel=0.05)
    assert np.std(err[:, 1]) == pytest.approx(0.5, rel=0.05)
    assert np.std(err[:, 2] / true[2]) == pytest.approx(0.02, rel=0.05)
    assert abs(np.mean(err[:, 0])) < 0.05


def test_sphere_outliers_are_heavy_tailed(paper) -> None:
    sensor = sphere(paper, pixel_noise=0.1, outlier_probability=0.05, outlier_scale=20.0)
    rng = np.random.Generator(np.random.PCG64(0))
    true = sensor.measure(paper.q0, np.zeros(3))[0]
    err = np.array([sensor.capture(0.0, paper.q0, np.zeros(3), rng).s[0] for _ in range(4000)])
    big = np.abs(err - true[0]) > 1.0
    assert 0.03 < big.mean() < 0.07


def test_sphere_quantization_puts_features_on_the_grid(paper) -> None:
    m = sphere(paper, quantize=0.5).capture(0.0, paper.q0, np.zeros(3), None).s
    assert np.allclose(m[:2] / 0.5, np.round(m[:2] / 0.5))
    assert m[2] / 0.25 == round(m[2] / 0.25)


def test_sphere_not_in_view_gives_no_frame_and_nan_signals(paper) -> None:
    small = dataclasses.replace(paper.camera, image_bounds=[[-50.0, 50.0], [-50.0, 50.0]])
    sensor = SphereSensor(
        paper.plant, small, paper.target, SensingOptions(), paper.plant.new_data()
    )
    q = paper.q0  # the sphere at x_c = 214 px: outside a ±50 px image
    assert "outside the image" in sensor.visibility(q, np.zeros(3))
    assert sensor.capture(0.0, q, np.zeros(3), None) is None
    sig, visible = sensor.true_signals(q, np.zeros(3), np.array([0.0, 0.0, 100.0]))
    assert not visible and np.isnan(sig["p_v"]).all() and np.isnan(sig["e_xy"]).all()


# ------------------------------------------------------------------ points
def test_point_noise_is_per_coordinate_with_the_configured_std(ur5) -> None:
    sensor = points(ur5, pixel_noise=0.4, seed=1)
    rng = np.random.Generator(np.random.PCG64(1))
    q = Q_STAR
    true = sensor.measure(q, np.zeros(6))[0]
    draws = np.array([sensor.capture(0.0, q, np.zeros(6), rng).s for _ in range(3000)])
    err = draws - true
    np.testing.assert_allclose(np.std(err, axis=0), 0.4, rtol=0.08)
    corr = np.corrcoef(err.T)[np.triu_indices(8, 1)]
    assert np.abs(corr).max() < 0.1  # independent per point and axis


def test_point_outliers_hit_points_independently(ur5) -> None:
    sensor = points(ur5, outlier_probability=0.1, outlier_scale=30.0)
    rng = np.random.Generator(np.random.PCG64(2))
    true = sensor.measure(Q_STAR, np.zeros(6))[0]
    err = np.array([sensor.capture(0.0, Q_STAR, np.zeros(6), rng).s for _ in range(3000)]) - true
    hit = np.abs(err).reshape(-1, 4, 2).max(axis=2) > 0.0  # per point: either axis moved
    np.testing.assert_allclose(hit.mean(axis=0), 0.1, atol=0.02)
    both = hit[:, 0] & hit[:, 1]
    assert both.mean() == pytest.approx(0.01, abs=0.006)  # independent, not per frame


def test_point_quantization_puts_every_coordinate_on_the_grid(ur5) -> None:
    s = points(ur5, quantize=0.25).capture(0.0, Q_STAR, np.zeros(6), None).s
    np.testing.assert_array_equal(s / 0.25, np.round(s / 0.25))


def test_points_out_of_view_give_no_frame_and_nan_signals(ur5) -> None:
    sensor = points(ur5)
    q = Q_STAR + np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert sensor.visibility(q, np.zeros(6)) is not None
    assert sensor.capture(0.0, q, np.zeros(6), None) is None
    sig, visible = sensor.true_signals(q, np.zeros(6), np.zeros(8))
    assert not visible and np.isnan(sig["s"]).all() and sig["e_s"].shape == (8,)


@pytest.mark.parametrize(
    "option",
    [
        {"area_noise": 0.01},
        {"projection": "exact"},
        {"image_pipeline": True},
        {"area_rate": "filtered"},
    ],
)
def test_sphere_only_options_are_refused_for_points(ur5, option) -> None:
    with pytest.raises(SensingError, match="sphere target only") as info:
        points(ur5, **option)
    assert info.value.key == next(iter(option))


def test_point_context_configures_on_the_nominal_scene(ur5) -> None:
    sensor = points(ur5)
    ctx = sensor.context(ur5, Q_STAR, np.zeros(6))
    np.testing.assert_array_equal(ctx.initial_features, sensor.scene.features_at(Q_STAR))
    assert ctx.scene.robot is ur5 and ctx.scene.features is FEATURES


# ------------------------------------------------------------------ a camera on a frame
def test_a_camera_on_a_frame_welded_to_the_world_is_the_fixed_camera() -> None:
    """The eye-in-hand sphere reduces to the fixed camera when the frame does not move."""
    data, label = load_yaml("ur5_camera_only.yaml")
    data["simulation"]["duration"] = 2.0
    fixed = experiment_from_dict(copy.deepcopy(data), label)
    camera = data["camera"]
    camera["mount"] = {
        "frame": "base_link",  # UR5's base_link sits at the world origin, welded to it
        "rotation": fixed.camera.rotation.tolist(),
        "position": fixed.camera.position.tolist(),
    }
    del camera["rotation"], camera["position"]
    mounted = experiment_from_dict(data, label)
    assert mounted.camera.frame == "base_link"
    a, b = sphere(fixed), sphere(mounted)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = fixed.q0 + rng.uniform(-0.2, 0.2, 6), rng.normal(size=6)
        (s_a, rate_a, _), (s_b, rate_b, _) = a.measure(q, v), b.measure(q, v)
        np.testing.assert_allclose(s_b, s_a, rtol=0, atol=1e-10)
        assert rate_b == pytest.approx(rate_a, abs=1e-9)
    run_a, run_b = fixed.run(), mounted.run()  # compiled kernels against the Python path
    assert run_a.stop_reason is None and run_b.stop_reason is None
    np.testing.assert_allclose(run_b["p_v"], run_a["p_v"], rtol=0, atol=1e-6)
