"""Tests of vservo.experiments.sweep.effects: the built-in effects on a run, and plugin effects."""

from __future__ import annotations

import numpy as np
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
    # the prior is the true camera rotated by 30 deg about its optical axis: phi_hat = 90 deg
    prior = exp.config["kinematic_loop"]["params"]["a_perp0"]
    assert np.degrees(np.arctan2(prior[2], prior[0])) == pytest.approx(90.0)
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
