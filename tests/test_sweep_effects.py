"""Tests of vservo.experiments.sweep.effects: config paths and the built-in effects on a run."""

from __future__ import annotations

import numpy as np
import pytest
from sweep_helpers import sweep_data

from vservo.experiments.sweep import build_run, load_sweep, set_path


def test_set_path_sets_scales_and_creates_entries() -> None:
    cfg = {"robot": {"q0": [1.0, 2.0, 3.0]}, "k": {"v": [1.0, 2.0]}}
    set_path(cfg, "robot.q0[1]", 5.0)
    set_path(cfg, "k.v", 2.0, "scale")
    set_path(cfg, "new.key", 1)
    assert cfg == {"robot": {"q0": [1.0, 5.0, 3.0]}, "k": {"v": [2.0, 4.0]}, "new": {"key": 1}}


def test_effects_change_the_run() -> None:
    data = sweep_data(
        parameters={
            "m": {"values": [0.0], "effect": "paper_camera_angle", "prior_angle": 120.0},
            "r": {"values": [30.0], "effect": "prior_rotation"},
            "s": {"values": [2.0], "effect": "mass_scale"},
        }
    )
    sw = load_sweep(data, "<t>")
    bundle = {"base_label": sw.base_label, "variants": sw.variants, "parameters": sw.parameters}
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
