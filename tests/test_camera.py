"""Camera model, features, feature Jacobian (eq. 4-10) and the sphere target."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vservo.model.camera import Camera, CameraError, SphereTarget, rotation_from_sequence
from vservo.model.robot import Robot

F_PAPER = 581.816
BETA = 0.1


@pytest.fixture(scope="module")
def robot_3r() -> Robot:
    return Robot.load("paper_3r")


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.load("ur5")


def paper_camera(phi_deg: float = 0.0, **kwargs) -> Camera:
    return Camera(
        focal=[F_PAPER, F_PAPER],
        principal_point=[0.0, 0.0],
        rotation=rotation_from_sequence([("x", 180.0), ("z", phi_deg)]),
        position=[0.0, 0.0, 1.0],
        **kwargs,
    )


def tilted_camera(rng: np.random.Generator) -> Camera:
    """A camera 2.5 m above the base looking down, tilted, with non-square pixels."""
    rotation = rotation_from_sequence(
        [
            ("x", 180.0 + rng.uniform(-15, 15)),
            ("y", rng.uniform(-15, 15)),
            ("z", rng.uniform(-180, 180)),
        ]
    )
    return Camera(
        focal=rng.uniform(400, 800, 2),
        principal_point=rng.uniform(-50, 50, 2),
        rotation=rotation,
        position=[0.1, -0.2, 2.5],
    )


# ---------------------------------------------------------------------------- rotations
def test_rotation_sequence_composes_left_to_right():
    Rx = rotation_from_sequence([("x", 90.0)])
    Rz = rotation_from_sequence([("z", 90.0)])
    np.testing.assert_array_equal(Rx, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    np.testing.assert_array_equal(Rz, [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_array_equal(rotation_from_sequence([("x", 90.0), ("z", 90.0)]), Rx @ Rz)
    np.testing.assert_array_equal(rotation_from_sequence([]), np.eye(3))


def test_rotation_sequence_degrees_radians_and_exact_right_angles():
    np.testing.assert_array_equal(
        rotation_from_sequence([("x", 180.0), ("z", 0.0)]), np.diag([1.0, -1.0, -1.0])
    )
    R_deg = rotation_from_sequence([("Y", 37.0), ("z", -270.0)])
    R_rad = rotation_from_sequence(
        [("y", math.radians(37.0)), ("z", -1.5 * math.pi)], degrees=False
    )
    np.testing.assert_allclose(R_deg, R_rad, atol=1e-15)
    c, s = math.cos(math.radians(37.0)), math.sin(math.radians(37.0))
    np.testing.assert_allclose(
        rotation_from_sequence([("y", 37.0)]), [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-16
    )


@pytest.mark.parametrize(
    ("sequence", "match"),
    [
        ([("w", 10.0)], "unknown axis 'w'; valid axes: x, y, z"),
        ([("x", 10.0, 3)], "entry 0 must be an \\(axis, angle\\) pair"),
        ([("x", 1.0), "z"], "entry 1 must be an"),
        ([("x", float("nan"))], "angle must be a finite number"),
        ([("x", "ten")], "angle must be a finite number"),
    ],
)
def test_rotation_sequence_errors(sequence, match):
    with pytest.raises(CameraError, match=match):
        rotation_from_sequence(sequence)


# ---------------------------------------------------------------------------- projection
def test_paper_initial_features(robot_3r):
    p_b = robot_3r.target_position(np.array([0.0, -math.pi / 4, math.pi / 2]))
    p_v = paper_camera().features(p_b, BETA)
    np.testing.assert_allclose(p_v, [213.93, 0.0, 100.0], atol=5e-3)
    p_xy, z_c = paper_camera().project(p_b)
    np.testing.assert_allclose(p_xy, p_v[:2], rtol=1e-15)
    assert z_c == pytest.approx(1.0, abs=1e-15)


def test_camera_matrices():
    rng = np.random.default_rng(0)
    camera = tilted_camera(rng)
    np.testing.assert_allclose(camera.K_perp, np.diag(camera.focal) @ camera.rotation[:2])
    np.testing.assert_array_equal(camera.K_z, camera.rotation[2])
    p_b = np.array([0.3, 0.2, 0.4])
    p_cam = camera.rotation @ (p_b - camera.position)
    p_xy, z_c = camera.project(p_b)
    np.testing.assert_allclose(
        p_xy, camera.focal * p_cam[:2] / p_cam[2] + camera.principal_point, rtol=1e-14
    )
    assert z_c == pytest.approx(p_cam[2], rel=1e-15)


def test_measure_matches_features_and_area_rate(robot_3r, ur5):
    rng = np.random.default_rng(1)
    h = 1e-6
    for robot, camera in ((robot_3r, paper_camera(35.0)), (ur5, tilted_camera(rng))):
        for _ in range(5):
            q = rng.uniform(-math.pi, math.pi, robot.n) * (0.3 if robot is robot_3r else 1.0)
            if robot is robot_3r:
                q += [0.0, -math.pi / 4, math.pi / 2]
            v = rng.standard_normal(robot.n)
            p_b = robot.target_position(q)
            p_v, a_dot = camera.measure(p_b, robot.target_jacobian(q) @ v, BETA)
            np.testing.assert_allclose(p_v, camera.features(p_b, BETA), rtol=1e-14)
            a_plus = camera.features(robot.target_position(q + h * v), BETA)[2]
            a_minus = camera.features(robot.target_position(q - h * v), BETA)[2]
            assert a_dot == pytest.approx((a_plus - a_minus) / (2 * h), rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("name", ["ur5", "paper_3r"])
def test_feature_jacobian_vs_finite_differences(name, robot_3r, ur5):
    robot = ur5 if name == "ur5" else robot_3r
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(5):
        camera = tilted_camera(rng)
        q = rng.uniform(-math.pi, math.pi, robot.n)
        p_b = robot.target_position(q)
        assert camera.visibility(p_b) is None
        J_star = camera.feature_jacobian(p_b, robot.target_jacobian(q), BETA)
        assert J_star.shape == (3, robot.n)
        for _ in range(3):
            d = rng.standard_normal(robot.n)
            fd = (
                camera.features(robot.target_position(q + h * d), BETA)
                - camera.features(robot.target_position(q - h * d), BETA)
            ) / (2 * h)
            np.testing.assert_allclose(J_star @ d, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def test_feature_jacobian_determinant(robot_3r):
    """det J* = −2 β³ a^{5/2} fα_x fα_y det J for n = 3, whatever p_xy and O_c (math.md §1)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        camera = tilted_camera(rng)
        beta = rng.uniform(0.05, 0.2)
        q = rng.uniform(-math.pi, math.pi, 3)
        p_b, J = robot_3r.target_position(q), robot_3r.target_jacobian(q)
        a = camera.features(p_b, beta)[2]
        expected = -2 * beta**3 * a**2.5 * np.prod(camera.focal) * np.linalg.det(J)
        det = np.linalg.det(camera.feature_jacobian(p_b, J, beta))
        assert det == pytest.approx(expected, rel=1e-10)


# ---------------------------------------------------------------------------- visibility
def test_visibility_reasons():
    camera = paper_camera(image_bounds=[[-320.0, 320.0], [-240.0, 240.0]])
    assert camera.visibility([0.3677, 0.0, 0.0]) is None
    assert paper_camera().visibility([5.0, 3.0, 0.0]) is None  # unbounded image
    reason = camera.visibility([0.0, 0.0, 1.12])
    assert reason == "target behind the camera (z_c = -0.12 m)"
    reason = camera.visibility([1.3962, -0.00688, 0.0])
    assert reason == (
        "target outside the image (x_c = 812.3 px, y_c = 4.0 px; bounds x [-320, 320] px, "
        "y [-240, 240] px)"
    )
    assert "outside the image" in camera.visibility([0.0, 0.5, 0.0])


def test_depth_dependent_methods_raise_behind_the_camera():
    camera = paper_camera()
    behind = np.array([0.1, 0.0, 1.5])
    for call in (
        lambda: camera.project(behind),
        lambda: camera.features(behind, BETA),
        lambda: camera.measure(behind, np.zeros(3), BETA),
        lambda: camera.feature_jacobian(behind, np.eye(3), BETA),
    ):
        with pytest.raises(CameraError, match="behind the camera"):
            call()
    with pytest.raises(CameraError, match="behind the camera"):
        camera.features([0.1, 0.0, 1.0], BETA)  # in the camera plane, z_c = 0


# ---------------------------------------------------------------------------- validation
def camera_kwargs(**changes):
    kwargs = {
        "focal": [F_PAPER, F_PAPER],
        "principal_point": [0.0, 0.0],
        "rotation": np.eye(3),
        "position": [0.0, 0.0, 1.0],
    }
    kwargs.update(changes)
    return kwargs


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"rotation": 1.01 * np.eye(3)}, "rotation is not a rotation matrix"),
        ({"rotation": np.diag([1.0, 1.0, -1.0])}, "det R = -1"),
        ({"rotation": np.eye(3) + 1e-6}, "not a rotation matrix"),
        ({"rotation": np.eye(2)}, "rotation must have shape \\(3, 3\\)"),
        ({"focal": [581.0, 0.0]}, "focal .* must be > 0"),
        ({"focal": [-1.0, 581.0]}, "focal .* must be > 0"),
        ({"focal": [581.0]}, "focal must have shape \\(2,\\)"),
        ({"principal_point": [0.0, float("inf")]}, "principal_point must be finite"),
        ({"position": [0.0, 0.0]}, "position must have shape \\(3,\\)"),
        ({"position": ["a", 0, 0]}, "position must be numeric"),
        ({"image_bounds": [[0.0, 640.0], [480.0, 480.0]]}, "y_min = 480 px must be < y_max"),
        ({"image_bounds": [[10.0, -10.0], [0.0, 1.0]]}, "x_min = 10 px must be < x_max"),
        ({"image_bounds": [0.0, 640.0]}, "image_bounds must have shape \\(2, 2\\)"),
    ],
)
def test_camera_validation(changes, match):
    with pytest.raises(CameraError, match=match):
        Camera(**camera_kwargs(**changes))


def test_camera_is_frozen_and_read_only():
    camera = Camera(**camera_kwargs(rotation=rotation_from_sequence([("x", 180), ("z", 20)])))
    assert camera.focal.dtype == float and camera.rotation.shape == (3, 3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        camera.focal = np.ones(2)
    for array in (camera.focal, camera.rotation, camera.K_perp, camera.K_z, camera.position):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    assert issubclass(CameraError, ValueError)


# ---------------------------------------------------------------------------- sphere target
def test_sphere_radius_beta_conversion():
    camera = paper_camera()
    radius = SphereTarget(beta=0.1).radius_for(camera)
    assert radius == pytest.approx(9.697e-3, abs=1e-6)
    assert SphereTarget(beta=0.1).beta_for(camera) == 0.1
    assert SphereTarget(radius=radius).beta_for(camera) == pytest.approx(0.1, rel=1e-14)
    assert SphereTarget(radius=0.02).radius_for(camera) == 0.02
    skewed = Camera(**camera_kwargs(focal=[400.0, 900.0]))
    beta = SphereTarget(radius=0.01).beta_for(skewed)
    assert beta == pytest.approx(1 / (0.01 * math.sqrt(math.pi * 400 * 900)), rel=1e-14)
    # the area law: a small on-axis sphere's disc area π fα_x fα_y r²/z² equals (β z)^-2
    z = 1.7
    assert math.pi * 400 * 900 * 0.01**2 / z**2 == pytest.approx((beta * z) ** -2, rel=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({}, "exactly one of radius"),
        ({"radius": 0.01, "beta": 0.1}, "exactly one of radius"),
        ({"radius": -0.01}, "radius must be a finite number > 0"),
        ({"beta": 0.0}, "beta must be a finite number > 0"),
        ({"beta": float("inf")}, "beta must be a finite number > 0"),
        ({"radius": "big"}, "radius must be a finite number > 0"),
    ],
)
def test_sphere_validation(kwargs, match):
    with pytest.raises(CameraError, match=match):
        SphereTarget(**kwargs)


def test_look_at_puts_the_target_on_the_optical_axis():
    from vservo.model.camera import look_at_rotation

    position, target = np.array([1.3, 0.4, 0.9]), np.array([0.4, -0.1, 0.3])
    R = look_at_rotation(position, target)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    camera = Camera(np.array([600.0, 600.0]), np.zeros(2), R, position)
    p_xy, z = camera.project(target)
    np.testing.assert_allclose(p_xy, 0.0, atol=1e-9)
    assert z == pytest.approx(np.linalg.norm(target - position))
    above, _ = camera.project(target + np.array([0.0, 0.0, 0.1]))
    assert above[1] < 0.0  # "up" is up in the picture (negative image y)
    with pytest.raises(CameraError, match="parallel"):
        look_at_rotation([0, 0, 1], [0, 0, 0])
