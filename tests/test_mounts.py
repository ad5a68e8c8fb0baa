"""Mounts and views: camera-frame points, velocities and joint Jacobians against independent
computations and finite differences, eye-to-hand and eye-in-hand."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from vservo.kernels import compiled
from vservo.model.camera import Camera, CameraError, rotation_from_sequence
from vservo.model.mounts import WORLD_FRAME, CameraMount, TargetMount, View
from vservo.model.robot import TARGET_FRAME, Robot

Q0 = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
SQUARE = 0.05 * np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)

needs_kernels = pytest.mark.skipif(compiled is None, reason="the compiled kernels are not built")


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.1])


def eye_to_hand(robot: Robot) -> View:
    """A camera 1.4 m away in the world watching a square on tool0 (offset, tilted)."""
    camera = CameraMount(
        WORLD_FRAME, rotation_from_sequence([("x", 180.0), ("z", 20.0)]), [0.3, 0.2, 1.6]
    )
    target = TargetMount("tool0", rotation_from_sequence([("y", 10.0)]), [0.0, 0.01, 0.1])
    return View(robot, camera, target, SQUARE)


def eye_in_hand(robot: Robot) -> View:
    """A camera on tool0 (hand-eye pose off the flange) watching a square on the floor."""
    camera = CameraMount(
        "tool0", rotation_from_sequence([("z", 15.0), ("x", 5.0)]), [0.02, -0.03, 0.05]
    )
    target = TargetMount(WORLD_FRAME, rotation_from_sequence([("z", 30.0)]), [0.62, 0.11, -0.35])
    return View(robot, camera, target, SQUARE)


VIEWS = {"eye_to_hand": eye_to_hand, "eye_in_hand": eye_in_hand}


def world_pose(robot: Robot, q: np.ndarray, frame: str) -> pin.SE3:
    data = robot.new_data()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.model.getFrameId(frame)]


def points_by_se3(view: View, q: np.ndarray) -> np.ndarray:
    """The camera-frame points by composing SE3 placements (independent of View's formulas)."""
    robot = view.robot
    cam_in_frame = pin.SE3(view.camera.rotation.T, np.array(view.camera.position))
    world_cam = world_pose(robot, q, view.camera.frame) * cam_in_frame
    target_in_frame = pin.SE3(np.array(view.target.rotation), np.array(view.target.offset))
    world_target = world_pose(robot, q, view.target.frame) * target_in_frame
    cam_target = world_cam.inverse() * world_target
    return np.array([cam_target.act(P) for P in SQUARE])


@pytest.mark.parametrize("kind", VIEWS)
def test_points_equal_the_composed_placements(ur5: Robot, kind: str) -> None:
    view = VIEWS[kind](ur5)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = Q0 + rng.uniform(-0.3, 0.3, 6)
        kin = view.kinematics(q, np.zeros(6), ur5.new_data())
        np.testing.assert_allclose(kin.P, points_by_se3(view, q), rtol=0, atol=1e-13)
        assert np.all(kin.P[:, 2] > 0.1), "the scene keeps the target in front of the camera"


@pytest.mark.parametrize("kind", VIEWS)
def test_velocities_and_jacobian_match_finite_differences(ur5: Robot, kind: str) -> None:
    view = VIEWS[kind](ur5)
    rng = np.random.default_rng(11)
    data = ur5.new_data()
    h = 1e-6
    for _ in range(5):
        q, v = Q0 + rng.uniform(-0.3, 0.3, 6), rng.normal(size=6)
        kin = view.kinematics(q, v, data, jacobian=True)
        fd = (points_by_se3(view, q + h * v) - points_by_se3(view, q - h * v)) / (2 * h)
        np.testing.assert_allclose(kin.P_dot, fd, rtol=0, atol=1e-8)
        np.testing.assert_allclose(kin.dP_dq @ v, kin.P_dot.ravel(), rtol=0, atol=1e-12)
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            col = (points_by_se3(view, q + e) - points_by_se3(view, q - e)).ravel() / (2 * h)
            np.testing.assert_allclose(kin.dP_dq[:, k], col, rtol=0, atol=1e-8)


@pytest.mark.parametrize("kind", VIEWS)
def test_twist_moves_every_point_as_a_camera_before_a_static_target(ur5: Robot, kind) -> None:
    """Ṗ_i = −v_c − ω_c × P_i with [v_c; ω_c] = T θ̇, for every point, both mounts."""
    view = VIEWS[kind](ur5)
    rng = np.random.default_rng(21)
    data = ur5.new_data()
    for _ in range(5):
        q, v = Q0 + rng.uniform(-0.3, 0.3, 6), rng.normal(size=6)
        kin = view.kinematics(q, v, data, jacobian=True)
        v_c, w_c = kin.twist[:3] @ v, kin.twist[3:] @ v
        np.testing.assert_allclose(kin.P_dot, -v_c - np.cross(w_c, kin.P), rtol=0, atol=1e-12)
    if kind == "eye_to_hand":  # a fixed camera: the relative rotation is the target's, reversed
        J = pin.getFrameJacobian(
            ur5.model, data, ur5.model.getFrameId("tool0"), pin.LOCAL_WORLD_ALIGNED
        )
        R_c, _ = view.camera_pose(data)
        np.testing.assert_allclose(kin.twist[3:], -R_c @ J[3:], atol=1e-13)


def test_a_world_mount_is_the_fixed_camera(ur5: Robot) -> None:
    camera = Camera(
        focal=[600.0, 600.0],
        principal_point=[0.0, 0.0],
        rotation=rotation_from_sequence([("x", 180.0), ("z", 20.0)]),
        position=[0.3, 0.2, 1.6],
    )
    view = View(
        ur5,
        CameraMount(WORLD_FRAME, camera.rotation, camera.position),
        TargetMount(TARGET_FRAME),
        [[0.0, 0.0, 0.0]],
    )
    data = ur5.new_data()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, v = Q0 + rng.uniform(-0.3, 0.3, 6), rng.normal(size=6)
        kin = view.kinematics(q, v, data, jacobian=True)
        target = ur5.target_kinematics(q, v, ur5.new_data(), jacobian=True)
        np.testing.assert_allclose(kin.P[0], camera._camera_point(target.p), atol=1e-14)
        np.testing.assert_allclose(kin.P_dot[0], camera.rotation @ target.p_dot, atol=1e-13)
        np.testing.assert_allclose(kin.dP_dq, camera.rotation @ target.J, atol=1e-13)


def test_a_hand_camera_on_a_frame_that_does_not_move_is_a_fixed_camera(ur5: Robot) -> None:
    """base_link is welded to the world: a camera mounted there sees what the same camera
    mounted on the world frame sees, and its points do not depend on the arm's motion."""
    base = world_pose(ur5, Q0, "base_link")
    R_world = rotation_from_sequence([("x", 180.0), ("z", 20.0)])
    c_world = np.array([0.3, 0.2, 1.6])
    on_base = CameraMount("base_link", R_world @ base.rotation, base.actInv(c_world))
    on_world = CameraMount(WORLD_FRAME, R_world, c_world)
    target = TargetMount("tool0", offset=[0.0, 0.0, 0.1])
    data = ur5.new_data()
    rng = np.random.default_rng(8)
    for _ in range(3):
        q, v = Q0 + rng.uniform(-0.3, 0.3, 6), rng.normal(size=6)
        a = View(ur5, on_base, target, SQUARE).kinematics(q, v, data, jacobian=True)
        b = View(ur5, on_world, target, SQUARE).kinematics(q, v, data, jacobian=True)
        for name in ("P", "P_dot", "dP_dq"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-13)


def test_eye_in_hand_points_move_opposite_to_the_camera(ur5: Robot) -> None:
    """Moving the hand moves a world-fixed target the other way in the camera frame."""
    view = eye_in_hand(ur5)
    data = ur5.new_data()
    pin.computeJointJacobians(ur5.model, data, Q0)
    pin.framesForwardKinematics(ur5.model, data, Q0)
    R_c, _ = view.camera_pose(data)
    J = pin.getFrameJacobian(
        ur5.model, data, ur5.model.getFrameId("tool0"), pin.LOCAL_WORLD_ALIGNED
    )
    # a joint velocity that translates the flange (least squares: no rotation)
    v = np.linalg.lstsq(J, np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]), rcond=None)[0]
    kin = view.kinematics(Q0, v, data)
    expected = -(R_c @ np.array([0.1, 0.0, 0.0]))
    for i in range(len(SQUARE)):
        np.testing.assert_allclose(kin.P_dot[i], expected, atol=1e-12)


def test_errors_name_the_problem(ur5: Robot) -> None:
    with pytest.raises(CameraError, match=r"no frame 'hand'.*frames: .*tool0"):
        View(ur5, CameraMount("hand"), TargetMount("tool0"), SQUARE)
    with pytest.raises(CameraError, match="both mounted on frame 'tool0'"):
        View(ur5, CameraMount("tool0"), TargetMount("tool0"), SQUARE)
    with pytest.raises(CameraError, match="not a rotation matrix"):
        CameraMount(WORLD_FRAME, np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(CameraError, match="offset must be 3 finite numbers"):
        TargetMount("tool0", offset=[0.0, np.nan, 0.0])
    with pytest.raises(CameraError, match=r"\(N, 3\)"):
        View(ur5, CameraMount(), TargetMount("tool0"), [[0.0, 0.0]])


def test_a_camera_gives_its_mount_and_a_point_config_takes_the_spheres_camera_grammar() -> None:
    from vservo.experiments.config import load_yaml
    from vservo.experiments.experiment import experiment_from_dict

    camera = Camera([600.0, 600.0], [0.0, 0.0], np.eye(3), [0.0, 0.0, 0.05], frame="tool0")
    mount = CameraMount.of(camera)
    assert mount.frame == "tool0" and not mount.fixed
    np.testing.assert_array_equal(mount.rotation, camera.rotation)
    np.testing.assert_array_equal(mount.position, camera.position)
    # rotation: {look_at: ...}, so far the sphere's only, now aims a point camera too
    data, label = load_yaml("ur5_eye_to_hand_points.yaml")
    data["camera"]["rotation"] = {"look_at": [0.6, 0.1, 0.0], "up": [0, 1, 0]}
    scene = experiment_from_dict(data, label).scene
    assert scene.camera.fixed
    np.testing.assert_allclose(scene.camera.rotation[2], [0.0, 0.0, -1.0], atol=1e-12)


@needs_kernels
@pytest.mark.parametrize("kind", VIEWS)
@pytest.mark.parametrize("jacobian", [False, True])
def test_the_compiled_view_is_the_reference(ur5: Robot, kind: str, jacobian: bool) -> None:
    """View.kinematics through vservo/_mounts.c equals kinematics_reference (numpy) to 1e-12
    at random states, twist and ∂P/∂θ included."""
    view = VIEWS[kind](ur5)
    data = ur5.new_data()
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, v = Q0 + rng.normal(0.0, 0.3, 6), rng.normal(0.0, 1.0, 6)
        fast = view.kinematics(q, v, data, jacobian=jacobian)
        ref = view.kinematics_reference(q, v, ur5.new_data(), jacobian=jacobian)
        assert fast.points_jacobian is not None if jacobian else fast.twist is None
        for name in ("P", "P_dot", "twist", "dP_dq") if jacobian else ("P", "P_dot"):
            got, want = getattr(fast, name), getattr(ref, name)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert view._views[id(data)][1] is not None  # the views were found once for this data


def test_bindings_that_copy_turn_the_compiled_view_off(ur5: Robot, monkeypatch) -> None:
    """A data object whose views do not follow it gets the reference, the same results."""
    view = eye_in_hand(ur5)
    data = ur5.new_data()
    monkeypatch.setattr(View, "_data_views", lambda self, data: None)
    q, v = Q0 + 0.1, np.full(6, 0.2)
    got = view.kinematics(q, v, data, jacobian=True)
    want = view.kinematics_reference(q, v, ur5.new_data(), jacobian=True)
    assert got.points_jacobian is None
    for name in ("P", "P_dot", "twist", "dP_dq"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))


# a 9 x 8 checkerboard's inner corners (72 coplanar points, 1.5 cm apart) [m]
CHECKERBOARD = np.array(
    [[x, y, 0.0] for y in np.linspace(-0.0525, 0.0525, 8) for x in np.linspace(-0.06, 0.06, 9)]
)


@needs_kernels
@pytest.mark.parametrize("jacobian", [False, True])
def test_the_compiled_view_takes_any_number_of_points(ur5: Robot, jacobian: bool) -> None:
    """72 points (more than the 64 the view kernel used to refuse with 'buffer sizes do not
    match'): the compiled view still equals the reference to 1e-12."""
    view = View(ur5, eye_in_hand(ur5).camera, eye_in_hand(ur5).target, CHECKERBOARD)
    data = ur5.new_data()
    rng = np.random.default_rng(8)
    for _ in range(5):
        q, v = Q0 + rng.normal(0.0, 0.2, 6), rng.normal(0.0, 1.0, 6)
        fast = view.kinematics(q, v, data, jacobian=jacobian)
        ref = view.kinematics_reference(q, v, ur5.new_data(), jacobian=jacobian)
        for name in ("P", "P_dot", "twist", "dP_dq") if jacobian else ("P", "P_dot"):
            got, want = getattr(fast, name), getattr(ref, name)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert view._views[id(data)][1] is not None  # the kernel served it
    assert all(not fixed.flags.writeable for fixed in view._fixed)  # bound by reference


@needs_kernels
def test_a_72_point_eye_in_hand_run_is_the_same_with_kernels_and_references(monkeypatch):
    """The shipped adaptive eye-in-hand run with a 9 x 8 checkerboard target (ImagePoints
    accepts it; the view kernel refused it at build): through the kernels (the view and the
    adaptive point law) and through their numpy references, the same run to 1e-9."""
    from vservo.controllers.adaptive_point_ibvs import AdaptivePointIBVS
    from vservo.experiments.config import load_yaml
    from vservo.experiments.experiment import experiment_from_dict

    cfg = load_yaml("ur5_eye_in_hand_points.yaml")[0]
    del cfg["target"]["square"]
    cfg["target"]["points"] = CHECKERBOARD.tolist()
    cfg["simulation"]["duration"] = 0.1
    fast = experiment_from_dict(cfg, "<checkerboard>").run()
    monkeypatch.setattr(View, "kinematics", View.kinematics_reference)
    monkeypatch.setattr(AdaptivePointIBVS, "_rates", AdaptivePointIBVS._rates_reference)
    ref = experiment_from_dict(cfg, "<checkerboard, references>").run()
    assert fast.stop_reason is None and ref.stop_reason is None
    assert fast.signals["s"].shape[1] == 144
    for name in ("q", "s", "e_s", "m_hat", "a_d"):
        want = ref.signals[name]
        np.testing.assert_allclose(
            fast.signals[name], want, rtol=0, atol=1e-9 * np.abs(want).max(), err_msg=name
        )
