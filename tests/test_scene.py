"""Image-point scenes: features and their joint Jacobian along joint motion, for both mounts,
and the sphere seen through a view equal to the fixed camera."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.model.camera import Camera, CameraError, SphereTarget, rotation_from_sequence
from vservo.model.features import ImagePoints, SphereFeatures
from vservo.model.mounts import WORLD_FRAME, CameraMount, TargetMount, View
from vservo.model.robot import TARGET_FRAME, Robot
from vservo.model.scene import PointScene

Q_STAR = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
FEATURES = ImagePoints.square(0.1, [600.0, 600.0], [320.0, 240.0])
BOUNDS = [[0.0, 640.0], [0.0, 480.0]]


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.1])


def eye_in_hand(robot: Robot) -> PointScene:
    """The shipped ur5_eye_in_hand_point_ibvs scene: camera on tool0, square on the floor."""
    camera = CameraMount("tool0", np.eye(3), [0.0, 0.0, 0.05])
    target = TargetMount(WORLD_FRAME, rotation_from_sequence([("x", 180.0)]), [0.61, 0.11, -0.3])
    return PointScene(robot, camera, target, FEATURES, BOUNDS)


def eye_to_hand(robot: Robot) -> PointScene:
    """The shipped ur5_eye_to_hand_points scene: camera above, square on the tool."""
    camera = CameraMount(WORLD_FRAME, rotation_from_sequence([("x", 180.0)]), [0.6, 0.1, 0.9])
    target = TargetMount("tool0", rotation_from_sequence([("x", 180.0)]), [0.0, 0.0, 0.1])
    return PointScene(robot, camera, target, FEATURES, BOUNDS)


SCENES = {"eye_in_hand": eye_in_hand, "eye_to_hand": eye_to_hand}


@pytest.mark.parametrize("kind", SCENES)
def test_feature_jacobian_matches_finite_differences_along_joint_motion(ur5, kind) -> None:
    scene = SCENES[kind](ur5)
    rng = np.random.default_rng(2)
    data = ur5.new_data()
    h = 1e-6
    for _ in range(5):
        q, v = Q_STAR + rng.uniform(-0.1, 0.1, 6), rng.normal(size=6)
        m = scene.measure(q, v, data, jacobian=True)
        fd = (scene.features_at(q + h * v) - scene.features_at(q - h * v)) / (2 * h)
        np.testing.assert_allclose(m.s_dot, fd, rtol=0, atol=1e-5)
        np.testing.assert_allclose(m.jacobian @ v, m.s_dot, rtol=0, atol=1e-9)
        # J_s = L(P) T(θ): the interaction matrix times the relative camera twist
        L = FEATURES.interaction_matrix(m.P)
        np.testing.assert_allclose(m.jacobian, L @ m.twist, rtol=0, atol=1e-8)
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            col = (scene.features_at(q + e) - scene.features_at(q - e)) / (2 * h)
            np.testing.assert_allclose(m.jacobian[:, k], col, rtol=0, atol=1e-5)


@pytest.mark.parametrize("kind", SCENES)
def test_the_shipped_scenes_see_the_square_whole(ur5, kind) -> None:
    scene = SCENES[kind](ur5)
    s = scene.features_at(Q_STAR)
    assert scene.visibility(Q_STAR, ur5.new_data()) is None
    uv = s.reshape(4, 2)
    side = np.linalg.norm(uv[1] - uv[0])
    assert 60.0 < side < 150.0  # 10 cm at 0.5-0.75 m with fα = 600 px
    assert np.all((uv > 20.0) & (uv < [620.0, 460.0]))


def test_visibility_reports_a_point_outside_the_image(ur5) -> None:
    scene = eye_in_hand(ur5)
    q = Q_STAR + np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0])  # swing the camera off the square
    reason = scene.visibility(q, ur5.new_data())
    assert reason is not None and "outside the image" in reason
    with pytest.raises(CameraError, match=r"^start: .*outside the image"):
        scene.check_visible(q, "start")


def test_on_another_model_keeps_mounts_and_features(ur5) -> None:
    scene = eye_to_hand(ur5)
    heavy = Robot.load("ur5", target_frame="tool0")
    other = scene.on(heavy)
    assert other.robot is heavy
    assert (other.camera, other.target, other.features) == (
        scene.camera,
        scene.target,
        scene.features,
    )
    np.testing.assert_array_equal(other.features_at(Q_STAR), scene.features_at(Q_STAR))


def test_the_sphere_through_a_view_is_the_fixed_camera() -> None:
    """SphereFeatures of the View's camera-frame centre equal Camera.measure on the paper 3R,
    with the camera fixed in the world or on a frame welded to it (a 'hand' that does not move
    the camera)."""
    robot = Robot.load("paper_3r")
    camera = Camera([581.816, 581.816], [0.0, 0.0], rotation_from_sequence([("x", 180.0)]),
                    [0.0, 0.0, 1.5])  # fmt: skip
    target = SphereTarget(beta=0.1)
    model = SphereFeatures.from_camera(camera, target)
    world = View(robot, CameraMount(WORLD_FRAME, camera.rotation, camera.position),
                 TargetMount(TARGET_FRAME), model.points)  # fmt: skip
    base = robot.model.frames[1].name  # the first frame after universe: fixed to the world
    assert robot.model.frames[1].parentJoint == 0
    welded = View(robot, CameraMount(base, camera.rotation, camera.position),
                  TargetMount(TARGET_FRAME), model.points)  # fmt: skip
    rng = np.random.default_rng(4)
    data = robot.new_data()
    for _ in range(5):
        q, v = np.array([0.0, -0.8, 1.6]) + rng.uniform(-0.3, 0.3, 3), rng.normal(size=3)
        kin = robot.target_kinematics(q, v, robot.new_data())
        p_v, a_dot = camera.measure(kin.p, kin.p_dot, 0.1)
        for view in (world, welded):
            k = view.kinematics(q, v, data)
            np.testing.assert_allclose(model.measure(k.P), p_v, rtol=1e-12)
            rate = model.point_jacobian(k.P) @ k.P_dot.ravel()
            np.testing.assert_allclose(rate[2], a_dot, rtol=1e-10, atol=1e-12)


# ----------------------------------------------------------------------------- plugin features
def _plugin_spec(**changes):
    from vservo import ExperimentSpec

    spec = ExperimentSpec.load("ur5_eye_to_hand_points.yaml").set(
        {
            "target.features": {"type": "feature_plugins:NormalizedPoints", "gain": 100.0},
            "kinematic_loop": {"type": "feature_plugins:JacobianIBVS", "params": {"gain": 2.0}},
            "simulation.duration": 3.0,
        }
    )
    return spec.set(changes) if changes else spec


def test_a_plugin_feature_model_named_in_yaml_runs_with_a_loop_of_its_kind() -> None:
    exp = _plugin_spec().build()
    assert type(exp.scene.features).__name__ == "NormalizedPoints"
    P = exp.scene.view.kinematics(exp.q0, np.zeros(6), exp.plant.new_data()).P
    np.testing.assert_allclose(exp.scene.features_at(exp.q0), 100.0 * (P[:, :2] / P[:, 2:]).ravel())
    result = exp.run()
    assert result.stop_reason is None
    e = np.linalg.norm(result["e_s"], axis=1)
    assert e[-1] < 2.0 * np.exp(-2.0 * 3.0) * e[0]  # converged on the plugin's features
    # exponential at the loop's gain (λ = 2/s) once the arm tracks u (computed torque, 20/s)
    t, k = result.t, np.searchsorted(result.t, [1.0, 2.0])
    rate = np.log(e[k[0]] / e[k[1]]) / (t[k[1]] - t[k[0]])
    assert rate == pytest.approx(2.0, rel=0.01)


def test_a_loop_of_another_kind_and_pixel_noise_are_refused_for_a_plugin_model() -> None:
    from vservo.experiments.config import ConfigError

    with pytest.raises(ConfigError, match=r"PointIBVS servoes on points features; this target's "
                       r"feature model gives 'normalized_points' features"):  # fmt: skip
        _plugin_spec(**{"kinematic_loop": {"type": "point_ibvs"}}).build()
    with pytest.raises(
        ConfigError, match=r"sensing.pixel_noise: is pixel noise; the feature model"
    ):
        _plugin_spec(**{"sensing.pixel_noise": 0.5, "simulation.controller_rate": 1000.0}).build()
    with pytest.raises(ConfigError, match=r"target\.features: unknown option 'gian'"):
        bad = {"type": "feature_plugins:NormalizedPoints", "gian": 1}
        _plugin_spec(**{"target.features": bad}).build()
    with pytest.raises(ConfigError, match=r"target\.features: unknown feature model 'image_point'"):
        _plugin_spec(**{"target.features": "image_point"}).build()
