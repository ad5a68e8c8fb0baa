"""Priors by meaning (vservo.experiments.priors), reference `offset: initial` and `look_at:
target`."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from vservo.controllers.base import ControllerContext
from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.model.kinematic_regressors import CameraOnly

PAPER, _ = load_yaml("paper_3r.yaml")
UR5, _ = load_yaml("ur5_camera_only.yaml")


def build(base: dict, mutate) -> object:
    data = copy.deepcopy(base)
    mutate(data)
    return experiment_from_dict(data, "<test>")


def without_raw_kinematic_prior(data: dict) -> dict:
    params = data["kinematic_loop"]["params"]
    params.pop("a_perp0")
    params.pop("a_z0")
    return data["kinematic_loop"]


def test_rotation_about_the_optical_axis_is_the_papers_angle():
    def mutate(d):
        without_raw_kinematic_prior(d)["prior"] = {"rotate": [["z", 120.0]]}

    a = np.asarray(build(PAPER, mutate).kinematic.get_params()["a_perp0"])
    assert math.degrees(math.atan2(a[2], a[0])) == pytest.approx(120.0, abs=1e-9)
    assert math.degrees(math.atan2(a[3], a[1])) == pytest.approx(120.0, abs=1e-9)
    # lengths and intrinsics right: the same norm as the truth, β fα (l2, l3)
    assert np.hypot(a[0], a[2]) == pytest.approx(0.1 * 581.816 * 0.26, rel=1e-12)


def test_ur5_prior_is_the_documented_camera():
    exp = build(UR5, lambda d: None)
    params = exp.kinematic.get_params()
    # the prior the UR5 file used to list as numbers (same camera: 45° about the world axis
    # (0.3, 1, 0.2) through the optical centre, focal × 1.2, β from the known radius); the
    # file's look_at point was then rounded to 0.1 mm, hence 1e-3 px
    np.testing.assert_allclose(
        params["a_perp0"], [-10.6097, 21.7218, 14.5387, -11.8019, 10.0192, -23.5819], atol=1e-3
    )
    np.testing.assert_allclose(params["a_z0"], [-0.0323919, -0.0207663, 0.00738813], atol=2e-6)
    beta = exp.target.beta_for(exp.camera)
    assert np.linalg.norm(params["a_z0"]) == pytest.approx(beta / 1.2, rel=1e-12)


def test_camera_frame_and_world_frame_rotations_differ_as_documented():
    def prior(frame):
        def mutate(d):
            d["kinematic_loop"]["prior"] = {
                "rotate": {"axis": [0.3, 1.0, 0.2], "angle": 45.0, "frame": frame}
            }

        return build(UR5, mutate)

    world, cam = prior("world"), prior("camera")
    R = world.camera.rotation
    axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    import pinocchio as pin

    Q = pin.AngleAxis(math.radians(45.0), axis).matrix()
    beta = world.target.beta_for(world.camera)
    reg = CameraOnly(world.nominal)
    for exp, R_hat in ((world, R @ Q.T), (cam, Q.T @ R)):
        believed = world.camera.__class__(
            world.camera.focal, world.camera.principal_point, R_hat, world.camera.position
        )
        expected = reg.true_parameters(believed, beta)[0]
        np.testing.assert_allclose(exp.kinematic.get_params()["a_perp0"], expected, atol=1e-12)


def test_absolute_camera_prior_is_that_cameras_parameters():
    def mutate(d):
        without_raw_kinematic_prior(d)["prior"] = {
            "camera": dict(d["camera"], rotation=[["x", 180.0], ["z", 30.0]]),
            "beta": 0.12,
        }

    a = build(PAPER, mutate).kinematic.get_params()
    assert math.degrees(math.atan2(a["a_perp0"][2], a["a_perp0"][0])) == pytest.approx(30.0)
    np.testing.assert_allclose(a["a_z0"], [0.12 * 0.26, 0.12 * 0.26], rtol=1e-12)


@pytest.mark.parametrize(
    ("prior", "factor"), [({"from": "nominal", "scale": 1.25}, 1.25), ({"from": "zero"}, 0.0)]
)
def test_dynamic_prior_is_computed_in_the_runs_own_basis(prior, factor):
    def mutate(d):
        d["dynamic_loop"]["prior"] = prior

    exp = build(UR5, mutate)
    truth = exp.dynamic.clone()
    truth.configure(ControllerContext(exp.nominal))
    a_d = truth.regressor_.true_parameters(exp.plant)
    np.testing.assert_allclose(exp.dynamic.get_params()["a_d0"], factor * a_d, rtol=1e-12)


def test_dynamic_prior_from_another_urdf():
    def mutate(d):
        d["dynamic_loop"]["params"].pop("a_d0")
        d["dynamic_loop"]["prior"] = {"from": {"source": "paper_3r"}, "scale": 2.0}

    exp = build(PAPER, mutate)
    np.testing.assert_allclose(
        exp.dynamic.get_params()["a_d0"],
        2.0 * np.array([0.15, 0.26392, 0.0100, 0.0104, 9.92772, 0.3924]),
        rtol=1e-9,
    )


def _error(base, mutate) -> str:
    with pytest.raises(ConfigError) as info:
        build(base, mutate)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_prior_errors_name_the_key():
    def both(d):
        d["dynamic_loop"]["prior"] = {"scale": 1.0}  # a_d0 still given

    assert "dynamic_loop.prior: give either prior or params.a_d0" in _error(PAPER, both)

    def unknown(d):
        d["kinematic_loop"]["prior"] = {"rotat": [["z", 10.0]]}

    message = _error(UR5, unknown)
    assert "kinematic_loop.prior.rotat: unknown key. Did you mean 'rotate'?" in message

    def no_regressor(d):
        d["kinematic_loop"] = {
            "type": "calibrated_ibvs",
            "params": {"focal": [581.816, 581.816], "rotation": [["x", 180.0]], "beta": 0.1,
                       "position": [0.0, 0.0, 1.0]},
            "prior": {"rotate": [["z", 10.0]]},
        }  # fmt: skip

    assert "CalibratedIBVS has no parameterization" in _error(PAPER, no_regressor)

    def other_kinematics(d):
        d["dynamic_loop"]["prior"] = {"from": {"source": "paper_3r"}}

    assert "dynamic_loop.prior.from:" in _error(UR5, other_kinematics)

    def bad_beta(d):
        d["kinematic_loop"]["prior"] = {"beta": "radiu"}

    assert "expected a number or 'radius'" in _error(UR5, bad_beta)


def test_raw_vectors_may_name_their_basis_and_a_mismatch_is_refused():
    names = ["I_z1", "m2*lc2^2+I2+m3*l2^2", "m3*lc3^2+I3", "m3*l2*lc3", "g*(m2*lc2+m3*l2)",
             "g*m3*lc3"]  # fmt: skip

    def right(d):
        d["dynamic_loop"]["basis"] = {"a_d0": names}

    build(PAPER, right)

    def wrong(d):
        d["dynamic_loop"]["basis"] = {"a_d0": names[::-1]}

    message = _error(PAPER, wrong)
    assert "dynamic_loop.basis.a_d0: the run's parameterization has another basis" in message
    assert "first difference at entry 0: 'I_z1'" in message


def test_reference_offset_initial_starts_at_the_initial_features():
    exp = build(UR5, lambda d: None)
    s0 = exp.camera.features(exp.plant.target_position(exp.q0), exp.target.beta_for(exp.camera))
    np.testing.assert_allclose(exp.reference(0.0)[0], s0, atol=1e-9)
    # the camera looks at the target at q0: the centroid starts at the principal point
    np.testing.assert_allclose(s0[:2], exp.camera.principal_point, atol=1e-9)
