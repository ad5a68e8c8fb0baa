"""Realistic sensing and actuation (vservo.simulation.sensing, and the runner's sampled clock in
vservo.simulation.sampled): each option does what it says, and with every option off the results are
bit-identical to the ideal cascade.

Short horizons on the paper scenario (its transient is where the options matter).
"""

from __future__ import annotations

import copy
import math
import warnings

import numpy as np
import pytest

from vservo.controllers import ComputedTorque, StateBlock
from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.experiment import experiment_from_dict, load_experiment
from vservo.kernels import compiled
from vservo.model.camera import Camera
from vservo.simulation.runner import CascadeRunner
from vservo.simulation.sampled import ControllerClock
from vservo.simulation.sensing import (
    ActuationOptions,
    SensingError,
    SensingOptions,
    blob_features,
    exact_sphere_features,
    render_sphere,
)

BASE, _ = load_yaml(None)
FAST = {"controller_rate": 4000.0, "integrator": "rk4", "dt": 2.5e-4}


def experiment(duration, sensing=None, actuation=None, simulation=None, camera=None):
    data = copy.deepcopy(BASE)
    data["simulation"]["duration"] = duration
    data["simulation"].update(simulation or {})
    data["camera"].update(camera or {})
    if sensing is not None:
        data["sensing"] = sensing
    if actuation is not None:
        data["actuation"] = actuation
    return experiment_from_dict(data, "<test>")


def run(duration, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return experiment(duration, **kw).run()


def assert_bit_identical(a, b):
    assert set(a.signals) == set(b.signals)
    for name in a.signals:
        assert np.array_equal(a[name], b[name]), name


@pytest.fixture(scope="module")
def ideal_short():
    return run(0.4)


@pytest.fixture(scope="module")
def paper():
    exp = load_experiment()
    beta = exp.target.beta_for(exp.camera)
    radius = exp.target.radius_for(exp.camera)
    p = exp.plant.target_position(exp.q0)
    return exp, beta, radius, p


# ------------------------------------------------------------------ all off
def test_all_options_off_builds_the_ideal_runner_and_is_bit_identical(ideal_short):
    exp = experiment(0.4, sensing={"projection": "law7", "on_target_lost": "stop"}, actuation={})
    runner = exp.runner()
    assert not runner.realistic and (runner._compiled is not None) == (compiled is not None)
    assert_bit_identical(ideal_short, exp.run())


def test_explicit_default_options_are_bit_identical_to_the_ideal_run(ideal_short):
    exp = load_experiment()
    runner = CascadeRunner(
        exp.plant,
        exp.camera,
        exp.target,
        exp.reference,
        exp.kinematic.clone(),
        exp.dynamic.clone(),
        exp.q0,
        exp.v0,
        exp.nominal,
        sensing=SensingOptions(),
        actuation=ActuationOptions(),
        clock=ControllerClock(integration="rk4"),  # only used when sampled
    )
    assert not runner.sampled and not runner.realistic
    r = runner.run(0.4, exp.integrator, exp.record_dt)
    assert_bit_identical(ideal_short, r)


def test_fast_sampled_control_approaches_the_continuous_loop(ideal_short):
    r = run(0.4, simulation=FAST)
    assert r.stop_reason is None
    assert r.summary["realism"]["mode"] == "sampled"
    assert np.abs(r["p_v"] - ideal_short["p_v"]).max() < 1.0  # px, through the transient
    assert np.abs(r["p_v"] - ideal_short["p_v"])[:5].max() < 1e-2


def test_controller_rk4_integration_runs():
    r = run(0.2, simulation={**FAST, "controller_integration": "rk4"})
    assert r.stop_reason is None


# ------------------------------------------------------------------ noise
def test_measured_features_in_a_run_carry_the_configured_noise():
    r = run(
        0.5,
        sensing={"frame_rate": 1000.0, "pixel_noise": 0.3, "seed": 7},
        simulation={**FAST, "record_dt": 1e-3},
    )
    assert r.stop_reason is None
    err = r["p_m"][:, :2] - r["p_v"][:, :2]  # each record time is a frame time, no latency
    assert np.std(err) == pytest.approx(0.3, rel=0.1)
    again = run(
        0.1,
        sensing={"frame_rate": 1000.0, "pixel_noise": 0.3, "seed": 7},
        simulation={**FAST, "record_dt": 1e-3},
    )
    n = len(again.t)
    assert np.array_equal(again["p_m"], r["p_m"][:n])  # seeded: repeatable


# ------------------------------------------------------------------ timing
def test_30hz_camera_gives_piecewise_constant_features():
    r = run(0.3, sensing={"frame_rate": 30.0}, simulation={**FAST, "record_dt": 1e-3})
    assert r.stop_reason is None
    p_m, t = r["p_m"], r.t
    changes = t[1:][np.any(p_m[1:] != p_m[:-1], axis=1)]
    frames = np.arange(1, 10) / 30.0
    assert len(changes) == len(frames)
    np.testing.assert_allclose(changes, np.ceil(frames * 1000 - 1e-6) / 1000, atol=1e-9)
    # the true features move meanwhile
    assert np.all(np.any(r["p_v"][1:] != r["p_v"][:-1], axis=1))


@pytest.mark.parametrize("sensing", [{"latency_frames": 2}, {"latency": 0.008}])
def test_latency_shifts_the_measurement_by_the_delay(sensing):
    r = run(0.25, sensing={"frame_rate": 250.0, **sensing}, simulation={**FAST, "record_dt": 4e-3})
    assert r.stop_reason is None
    assert r.summary["realism"]["delay"] == pytest.approx(0.008)
    # the frame used at t_k was taken at t_k − 8 ms = two record samples earlier
    np.testing.assert_allclose(r["p_m"][2:], r["p_v"][:-2], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(r["p_m"][:3], np.repeat(r["p_v"][:1], 3, axis=0))


def test_filtered_area_rate_tracks_the_true_rate():
    r = run(0.4, sensing={"area_rate": "filtered", "area_rate_filter": 0.01}, simulation=FAST)
    assert r.stop_reason is None
    true_rate = np.gradient(r["p_v"][:, 2], r.t)
    assert np.abs(r["a_dot_m"] - true_rate)[10:].max() < 0.5 * np.abs(true_rate).max()


def test_filter_constant_below_half_a_sample_is_rejected():
    with pytest.raises(ConfigError, match=r"sensing\.area_rate_filter"):
        experiment(
            0.1,
            sensing={"area_rate": "filtered", "area_rate_filter": 1e-4},
            simulation={"controller_rate": 1000.0},
        )


# ------------------------------------------------------------------ projection
def test_exact_projection_grows_the_area_off_axis(paper):
    exp, beta, radius, p = paper
    law7 = exp.camera.features(p, beta)
    exact, _ = exact_sphere_features(exp.camera, p, np.zeros(3), radius)
    growth = exact[2] / law7[2] - 1
    assert growth == pytest.approx(0.066, abs=0.002)  # math.md §1: ≈ 6.6 % at 214 px
    assert abs(exact[0] - law7[0]) < 0.05
    on_axis = exp.camera.position + np.array([0.0, 0.0, -1.0])  # 1 m below the camera
    a7 = exp.camera.features(on_axis, beta)[2]
    ax = exact_sphere_features(exp.camera, on_axis, np.zeros(3), radius)[0][2]
    assert ax / a7 == pytest.approx(1.0 / (1.0 - radius**2), rel=1e-12)


def test_exact_area_rate_is_the_derivative(paper):
    exp, _, radius, p = paper
    v, h = np.array([0.1, -0.2, 0.3]), 1e-6
    a = lambda x: exact_sphere_features(exp.camera, x, v, radius)[0][2]  # noqa: E731
    rate = exact_sphere_features(exp.camera, p, v, radius)[1]
    assert rate == pytest.approx((a(p + h * v) - a(p - h * v)) / (2 * h), rel=1e-7)


def test_exact_projection_run_records_the_exact_area():
    r = run(0.2, sensing={"projection": "exact"})
    assert r.summary["realism"]["mode"] == "continuous"
    assert r["p_v"][0, 2] == pytest.approx(106.556, abs=1e-3)


def test_image_pipeline_matches_the_exact_ellipse(paper):
    exp, _, radius, p = paper
    cam = Camera(
        exp.camera.focal,
        exp.camera.principal_point,
        exp.camera.rotation,
        exp.camera.position,
        [[-320.0, 320.0], [-240.0, 240.0]],
    )
    exact, _ = exact_sphere_features(cam, p, np.zeros(3), radius)
    blob = blob_features(*render_sphere(cam, p, radius, supersample=4))
    assert blob[2] == pytest.approx(exact[2], rel=0.1)
    assert np.abs(blob[:2] - exact[:2]).max() < 0.5
    binary = blob_features(*render_sphere(cam, p, radius))
    assert binary[2] == round(binary[2])  # whole pixels
    far = p + np.array([5.0, 0.0, 0.0])
    assert render_sphere(cam, far, radius) is None  # outside the image


def test_image_pipeline_run_and_needs_image_bounds():
    bounds = {"image_bounds": [[-320.0, 320.0], [-240.0, 240.0]]}
    r = run(0.1, sensing={"image_pipeline": True}, simulation=FAST, camera=bounds)
    assert r.stop_reason is None
    assert np.all(r["p_m"][:, 2] == np.round(r["p_m"][:, 2]))
    with pytest.raises(ConfigError, match=r"sensing\.image_pipeline"):
        experiment(0.1, sensing={"image_pipeline": True})


# ------------------------------------------------------------------ visibility
@pytest.mark.parametrize("mode", ["stop", "hold"])
def test_target_leaving_the_image(mode):
    bounds = {"image_bounds": [[200.0, 225.0], [-240.0, 240.0]]}  # x_c > 225 px at ≈ 0.34 s
    r = run(0.6, sensing={"on_target_lost": mode}, simulation=FAST, camera=bounds)
    if mode == "stop":
        assert r.stop_reason and "target outside the image" in r.stop_reason
        assert 0.3 < r.t[-1] < 0.4
        assert np.all(np.isfinite(r["p_v"]))
    else:
        assert r.summary["frames_lost"] > 0
        lost = r["target_visible"] == 0
        assert lost.any() and np.all(np.isnan(r["p_v"][lost]))
        first = np.flatnonzero(lost)[0]
        assert np.all(r["p_v"][:first, 0] <= 225.0)
        # while lost, the controller keeps the last frame it saw (taken inside the image)
        run_end = first + np.argmax(~lost[first:]) if (~lost[first:]).any() else len(lost)
        held = r["p_m"][first:run_end]
        assert np.all(held == held[0]) and held[0, 0] <= 225.0


# ------------------------------------------------------------------ actuation
@pytest.mark.parametrize("simulation", [{}, FAST], ids=["continuous", "sampled"])
def test_torque_saturation_never_exceeds_the_limit(simulation):
    limit = np.array([5.0, 12.0, 3.0])
    r = run(0.6, actuation={"torque_limit": limit.tolist()}, simulation=simulation)
    assert np.all(np.abs(r["tau"]) <= limit)
    assert r["tau_saturated"][:, 0].any()
    assert np.all((np.abs(r["tau_cmd"]) > limit) == (r["tau_saturated"] > 0))
    assert r.summary["tau_saturated_fraction"][0] > 0


def test_torque_limit_from_the_urdf():
    exp = experiment(0.1, actuation={"torque_limit": "urdf", "velocity_limit": "urdf"})
    runner = exp.runner()
    assert np.array_equal(runner.actuator.tau_max, [200.0, 200.0, 200.0])
    assert np.array_equal(runner.actuator.v_max, [10.0, 10.0, 10.0])


def test_velocity_and_position_limits_are_reported():
    r = run(0.5, actuation={"velocity_limit": 0.5, "position_limit": [[-3, 3], [-3, 3], [-3, 1.6]]})
    assert r["velocity_limit_active"].any()
    assert np.all((np.abs(r["v"]) > 0.5) == (r["velocity_limit_active"] > 0))
    assert r["position_limit_active"][:, 2].any()  # q3 starts at π/2 and rises


def test_friction_changes_the_result(ideal_short):
    for friction in ({"viscous": 0.5}, {"coulomb": [0.3, 0.3, 0.1]}):
        r = run(0.4, actuation={"friction": friction})
        assert r.stop_reason is None
        assert np.abs(r["q"] - ideal_short["q"]).max() > 1e-4
        np.testing.assert_array_equal(r["q"][0], ideal_short["q"][0])


def test_actuation_options_validate():
    exp = load_experiment()
    with pytest.raises(SensingError, match="3 numbers"):
        ActuationOptions(torque_limit=[1.0, 2.0]).resolve(exp.plant.model)
    with pytest.raises(SensingError, match="lower < upper"):
        ActuationOptions(position_limit=[[1, 0], [0, 1], [0, 1]]).resolve(exp.plant.model)
    assert not ActuationOptions().active and not SensingOptions().active
    assert math.isclose(SensingOptions(frame_rate=50.0, latency_frames=3).delay, 0.06)


# ------------------------------------------------------------------ config keys
def test_sensing_and_actuation_keys_parse():
    exp = experiment(
        0.1,
        sensing={
            "frame_rate": 60,
            "latency": 0.01,
            "pixel_noise": 0.5,
            "area_noise": 0.01,
            "quantize": True,
            "outliers": {"probability": 0.01, "scale": 10},
            "area_rate": "filtered",
            "area_rate_filter": 0.05,
            "projection": "exact",
            "image_pipeline": {"supersample": 2},
            "seed": 4,
            "on_target_lost": "hold",
        },
        actuation={
            "torque_limit": "urdf",
            "velocity_limit": [5, 5, 5],
            "position_limit": "urdf",
            "friction": {"viscous": [0.1, 0.1, 0.05], "coulomb": 0.02, "coulomb_smoothing": 0.05},
        },
        simulation={"controller_rate": 500, "controller_integration": "rk4"},
        camera={"image_bounds": [[-320.0, 320.0], [-240.0, 240.0]]},
    )
    s = exp.sensing
    assert (s.frame_rate, s.delay, s.quantize, s.supersample, s.seed) == (60.0, 0.01, 1.0, 2, 4)
    assert (s.outlier_probability, s.outlier_scale) == (0.01, 10.0)
    assert exp.clock.rate == 500.0 and exp.clock.integration == "rk4"
    runner = exp.runner()
    assert runner.sampled and runner.realistic
    assert runner.frame_rate == 60.0
    np.testing.assert_array_equal(runner.actuator.coulomb, [0.02, 0.02, 0.02])


class _Probe(ComputedTorque):
    """Computed torque plus two probe states with a known solution (not used for τ):
    ξ̇₁ = λ ξ₁ (ξ₁ = e^{λt}) and ξ̇₂ = cos(ω t) (ξ₂ = sin(ω t)/ω)."""

    LAMBDA, OMEGA = -5.0, 20.0

    def state_blocks(self):
        return [StateBlock("probe", np.array([1.0, 0.0]))]

    def compute(self, t, x, inp):
        tau, _, diag = super().compute(t, np.zeros(0), inp)
        return tau, np.array([self.LAMBDA * x[0], np.cos(self.OMEGA * t)]), diag


@pytest.mark.parametrize(("integration", "bound"), [("rk4", 2e-6), ("euler", None)])
def test_controller_side_integration_has_its_order(integration, bound):
    """The controller integrates its own states with the scheme it names: RK4 stays within
    its O(h⁴) error of the exact solution at 100 Hz (a wrong stage breaks that by orders of
    magnitude); Euler is only first order, which the same check sees."""
    data = copy.deepcopy(BASE)
    data["kinematic_loop"]["params"]["a_perp0"] = [15.127216, 15.127216, 0.0, 0.0]
    data["simulation"].update(
        duration=1.0, controller_rate=100.0, controller_integration=integration
    )
    exp = experiment_from_dict(data, "<probe>")
    exp.dynamic = _Probe(K_v=10.0)
    r = exp.run()
    assert r.stop_reason is None
    t, probe = r.t, r["probe"]
    exact = np.column_stack([np.exp(_Probe.LAMBDA * t), np.sin(_Probe.OMEGA * t) / _Probe.OMEGA])
    error = np.abs(probe - exact).max()
    if bound is None:
        assert error > 1e-3  # first order: ≈ λ²h t e^{λt} / 2 ≈ 5e-2
    else:
        assert error < bound, error


def test_a_frame_too_large_to_render_stops_the_run_with_a_reason():
    data = copy.deepcopy(BASE)
    data["camera"]["image_bounds"] = [[-5.0e4, 5.0e4], [-5.0e4, 5.0e4]]
    data["camera"]["focal"] = [5.0e4, 5.0e4]  # the sphere's image: ≈ 1700 px across
    data["target"] = {"radius": 0.0097}
    data["reference"]["offset"] = [18385.0, 0.0, 730000.0]
    data["sensing"] = {"frame_rate": 100.0, "image_pipeline": {"supersample": 16}}
    data["simulation"].update(duration=0.05, controller_rate=100.0)
    r = experiment_from_dict(data, "<big frame>").run()  # refused before allocating ≈ 2 GiB
    assert r.stop_reason is not None and "samples to render" in r.stop_reason
