"""Tests of vservo.experiments.sweep.effects: the built-in effects on a run, and plugin effects."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from sweep_helpers import sweep_data

from vservo.experiments.config import ConfigError
from vservo.experiments.sweep import build_run, load_sweep


def test_effects_change_the_run() -> None:
    data = sweep_data(
        parameters={
            "m": {"values": [0.0], "effect": "paper_camera_angle", "prior_angle": 120.0},
            "r": {"values": [30.0], "effect": "prior_rotation"},
            "s": {"values": [2.0], "effect": "mass_scale"},
        }
    )
    sw = load_sweep(data, "<t>")
    bundle = {"variants": sw.variants, "parameters": sw.parameters}
    task = next(sw.tasks())
    exp = build_run(bundle, task)
    # true phi = 120 deg, theta1(0) = -120 deg; the image at t = 0 is the paper's
    assert exp.q0[0] == pytest.approx(-np.radians(120.0))
    runner = exp.runner()
    a_perp = runner.true_parameters()["a_perp"]
    assert np.degrees(np.arctan2(a_perp[2], a_perp[0])) == pytest.approx(120.0)
    # the prior is the true camera turned by +30 deg about its optical axis, as prior: rotate
    # turns it (R̂ = R_z(30°)ᵀ R): phi_hat = phi + 30 deg
    prior = exp.kinematic.a_perp0
    assert np.degrees(np.arctan2(prior[2], prior[0])) == pytest.approx(150.0)
    # the plant is twice as heavy, the controllers' nominal model is not
    assert exp.plant.model.inertias[2].mass == pytest.approx(2 * exp.nominal.model.inertias[2].mass)


def test_a_plugin_effect_named_module_class_changes_the_run() -> None:
    data = sweep_data(
        parameters={"gain": {"values": [3.0], "effect": "sweep_helpers:GainEffect", "factor": 2.0}}
    )
    sw = load_sweep(data, "<t>")
    assert sw.parameters[0].unit == "1/s"  # the effect's own unit
    bundle = {"variants": sw.variants, "parameters": sw.parameters}
    exp = build_run(bundle, next(sw.tasks()))
    assert exp.config["kinematic_loop"]["params"]["K_k"] == 6.0
    assert exp.kinematic.K_k == 6.0  # the controller built from it


@pytest.mark.parametrize(
    ("param", "match"),
    [
        ({"values": [1], "effect": "sweep_helpers:Exploding"}, "is not a SweepEffect subclass"),
        ({"values": [1], "effect": "mass_scal"}, "Did you mean 'mass_scale'"),
        ({"values": [1], "effect": "sweep_helpers:GainEffect", "axis": "z"}, "axis: unknown key"),
    ],
)
def test_plugin_effect_errors_name_the_parameter(param, match) -> None:
    with pytest.raises(ConfigError, match=rf"parameters\.p.*{match}"):
        load_sweep(sweep_data(parameters={"p": param}), "<t>")


# the paper scenario with a parameterization that takes any camera rotation
CAMERA_ONLY = {
    "kinematic_loop": {
        "params": {
            "parameterization": "camera_only",
            "gamma_perp": 0.5,
            "gamma_z": 3e-6,
            "bounds_perp": None,
            "bounds_z": None,
        }
    }
}


def _rotated_prior(value: float, **options) -> object:
    data = sweep_data(parameters={"r": {"values": [value], "effect": "prior_rotation", **options}})
    data["variants"] = {"camera_only": CAMERA_ONLY}
    sw = load_sweep(data, "<t>")
    return build_run({"variants": sw.variants, "parameters": sw.parameters}, next(sw.tasks()))


@pytest.mark.parametrize("frame", ["camera", "world"])
def test_prior_rotation_takes_the_starters_vector_axis_with_the_prior_sections_sign(frame) -> None:
    axis = np.array([0.3, 1.0, 0.2])  # the starter's prior axis
    exp = _rotated_prior(30.0, axis=axis.tolist(), frame=frame)
    assert exp.config["kinematic_loop"]["prior"] == {
        "rotate": {"axis": axis.tolist(), "angle": 30.0, "frame": frame}
    }
    assert "a_perp0" not in exp.config["kinematic_loop"]["params"]
    assert "basis" not in exp.config["kinematic_loop"]  # the replaced raw vectors' basis
    # by hand: Q turns the camera about its own axes (R̂ = Qᵀ R) or the world's (R̂ = R Qᵀ)
    Q = pin.AngleAxis(np.radians(30.0), axis / np.linalg.norm(axis)).matrix()
    R = exp.camera.rotation
    believed = dataclasses.replace(exp.camera, rotation=Q.T @ R if frame == "camera" else R @ Q.T)
    runner = exp.runner()
    a_perp, a_z = runner.kinematic.regressor_.true_parameters(believed, runner.beta, exp.nominal)
    np.testing.assert_allclose(exp.kinematic.a_perp0, a_perp, rtol=1e-12)
    np.testing.assert_allclose(exp.kinematic.a_z0, a_z, rtol=1e-12)
    # not the true camera's
    assert not np.allclose(exp.kinematic.a_perp0, runner.true_parameters()["a_perp"])


def test_prior_rotation_about_a_named_axis_equals_the_vector_form() -> None:
    named = _rotated_prior(20.0, axis="y")
    vector = _rotated_prior(20.0, axis=[0.0, 1.0, 0.0])
    np.testing.assert_allclose(named.kinematic.a_perp0, vector.kinematic.a_perp0, rtol=1e-12)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"axis": "q"}, r"parameters\.p\.axis: expected x, y, z or a vector"),
        ({"axis": [0.0, 0.0, 0.0]}, r"parameters\.p\.axis: must not be zero"),
        ({"axis": [1.0, 2.0]}, r"parameters\.p\.axis: expected 3 numbers"),
        ({"frame": "body"}, r"parameters\.p\.frame: 'body' is not one of: camera, world"),
        (
            {"effect": "paper_camera_angle", "prior_angle": "120"},
            r"parameters\.p\.prior_angle: expected a number, got '120'",
        ),
    ],
)
def test_effect_options_are_refused_when_the_sweep_is_loaded(options, match) -> None:
    param = {"values": [10.0, 20.0], "effect": "prior_rotation", **options}
    with pytest.raises(ConfigError, match=match):
        load_sweep(sweep_data(parameters={"p": param}), "<t>")


def test_prior_rotation_on_a_loop_without_a_prior_names_the_effect() -> None:
    data = sweep_data(parameters={"r": {"values": [10.0], "effect": "prior_rotation"}})
    data["variants"] = {"mrac": {"kinematic_loop": {"type": "direct_mrac_ibvs"}}}
    sw = load_sweep(data, "<t>")
    with pytest.raises(
        ConfigError, match=r"^prior_rotation: the kinematic loop DirectMRACIBVS has no"
    ):
        build_run({"variants": sw.variants, "parameters": sw.parameters}, next(sw.tasks()))


def test_spec_apply_checks_the_options_too() -> None:
    from vservo.experiments.spec import ExperimentSpec

    with pytest.raises(ConfigError, match=r"prior_rotation\.axis: expected x, y, z or a vector"):
        ExperimentSpec.load().apply("prior_rotation", 10.0, axis="q")
