"""Feature models in the camera frame: sphere features and image points (docs/math.md §7)."""

from __future__ import annotations

import numpy as np
import pytest
from feature_plugins import NormalizedPoints
from scipy.linalg import expm

from vservo.model.camera import Camera, CameraError, SphereTarget, rotation_from_sequence
from vservo.model.features import (
    FEATURE_MODELS,
    FeatureModel,
    ImagePoints,
    SphereFeatures,
    rigid_motion_map,
)
from vservo.plugins import PluginError

SEEDS = range(5)
H = 1e-6  # finite-difference step [m], [s]
FRONT = np.array([0.0, 0.0, 1.0])  # target origin 1 m ahead of the camera [m]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0.0:
        q[:, 0] *= -1.0
    return q


def random_sphere(rng: np.random.Generator) -> tuple[SphereFeatures, np.ndarray]:
    """Sphere features with random intrinsics and a visible centre (Z in [0.5, 2] m)."""
    model = SphereFeatures(rng.uniform(400, 800, 2), rng.uniform(-50, 50, 2), rng.uniform(0.05, 1))
    Z = rng.uniform(0.5, 2.0)
    return model, np.array([[*rng.uniform(-0.4, 0.4, 2) * Z, Z]])


def random_points(rng: np.random.Generator) -> tuple[ImagePoints, np.ndarray]:
    """4-7 points on a random plane of the target frame, posed randomly 1-2 m in front."""
    n = int(rng.integers(4, 8))
    plane = np.column_stack((rng.uniform(-0.1, 0.1, (n, 2)), np.zeros(n)))
    points = plane @ random_rotation(rng).T + rng.uniform(-0.05, 0.05, 3)
    model = ImagePoints(points, rng.uniform(400, 800, 2), rng.uniform(200, 400, 2))
    offset = np.array([*rng.uniform(-0.2, 0.2, 2), rng.uniform(1.0, 2.0)])
    return model, points @ random_rotation(rng).T + offset


def random_normalized(rng: np.random.Generator) -> tuple[NormalizedPoints, np.ndarray]:
    """A plugin model (tests/feature_plugins.py) on the points of :func:`random_points`."""
    model, P = random_points(rng)
    return NormalizedPoints(model.points, model.focal, model.principal_point, gain=2.0), P


RANDOM_MODELS = {"sphere": random_sphere, "points": random_points, "plugin": random_normalized}


def camera_flow(P: np.ndarray, twist: np.ndarray, t: float) -> np.ndarray:
    """Camera-frame points of a static target after the camera moved for ``t`` seconds.

    The camera keeps the twist ``[v; ω]`` constant in its own frame, so its pose relative to
    its initial frame is ``T(t) = expm(t [[ω]×, v; 0, 0])`` (rotation ``R``, origin ``p``), and a
    static point P is seen at ``Rᵀ (P − p)``.
    """
    v, w = twist[:3], twist[3:]
    hat = np.zeros((4, 4))
    hat[:3, :3] = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]
    hat[:3, 3] = v
    T = expm(t * hat)
    return (P - T[:3, 3]) @ T[:3, :3]


# ---------------------------------------------------------------------------- derivatives
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", RANDOM_MODELS)
def test_point_jacobian_vs_finite_differences(kind, seed):
    model, P = RANDOM_MODELS[kind](np.random.default_rng(seed))
    J = model.point_jacobian(P)
    assert J.shape == (model.size, P.size)
    J_fd = np.empty_like(J)
    for k in range(P.size):
        dP = np.zeros(P.size)
        dP[k] = H
        dP = dP.reshape(P.shape)
        J_fd[:, k] = (model.measure(P + dP) - model.measure(P - dP)) / (2 * H)
    np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-6 * np.abs(J).max())


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", RANDOM_MODELS)
def test_interaction_matrix_vs_camera_motion(kind, seed):
    rng = np.random.default_rng(100 + seed)
    model, P = RANDOM_MODELS[kind](rng)
    twist = np.concatenate((rng.normal(scale=0.3, size=3), rng.normal(scale=0.5, size=3)))
    L = model.interaction_matrix(P)
    assert L.shape == (model.size, 6)
    G = rigid_motion_map(P)
    # the map is the derivative of the exact camera flow at t = 0 ...
    P_dot = (camera_flow(P, twist, H) - camera_flow(P, twist, -H)) / (2 * H)
    np.testing.assert_allclose(G @ twist, P_dot.ravel(), rtol=0, atol=1e-8)
    # ... the closed form is the point Jacobian composed with it ...
    np.testing.assert_allclose(L, model.point_jacobian(P) @ G, rtol=0, atol=1e-12 * np.abs(L).max())
    # ... and it predicts the feature rate along the flow
    s_dot = (model.measure(camera_flow(P, twist, H)) - model.measure(camera_flow(P, twist, -H))) / (
        2 * H
    )
    np.testing.assert_allclose(L @ twist, s_dot, rtol=0, atol=1e-6 * np.abs(L @ twist).max())


def test_sphere_interaction_matrix_on_the_axis():
    """Moving forward grows the area, moving right shifts the image left, as in IBVS texts."""
    model = SphereFeatures([500.0, 600.0], [10.0, -5.0], beta=0.1)
    Z = 2.0
    a = (0.1 * Z) ** -2
    expected = [
        [-500.0 / Z, 0, 0, 0, -500.0, 0],
        [0, -600.0 / Z, 0, 600.0, 0, 0],
        [0, 0, 2 * a / Z, 0, 0, 0],
    ]
    np.testing.assert_allclose(model.interaction_matrix([[0.0, 0.0, Z]]), expected, rtol=1e-15)


def test_rigid_motion_map_blocks():
    P = np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, 0.5]])
    G = rigid_motion_map(P)
    assert G.shape == (6, 6)
    rng = np.random.default_rng(7)
    v, w = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(G @ np.concatenate((v, w)), (-v - np.cross(w, P)).ravel())
    with pytest.raises(CameraError, match=r"shape \(N, 3\)"):
        rigid_motion_map([1.0, 2.0, 3.0])


# ---------------------------------------------------------------------------- sphere = Camera
def random_camera(rng: np.random.Generator) -> Camera:
    rotation = rotation_from_sequence(
        [
            ("x", 180.0 + rng.uniform(-20, 20)),
            ("y", rng.uniform(-20, 20)),
            ("z", rng.uniform(-180, 180)),
        ]
    )
    return Camera(
        focal=rng.uniform(400, 800, 2),
        principal_point=rng.uniform(-50, 50, 2),
        rotation=rotation,
        position=rng.uniform(-0.3, 0.3, 3) + np.array([0.0, 0.0, 2.0]),
        image_bounds=[[-320.0, 320.0], [-240.0, 240.0]],
    )


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("target", [SphereTarget(beta=0.1), SphereTarget(radius=0.02)])
def test_sphere_features_equal_camera_measure(seed, target):
    rng = np.random.default_rng(200 + seed)
    camera = random_camera(rng)
    beta = target.beta_for(camera)
    model = SphereFeatures.from_camera(camera, target)
    assert model.beta == beta
    np.testing.assert_array_equal(model.focal, camera.focal)
    np.testing.assert_array_equal(model.principal_point, camera.principal_point)
    R = camera.rotation
    for _ in range(20):
        P = np.array([[*rng.uniform(-0.5, 0.5, 2), rng.uniform(0.3, 3.0)]])
        p_b = camera.position + R.T @ P[0]
        p_b_dot = rng.normal(size=3)
        s, a_dot = camera.measure(p_b, p_b_dot, beta)
        np.testing.assert_allclose(model.measure(P), s, rtol=1e-12, atol=1e-12)
        J_P = model.point_jacobian(P)
        np.testing.assert_allclose(J_P[2] @ (R @ p_b_dot), a_dot, rtol=1e-12)
        J = rng.normal(size=(3, 4))  # a target Jacobian, ṗ_b = J θ̇
        np.testing.assert_allclose(
            J_P @ R @ J, camera.feature_jacobian(p_b, J, beta), rtol=1e-12, atol=1e-9
        )


def test_sphere_visibility_mirrors_camera():
    camera = random_camera(np.random.default_rng(3))
    model = SphereFeatures.from_camera(camera, SphereTarget(beta=0.1))
    R = camera.rotation
    cases = {
        "visible": [[0.05, -0.1, 1.0]],
        "behind": [[0.0, 0.0, -0.12]],
        "just behind": [[0.3, 0.0, -1e-3]],
        "outside": [[1.5, 0.0, 1.0]],
        "outside below": [[0.0, 0.9, 2.0]],
    }
    for name, P in cases.items():
        P = np.array(P)
        expected = camera.visibility(camera.position + R.T @ P[0])
        reason = model.visibility(P, camera.image_bounds)
        assert (reason is None) == (expected is None), name
        if expected is not None:
            assert reason.split(" (")[0] == expected.split(" (")[0], name


# ---------------------------------------------------------------------------- image points
def test_square_target_layout_and_names():
    model = ImagePoints.square(0.2, [500.0, 500.0], [320.0, 240.0])
    np.testing.assert_array_equal(
        model.points, [[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]]
    )
    assert model.size == 8
    assert model.names == ("u0", "v0", "u1", "v1", "u2", "v2", "u3", "v3")
    assert model.units == ("px",) * 8
    s = model.measure(model.points + FRONT)
    np.testing.assert_allclose(s, [270, 190, 370, 190, 370, 290, 270, 290], rtol=1e-15)
    with pytest.raises(ValueError, match="read-only"):
        model.points[0, 0] = 1.0
    with pytest.raises(CameraError, match="side must be a finite number > 0"):
        ImagePoints.square(0.0, [500.0, 500.0], [320.0, 240.0])


def test_image_points_interaction_matrix_rank_at_fronto_parallel_pose():
    model = ImagePoints.square(0.2, [600.0, 550.0], [320.0, 240.0])
    P = model.points + FRONT
    L = model.interaction_matrix(P)
    assert np.linalg.matrix_rank(L) == 6
    sigma = np.linalg.svd(L, compute_uv=False)
    assert sigma[-1] > 1e-3 * sigma[0]
    assert np.linalg.matrix_rank(L[:4]) == 4  # two points fix only four of the six motions


def test_depths():
    model, P = random_points(np.random.default_rng(11))
    Z = model.depths(P)
    np.testing.assert_array_equal(Z, P[:, 2])
    Z[0] = -1.0
    assert P[0, 2] > 0.0
    with pytest.raises(CameraError, match=r"must have shape \(1, 3\), got shape \(3,\)"):
        SphereFeatures([500.0, 500.0], [0.0, 0.0], 0.1).depths([0.0, 0.0, 1.0])


SQUARE = [[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]]


@pytest.mark.parametrize(
    ("points", "match"),
    [
        (SQUARE[:3], "need N >= 4 points"),
        ([[0.0, 0.0]] * 4, r"shape \(N, 3\)"),
        ([["a", 0, 0]] * 4, "numeric"),
        ([*SQUARE[:2], [0.1, np.nan, 0.0], SQUARE[3]], r"point 2 is not finite"),
        ([*SQUARE[:3], SQUARE[0]], "points 0 and 3 coincide"),
        ([*SQUARE[:3], [-0.1, -0.1, 1e-12]], "points 0 and 3 coincide"),
        ([*SQUARE[:2], [0.1, 0.1, 1e-6], SQUARE[3]], "not coplanar: point"),
        ([[0.0, 0.0, 0.0], [0.1, 0.1, 0.1], [0.2, 0.2, 0.2], [-0.3, -0.3, -0.3]], "collinear"),
    ],
)
def test_image_points_validation(points, match):
    with pytest.raises(CameraError, match=match) as error:
        ImagePoints(points, [500.0, 500.0], [320.0, 240.0])
    assert isinstance(error.value, ValueError)
    assert error.value.key == "points"


def test_coplanarity_tolerance_is_relative_to_the_target():
    """A tilted plane far from the origin passes; the tolerance scales with the extent."""
    R = random_rotation(np.random.default_rng(5))
    far = np.array(SQUARE) @ R.T + [50.0, -30.0, 20.0]
    ImagePoints(far, [500.0, 500.0], [320.0, 240.0])
    # lifting one corner by d leaves residuals ±d/4 about the best-fit plane; extent 0.141 m
    for scale in (1.0, 1e-6):
        lifted = np.array(SQUARE) * scale
        lifted[2, 2] = 1e-10 * scale  # 1.8e-10 relative: coplanar
        ImagePoints(lifted, [500.0, 500.0], [320.0, 240.0])
        lifted[2, 2] = 1e-8 * scale  # 1.8e-8 relative: not
        with pytest.raises(CameraError, match="not coplanar: point"):
            ImagePoints(lifted, [500.0, 500.0], [320.0, 240.0])


@pytest.mark.parametrize(
    ("make", "match", "key"),
    [
        (lambda: SphereFeatures([500.0, 0.0], [0.0, 0.0], 0.1), "focal", "focal"),
        (lambda: SphereFeatures([500.0, 500.0], [0.0], 0.1), "principal_point", "principal_point"),
        (lambda: SphereFeatures([500.0, 500.0], [0.0, 0.0], -0.1), "beta", None),
        (lambda: SphereFeatures([500.0, 500.0], [0.0, 0.0], "x"), "beta .* got 'x'", None),
        (lambda: ImagePoints(SQUARE, [np.inf, 500.0], [0.0, 0.0]), "focal", "focal"),
    ],
)
def test_intrinsics_validation(make, match, key):
    with pytest.raises(CameraError, match=match) as error:
        make()
    assert error.value.key == key


# ---------------------------------------------------------------------------- visibility
def test_visibility_reasons():
    model = ImagePoints.square(0.2, [500.0, 500.0], [320.0, 240.0])
    bounds = [[0.0, 640.0], [0.0, 480.0]]
    P = model.points + FRONT
    assert model.visibility(P, bounds) is None
    assert model.visibility(P + np.array([0.6, 0.0, 0.0])) is None  # unbounded image
    assert model.visibility(P + np.array([0.6, 0.0, 0.0]), bounds) == (
        "point 1 outside the image (x = 670.0 px, y = 190.0 px; bounds x [0, 640] px, "
        "y [0, 480] px)"
    )
    behind = P.copy()
    behind[2, 2] = -0.12
    assert model.visibility(behind, bounds) == "point 2 behind the camera (Z = -0.12 m)"
    close = P.copy()
    close[3, 2] = 0.004
    assert model.visibility(close) is None
    assert model.visibility(close, min_depth=0.01) == (
        "point 3 too close to the camera (Z = 0.004 m <= min_depth = 0.01 m)"
    )
    close[3, 2] = 0.01
    assert "point 3 too close" in model.visibility(close, min_depth=0.01)
    on_the_bound = ImagePoints.square(0.5, [512.0, 512.0], [320.0, 240.0])
    P_bound = on_the_bound.points + np.array([0.375, 0.0, 1.0])
    assert on_the_bound.measure(P_bound)[2] == 640.0
    assert on_the_bound.visibility(P_bound, bounds) is None  # bounds are inclusive
    assert "point 1 outside" in on_the_bound.visibility(
        P_bound + np.array([1e-9, 0.0, 0.0]), bounds
    )
    sphere = SphereFeatures([500.0, 500.0], [0.0, 0.0], 0.1)
    assert sphere.visibility([[0.0, 0.0, 0.0]]) == "target behind the camera (Z = 0 m)"
    with pytest.raises(CameraError, match="x_min = 640 px must be < x_max = 0 px") as error:
        model.visibility(P, [[640.0, 0.0], [0.0, 480.0]])
    assert error.value.key == "image_bounds"
    with pytest.raises(CameraError, match="min_depth"):
        model.visibility(P, min_depth=-1.0)


@pytest.mark.parametrize("method", ["measure", "point_jacobian", "interaction_matrix"])
def test_depth_dependent_methods_refuse_points_behind_the_camera(method):
    model = ImagePoints.square(0.2, [500.0, 500.0], [320.0, 240.0])
    P = model.points + FRONT
    P[2, 2] = 0.0
    with pytest.raises(CameraError, match="point 2 behind the camera"):
        getattr(model, method)(P)
    with pytest.raises(CameraError, match="target behind the camera"):
        getattr(SphereFeatures([500.0, 500.0], [0.0, 0.0], 0.1), method)([[0.0, 0.0, -1.0]])
    with pytest.raises(CameraError, match=r"must have shape \(4, 3\), got shape \(3, 3\)"):
        getattr(model, method)(P[:3])


def test_feature_model_is_abstract():
    with pytest.raises(TypeError, match="abstract"):
        FeatureModel(np.zeros((1, 3)), ("x",), ("px",), [1.0, 1.0], [0.0, 0.0])


# ---------------------------------------------------------------------------- the family
def test_feature_models_are_a_plugin_family():
    assert FEATURE_MODELS.resolve("image_points") is ImagePoints
    assert FEATURE_MODELS.resolve("feature_plugins:NormalizedPoints") is NormalizedPoints
    corners = [[-0.05, -0.05, 0.0], [0.05, -0.05, 0.0], [0.05, 0.05, 0.0], [-0.05, 0.05, 0.0]]
    spec = {"type": "feature_plugins:NormalizedPoints", "gain": 3.0}
    model = FEATURE_MODELS.build(spec, corners, [500.0, 500.0], [0.0, 0.0], skip=("points",))
    assert model.gain == 3.0 and model.kind == "normalized_points"
    with pytest.raises(PluginError, match="Did you mean 'image_points'"):
        FEATURE_MODELS.resolve("image_point")
    with pytest.raises(PluginError, match=r"unknown option 'gian'.*Did you mean 'gain'"):
        FEATURE_MODELS.build({"type": spec["type"], "gian": 1.0}, corners, [1, 1], [0, 0])
    assert ImagePoints.kind == "points" and SphereFeatures.kind == "sphere"


def test_with_intrinsics_is_the_model_through_other_intrinsics():
    model, P = random_points(np.random.default_rng(3))
    other = model.with_intrinsics([700.0, 650.0], [10.0, 20.0])
    assert type(other) is ImagePoints and model.focal.tolist() != [700.0, 650.0]
    fresh = ImagePoints(model.points, [700.0, 650.0], [10.0, 20.0])
    np.testing.assert_array_equal(other.measure(P), fresh.measure(P))
    with pytest.raises(CameraError, match="focal"):
        model.with_intrinsics([0.0, 1.0], [0.0, 0.0])
