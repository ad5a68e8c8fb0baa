"""The shipped any-URDF-arm configs converge: UR5 and Panda (fingers locked), camera-only IBVS
with a 45°-rotated, 20 %-focal-off prior camera, in cascade with base-parameter Slotine-Li.

Short horizon (6 s of the configs' 20 s, with the configs' own adaptive integrator). Thresholds
on RMS errors over the last 2 s (t ∈ [4, 6] s). The full 20 s runs (``vservo run
ur5_camera_only.yaml``) reach ≈ 0.42 / 0.11 px (UR5) and 0.45 / 0.14 px (Panda) RMS
|e_xy| / |e_a| over their last 5 s; ``tests/test_robustness.py`` checks those runs keep their
verdict under perturbations at the level of roundoff.
"""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers.base import ControllerContext
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.model.kinematic_regressors import CameraOnly

CASES = {
    # name: (late RMS |e_xy| px, late RMS |e_a| px, n joints, n base parameters)
    "ur5_camera_only.yaml": (1.0, 0.6, 6, 36),  # measured 0.74, 0.31
    "panda_camera_only.yaml": (1.0, 0.6, 7, 43),  # measured 0.60, 0.48
}


def short_run(name: str):
    data, label = load_yaml(name)
    data["simulation"].update(duration=6.0, metrics_window=2.0)
    exp = experiment_from_dict(data, label)
    return exp, exp.run()


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    exp, result = short_run(request.param)
    return request.param, exp, result


def test_config_is_what_it_says(case):
    name, exp, _ = case
    _, _, n, n_base = CASES[name]
    assert exp.plant.n == n
    assert exp.kinematic.get_params()["parameterization"] == "camera_only"
    assert exp.dynamic.get_params()["regressor"] == "base"
    assert len(exp.dynamic.get_params()["a_d0"]) == n_base
    # the inertial prior means "every link 25 % too heavy", in this run's own basis
    truth = exp.dynamic.clone()
    truth.configure(ControllerContext(exp.nominal))
    a_d = truth.regressor_.true_parameters(exp.plant)
    np.testing.assert_allclose(exp.dynamic.get_params()["a_d0"], 1.25 * a_d, rtol=1e-12)
    # the prior is wrong: a_perp0 ≥ 30° away from the true a_perp; with the radius known,
    # β fα is unchanged by the 20 % focal error, which shows in ‖a_z‖ = β instead
    beta = exp.target.beta_for(exp.camera)
    a_perp, a_z = CameraOnly(exp.nominal).true_parameters(exp.camera, beta)
    params = exp.kinematic.get_params()
    prior, prior_z = np.asarray(params["a_perp0"]), np.asarray(params["a_z0"])
    cos = prior @ a_perp / (np.linalg.norm(prior) * np.linalg.norm(a_perp))
    assert cos < np.cos(np.deg2rad(30.0))
    assert np.linalg.norm(prior) == pytest.approx(np.linalg.norm(a_perp), rel=1e-4)
    assert np.linalg.norm(prior_z) == pytest.approx(np.linalg.norm(a_z) / 1.2, rel=1e-4)
    # the reference exercises depth: over its 20 s the desired area varies by ±15 %
    a_d = np.array([exp.reference(t)[0][2] for t in np.linspace(0.0, 20.0, 401)])
    assert (a_d.max() - a_d.min()) / a_d.mean() >= 0.25
    if "panda" in name:
        assert not any("finger" in j for j in exp.plant.joint_names)


def test_converges_and_keeps_the_target_in_view(case):
    name, _, result = case
    exy, ea, _, _ = CASES[name]
    s = result.summary
    assert s["stop_reason"] is None  # reached 6 s: target in the image bounds all along
    assert s["rms_exy_window"] <= exy
    assert s["rms_ea_window"] <= ea
    assert s["rms_exy_window"] <= 0.15 * s["peak_exy"]  # the prior's transient decays
    assert s["peak_exy"] >= 8.0  # ... and there was one
    assert s["min_jacobian_ratio"] >= 0.05  # Ĵ* stays away from singular (measured ≈ 0.1)
    assert np.all(np.isfinite(result["tau"]))


def test_the_eye_in_hand_sphere_converges_with_an_uncalibrated_hand_eye_rotation():
    exp = experiment_from_dict(*load_yaml("ur5_eye_in_hand_sphere.yaml"))
    assert exp.camera.frame == "tool0" and exp.plant.target_frame == "universe"
    beta = exp.target.beta_for(exp.camera)
    reg = CameraOnly(exp.nominal)
    reg.in_frame("tool0")
    a_perp, _ = reg.true_parameters(exp.camera, beta)
    prior = np.asarray(exp.kinematic.get_params()["a_perp0"])
    cos = prior @ a_perp / (np.linalg.norm(prior) * np.linalg.norm(a_perp))
    assert cos < np.cos(np.deg2rad(10.0))  # the hand-eye prior is wrong by more than 10°
    s = exp.run().summary
    assert s["stop_reason"] is None and s["converged"]
    assert s["rms_exy_window"] <= 0.5 and s["rms_ea_window"] <= 0.45  # measured 0.33, 0.35
    assert s["peak_exy"] >= 5.0 and s["over_effort_limit"] == {}
    assert s["min_jacobian_ratio"] >= 0.05
