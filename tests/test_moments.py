"""Image moments of a planar polygon (vservo.model.moments): the moments against their
definition, the point Jacobian and Chaumette's interaction matrix against finite differences,
the refusals, and the shipped eye-in-hand moment-IBVS config converging at the gain's rate."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from vservo.controllers.base import FeatureInput
from vservo.controllers.feature_ibvs import FeatureIBVS
from vservo.experiments.experiment import load_experiment
from vservo.experiments.spec import ExperimentSpec
from vservo.model.camera import CameraError
from vservo.model.features import FEATURE_MODELS, rigid_motion_map
from vservo.model.moments import ImageMoments, _central, _raw_moments
from vservo.testing import check_controller

FOCAL, CENTRE = [600.0, 640.0], [320.0, 240.0]
PENTAGON = [[-0.06, -0.03, 0], [0.07, -0.035, 0], [0.05, 0.04, 0], [-0.055, 0.03, 0], [-0.07, 0, 0]]


def seen(points, rotation=(0.3, -0.2, 0.5), position=(0.05, -0.02, 0.6)) -> np.ndarray:
    """The target points in the frame of a camera that sees them tilted [m]."""
    R = pin.exp3(np.array(rotation))
    return np.asarray(points, float) @ R.T + np.array(position)


def test_the_moments_are_those_of_the_region_by_its_definition() -> None:
    """Green's formulas against a midpoint-rule sum of x^i y^j over the polygon (a convex
    pentagon: half-plane tests), every raw moment up to order 3."""
    x, y = np.array(PENTAGON)[:, 0], np.array(PENTAGON)[:, 1]
    m = _raw_moments(x, y)
    h = 1.5e-4
    gx, gy = np.meshgrid(np.arange(-0.075, 0.075, h) + h / 2, np.arange(-0.04, 0.045, h) + h / 2)
    inside = np.ones(gx.shape, bool)
    for k in range(len(x)):
        x0, y0, x1, y1 = x[k], y[k], x[(k + 1) % len(x)], y[(k + 1) % len(x)]
        inside &= (x1 - x0) * (gy - y0) - (y1 - y0) * (gx - x0) >= 0  # counter-clockwise
    for name, value in m.items():
        i, j = int(name[1]), int(name[2])
        expected = float((gx[inside] ** i * gy[inside] ** j).sum() * h * h)
        scale = float((np.abs(gx[inside]) ** i * np.abs(gy[inside]) ** j).sum() * h * h)
        assert value == pytest.approx(expected, abs=2e-3 * scale), name


@pytest.mark.parametrize("angle", [0.0, 0.4, -1.2, 1.5])
def test_a_rectangle_gives_its_centre_area_and_angle(angle: float) -> None:
    """A 0.12 × 0.06 rectangle at Z = 1 turned by ``angle``, centred at (0.02, -0.01): the
    centroid and area are the rectangle's, α its long side's angle."""
    c, s = math.cos(angle), math.sin(angle)
    corners = np.array([[-0.06, -0.03], [0.06, -0.03], [0.06, 0.03], [-0.06, 0.03]])
    xy = corners @ np.array([[c, s], [-s, c]]) + [0.02, -0.01]
    P = np.column_stack([xy, np.ones(4)])
    model = ImageMoments(np.column_stack([corners, np.zeros(4)]), FOCAL, CENTRE)
    x_g, y_g, a, alpha = model.measure(P)
    assert x_g == pytest.approx(FOCAL[0] * 0.02 + CENTRE[0], abs=1e-9)
    assert y_g == pytest.approx(FOCAL[1] * -0.01 + CENTRE[1], abs=1e-9)
    assert a == pytest.approx(FOCAL[0] * FOCAL[1] * 0.12 * 0.06, rel=1e-12)
    assert alpha == pytest.approx(angle, abs=1e-12)
    np.testing.assert_allclose(model.measure(P[::-1]), model.measure(P), atol=1e-9)  # either sense


def test_the_point_jacobian_is_the_derivative_of_the_features() -> None:
    model = ImageMoments(PENTAGON, FOCAL, CENTRE)
    P = seen(PENTAGON)
    J, h = model.point_jacobian(P), 1e-6
    numeric = np.empty_like(J)
    for k in range(P.size):
        d = np.zeros(P.size)
        d[k] = h
        d = d.reshape(P.shape)
        numeric[:, k] = (model.measure(P + d) - model.measure(P - d)) / (2 * h)
    scale = np.abs(J).max(axis=1)[:, None]  # px/m, px²/m, rad/m: each row to its own size
    np.testing.assert_allclose(J / scale, numeric / scale, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("pose", range(4))
def test_the_interaction_matrix_is_the_rate_along_camera_motion(pose: int) -> None:
    """Chaumette's closed form equals point_jacobian @ rigid_motion_map to rounding, and the
    central difference of the features along six camera twists."""
    rng = np.random.default_rng(pose)
    model = ImageMoments(PENTAGON, FOCAL, CENTRE)
    P = seen(PENTAGON, rng.uniform(-0.5, 0.5, 3), [*rng.uniform(-0.1, 0.1, 2), 0.5 + pose / 4])
    L = model.interaction_matrix(P)
    composed = model.point_jacobian(P) @ rigid_motion_map(P)
    scale = np.abs(L).max(axis=1)[:, None]
    np.testing.assert_allclose(L / scale, composed / scale, rtol=1e-10, atol=1e-12)
    h = 1e-6
    for xi in np.eye(6):
        R = pin.exp3(-h * xi[3:])  # the static points seen from a camera moved by h ξ
        ahead = (P - h * xi[:3]) @ R.T
        R = pin.exp3(h * xi[3:])
        behind = (P + h * xi[:3]) @ R.T
        rate = model.error(model.measure(ahead), model.measure(behind)) / (2 * h)
        scale = np.abs(L).max(axis=1)
        np.testing.assert_allclose(rate / scale, L @ xi / scale, rtol=1e-5, atol=1e-7)


def test_the_orientation_error_is_taken_modulo_pi() -> None:
    model = ImageMoments(PENTAGON, FOCAL, CENTRE)
    e = model.error(np.array([0.0, 0.0, 0.0, 1.5]), np.array([0.0, 0.0, 0.0, -1.5]))
    assert e[3] == pytest.approx(3.0 - math.pi)
    assert model.error(np.zeros(4), np.zeros(4))[3] == 0.0


@pytest.mark.parametrize(
    ("points", "message"),
    [
        ([[-0.05, -0.05, 0], [0.05, -0.05, 0], [0.05, 0.05, 0], [-0.05, 0.05, 0]], "isotropic"),
        ([[-0.06, -0.03, 0], [0.06, 0.03, 0], [0.06, -0.03, 0], [-0.06, 0.03, 0]], "in order"),
        ([[0, 0, 0], [0.1, 0, 0]], "N >= 3"),
    ],
    ids=["square", "crossed", "two points"],
)
def test_targets_without_moments_or_orientation_are_refused(points, message) -> None:
    with pytest.raises(CameraError, match=message):
        ImageMoments(points, FOCAL, CENTRE)


def test_the_model_is_a_feature_model_by_name() -> None:
    assert FEATURE_MODELS.resolve("moments") is ImageMoments
    _, x_g, y_g, _ = _central(_raw_moments(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])))
    assert (x_g, y_g) == pytest.approx((1 / 3, 1 / 3))


@pytest.fixture(scope="module")
def shipped():
    exp = load_experiment("ur5_eye_in_hand_moments.yaml")
    return exp, exp.run()


def test_the_shipped_moment_config_converges_at_the_gain_rate(shipped) -> None:
    """Each of the four features decays as exp(−K_k t) (K_k = 1/s) from the start's 30-145 px,
    800 px² and 0.1 rad errors: measured slopes −1.000 to 1e-6."""
    exp, result = shipped
    assert result.stop_reason is None
    t, e = result["t"], result["e_s"]
    assert np.abs(e[0]) == pytest.approx([30.0, 144.5, 818.5, 0.0968], rel=0.01)
    window = (t >= 1.0) & (t <= 7.0)
    for i in range(4):
        slope = np.polyfit(t[window], np.log(np.abs(e[window, i])), 1)[0]
        assert slope == pytest.approx(-1.0, rel=1e-3), exp.scene.features.names[i]
    assert np.all(np.abs(e[-1]) < 1e-3 * np.abs(e[0]))


def test_u_dot_is_the_rate_of_u_along_the_true_motion(shipped) -> None:
    """The generic loop models the image velocity with the moments' own Jacobian: with the
    exact model its u̇ is the rate of u along the true motion (central difference, 1e-4)."""
    exp, _ = shipped
    runner = exp.runner()
    loop, scene, data = runner.kinematic, exp.scene, exp.plant.new_data()
    assert isinstance(loop, FeatureIBVS)
    rng, h = np.random.default_rng(4), 1e-5
    for _ in range(3):
        q, v = exp.q0 + rng.uniform(-0.05, 0.05, 6), rng.normal(size=6)
        s_d, s_d_dot, s_d_ddot = scene.measure(q, v, data).s, rng.normal(size=4), rng.normal(size=4)

        def u_at(e, q=q, v=v, s_d=s_d, s_d_dot=s_d_dot, s_d_ddot=s_d_ddot):
            s = scene.measure(q + e * v, v, data).s
            sd = s_d + e * s_d_dot + 0.5 * e * e * s_d_ddot
            inp = FeatureInput(q + e * v, v, s, sd, s_d_dot + e * s_d_ddot, s_d_ddot)
            return loop.compute(0.3 + e, np.zeros(0), inp)[0]

        expected = (u_at(h).u - u_at(-h).u) / (2 * h)
        np.testing.assert_allclose(u_at(0.0).u_dot, expected, rtol=1e-4, atol=1e-6)


def test_a_sphere_target_is_refused_by_the_generic_loop() -> None:
    spec = ExperimentSpec.load("paper_3r.yaml").set("kinematic_loop", {"type": "feature_ibvs"})
    with pytest.raises(ValueError, match="needs a point target"):
        spec.build()


@pytest.mark.parametrize("model", ["points", "moments"])
def test_the_generic_loop_passes_check_controller(model) -> None:
    """On image points (the harness's default model for a loop of any kind) and on a
    rectangle's moments given as features=."""
    if model == "points":
        passed = check_controller(FeatureIBVS, params={"K_k": 1.5})
    else:
        corners = [[-0.06, -0.03, 0.0], [0.06, -0.03, 0.0], [0.06, 0.03, 0.0], [-0.06, 0.03, 0.0]]
        rectangle = ImageMoments(corners, [600.0, 600.0], [0.0, 0.0])
        passed = check_controller(FeatureIBVS, params={"K_k": 1.5}, features=rectangle)
    assert "u_dot_model" in passed and "yaml_roundtrip" in passed


def test_a_vertex_on_an_edge_changes_nothing() -> None:
    """A rectangle with a sixth vertex in the middle of an edge (its first three vertices on
    a line: the plane comes from every vertex) has the rectangle's features and matrix."""
    rectangle = [[-0.06, -0.03, 0], [0.06, -0.03, 0], [0.06, 0.03, 0], [-0.06, 0.03, 0]]
    padded = [rectangle[0], [0.0, -0.03, 0], *rectangle[1:]]
    plain, extra = ImageMoments(rectangle, FOCAL, CENTRE), ImageMoments(padded, FOCAL, CENTRE)
    P, P6 = seen(rectangle), seen(padded)
    np.testing.assert_allclose(extra.measure(P6), plain.measure(P), rtol=1e-12)
    np.testing.assert_allclose(
        extra.interaction_matrix(P6), plain.interaction_matrix(P), rtol=1e-9, atol=1e-9
    )
