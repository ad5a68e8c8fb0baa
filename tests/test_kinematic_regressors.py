"""Kinematic regressors (eq. 11-12): the three families reproduce β K J ζ exactly."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from vservo.model.camera import Camera, rotation_from_sequence
from vservo.model.kinematic_regressors import (
    CameraGeometry,
    CameraOnly,
    KinematicRegressor,
    Paper3R,
    RegressorError,
    make_kinematic_regressor,
)
from vservo.model.robot import Robot

F_PAPER = 581.816
BETA = 0.1


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def random_camera(rng: np.random.Generator) -> Camera:
    return Camera(
        focal=rng.uniform(400, 900, 2),
        principal_point=rng.uniform(-50, 50, 2),
        rotation=random_rotation(rng),
        position=rng.uniform(-1, 1, 3),
    )


def paper_camera(phi_deg: float, placement: str = "above") -> Camera:
    sequence = [("x", 180.0), ("z", phi_deg)] if placement == "above" else [("z", phi_deg)]
    return Camera(
        focal=[F_PAPER, F_PAPER],
        principal_point=[0.0, 0.0],
        rotation=rotation_from_sequence(sequence),
        position=[0.0, 0.0, 1.0 if placement == "above" else -1.0],
    )


def perturbed(robot: Robot, rng: np.random.Generator, scale: float = 0.05) -> Robot:
    """The same arm with every joint placement translation and the target offset changed."""
    model = robot.model.copy()
    for jid in range(1, model.njoints):
        placement = model.jointPlacements[jid]
        model.jointPlacements[jid] = pin.SE3(
            placement.rotation, placement.translation + rng.uniform(-scale, scale, 3)
        )
    return Robot(model, robot.target_frame, robot.target_offset + rng.uniform(-scale, scale, 3))


def assert_reproduces(reg, camera, beta, plant, rng, samples=5):
    """Y⊥ a⊥ = β K⊥ J ζ and Y_z a_z = β K_z J ζ with J of the plant, to ~1e-12 relative."""
    a_perp, a_z = reg.true_parameters(camera, beta, plant)
    assert a_perp.shape == (reg.n_perp,) and a_z.shape == (reg.n_z,)
    for _ in range(samples):
        q = rng.uniform(-math.pi, math.pi, reg.n)
        zeta = rng.standard_normal(reg.n)
        w = plant.target_jacobian(q) @ zeta
        planar, depth = beta * camera.K_perp @ w, beta * camera.K_z @ w
        scale = np.linalg.norm(a_perp) * np.linalg.norm(zeta)
        np.testing.assert_allclose(reg.Y_perp(q, zeta) @ a_perp, planar, atol=1e-12 * scale)
        scale = np.linalg.norm(a_z) * np.linalg.norm(zeta)
        assert reg.Y_z(q, zeta) @ a_z == pytest.approx(depth, abs=1e-12 * scale)


# ---------------------------------------------------------------------------- reproduction
@pytest.mark.parametrize("name", ["ur5", "panda", "paper_3r"])
def test_camera_only_reproduces_and_norms(name, robots):
    robot = robots[name]
    reg = CameraOnly(robot)
    rng = np.random.default_rng(0)
    for _ in range(3):
        camera = random_camera(rng)
        assert_reproduces(reg, camera, BETA, robot, rng)
        a_perp, a_z = reg.true_parameters(camera, BETA)
        assert np.linalg.norm(a_z) == pytest.approx(BETA, rel=1e-14)
        expected = BETA * np.linalg.norm(camera.focal)
        assert np.linalg.norm(a_perp) == pytest.approx(expected, rel=1e-14)
    assert len(reg.perp_names) == 6 and len(reg.z_names) == 3


@pytest.mark.parametrize("name", ["ur5", "paper_3r"])
def test_camera_geometry_reproduces_nominal_and_perturbed_plant(name, robots):
    robot = robots[name]
    reg = CameraGeometry(robot)
    rng = np.random.default_rng(1)
    for _ in range(2):
        camera = random_camera(rng)
        assert_reproduces(reg, camera, BETA, robot, rng)
        # unknown link geometry: the regressor of the nominal model, the plant's parameters
        assert_reproduces(reg, camera, 0.07, perturbed(robot, rng), rng)
    assert len(reg.perp_names) == reg.n_perp and len(reg.z_names) == reg.n_z


def test_camera_geometry_sizes(robots):
    """UR5: 6 slots × 9 = 54 raw products of rank 32 → 64 planar + 32 depth (math.md §2(ii))."""
    reg = CameraGeometry(robots["ur5"])
    assert (reg.n_perp, reg.n_z) == (64, 32)
    arm = CameraGeometry(robots["paper_3r"])  # 3 slots × 9 = 27 raw products, rank 14
    assert (arm.n_perp, arm.n_z) == (28, 14)
    again = CameraGeometry(robots["ur5"], n_samples=300, seed=7)
    assert again.n_z == 32


@pytest.mark.parametrize("placement", ["above", "below"])
def test_paper_3r_reproduces_for_random_phi(placement, robots):
    robot = robots["paper_3r"]
    reg = Paper3R(robot, placement=placement)
    rng = np.random.default_rng(2)
    for phi in rng.uniform(-180, 180, 4):
        camera = paper_camera(phi, placement)
        assert_reproduces(reg, camera, BETA, robot, rng)
        a_perp, _ = reg.true_parameters(camera, BETA)
        assert math.degrees(math.atan2(a_perp[2], a_perp[0])) == pytest.approx(phi, abs=1e-9)
        assert math.degrees(math.atan2(a_perp[3], a_perp[1])) == pytest.approx(phi, abs=1e-9)


def test_paper_3r_other_link_lengths(robots):
    robot = robots["paper_3r"]
    model = robot.model.copy()
    model.jointPlacements[3] = pin.SE3(np.eye(3), np.array([0.31, 0.0, 0.0]))
    plant = Robot(model, "target", [0.05, 0.0, 0.0])  # l3 = 0.31
    reg = Paper3R(robot)
    rng = np.random.default_rng(3)
    assert_reproduces(reg, paper_camera(-50.0), BETA, plant, rng)
    _, a_z = reg.true_parameters(paper_camera(0.0), BETA, plant)
    np.testing.assert_allclose(a_z, [0.031, 0.031], rtol=1e-14)


def test_paper_3r_scenario_parameters_and_prior(robots):
    reg = Paper3R(robots["paper_3r"])
    a_perp, a_z = reg.true_parameters(paper_camera(0.0), BETA)
    np.testing.assert_allclose(a_perp, [15.127, 15.127, 0.0, 0.0], atol=5e-4)
    np.testing.assert_allclose(a_z, [0.026, 0.026], rtol=1e-14)
    prior = [-5.67, -4.35, 9.82, 7.53]  # the paper's â⊥(0), "phi_hat = 2 pi / 3"
    assert math.degrees(math.atan2(prior[2], prior[0])) == pytest.approx(120.0, abs=0.05)
    assert math.degrees(math.atan2(prior[3], prior[1])) == pytest.approx(120.0, abs=0.05)
    a_120, _ = reg.true_parameters(paper_camera(120.0), BETA)
    assert np.all(np.sign(a_120) == np.sign(prior))


def test_regressors_rebuild_the_feature_jacobian(robots):
    """Ĵ* built column by column from the regressors (eq. 31) equals the camera's J* at truth."""
    robot = robots["paper_3r"]
    camera = paper_camera(25.0)
    q = np.array([0.3, -math.pi / 4, math.pi / 2])
    p_b = robot.target_position(q)
    p_v = camera.features(p_b, BETA)
    for reg in (Paper3R(robot), CameraOnly(robot), CameraGeometry(robot)):
        a_perp, a_z = reg.true_parameters(camera, BETA)
        B_perp, B_z, _, _ = reg.tensors(q, np.zeros(3))
        planar, depth = np.einsum("rpn,p->rn", B_perp, a_perp), a_z @ B_z
        J_hat = np.vstack(
            [
                math.sqrt(p_v[2]) * (planar - np.outer(p_v[:2] - camera.principal_point, depth)),
                -2 * p_v[2] ** 1.5 * depth,
            ]
        )
        expected = camera.feature_jacobian(p_b, robot.target_jacobian(q), BETA)
        np.testing.assert_allclose(J_hat, expected, atol=1e-10 * np.abs(expected).max())


# ---------------------------------------------------------------------------- tensors
def on_the_hand(robot: Robot) -> CameraOnly:
    reg = CameraOnly(robot)
    reg.in_frame("tool0")
    return reg


def families(robots):
    return [
        ("camera_only/ur5", CameraOnly(robots["ur5"])),
        ("camera_only/ur5 eye-in-hand", on_the_hand(robots["ur5"])),
        ("camera_only/panda", CameraOnly(robots["panda"])),
        ("camera_geometry/ur5", CameraGeometry(robots["ur5"])),
        ("camera_geometry/panda", CameraGeometry(robots["panda"])),
        ("paper_3r/above", Paper3R(robots["paper_3r"])),
        ("paper_3r/below", Paper3R(robots["paper_3r"], placement="below")),
    ]


def test_tensor_shapes_and_Y_consistency(robots):
    rng = np.random.default_rng(4)
    for label, reg in families(robots):
        q, v, zeta = (rng.standard_normal(reg.n) for _ in range(3))
        B_perp, B_z, B_perp_dot, B_z_dot = reg.tensors(q, v)
        p, k, n = reg.n_perp, reg.n_z, reg.n
        assert B_perp.shape == B_perp_dot.shape == (2, p, n), label
        assert B_z.shape == B_z_dot.shape == (k, n), label
        np.testing.assert_array_equal(reg.Y_perp(q, zeta), B_perp @ zeta)
        np.testing.assert_array_equal(reg.Y_z(q, zeta), B_z @ zeta)
        assert isinstance(reg, KinematicRegressor)


def test_tensor_rates_vs_central_differences(robots):
    rng = np.random.default_rng(5)
    for label, reg in families(robots):
        for _ in range(3):
            q = rng.uniform(-math.pi, math.pi, reg.n)
            v = rng.standard_normal(reg.n)
            h = 1e-6
            _, _, B_perp_dot, B_z_dot = reg.tensors(q, v)
            plus, minus = reg.tensors(q + h * v, v), reg.tensors(q - h * v, v)
            fd_perp, fd_z = (plus[0] - minus[0]) / (2 * h), (plus[1] - minus[1]) / (2 * h)
            scale = np.abs(fd_perp).max() + 1.0
            np.testing.assert_allclose(B_perp_dot, fd_perp, atol=1e-8 * scale, err_msg=label)
            np.testing.assert_allclose(B_z_dot, fd_z, atol=1e-8 * scale, err_msg=label)


def test_camera_only_on_the_hand_reproduces_the_features_jacobian(robots):
    """Eye-in-hand: J_r (the target relative to tool0) in place of J, R_cf in place of R."""
    robot = Robot.load("ur5", target_frame="universe", target_offset=[0.61, 0.11, -0.3])
    reg = on_the_hand(robot)
    fid = robot.frame_id("tool0")
    camera = Camera(
        [600.0, 620.0],
        [10.0, -5.0],
        random_rotation(np.random.default_rng(1)),
        [0.0, 0.0, 0.05],
        frame="tool0",
    )
    a_perp, a_z = reg.true_parameters(camera, BETA)
    rng = np.random.default_rng(2)
    for _ in range(4):
        q, zeta = rng.uniform(-math.pi, math.pi, 6), rng.standard_normal(6)
        kin = robot.target_kinematics(q, np.zeros(6), robot.new_data(), jacobian=True, frame_id=fid)
        w = kin.J @ zeta
        np.testing.assert_allclose(
            reg.Y_perp(q, zeta) @ a_perp, BETA * camera.K_perp @ w, atol=1e-12
        )
        assert reg.Y_z(q, zeta) @ a_z == pytest.approx(BETA * camera.K_z @ w, abs=1e-14)


def test_only_camera_only_takes_a_camera_on_a_robot_frame(robots):
    for reg in (CameraGeometry(robots["ur5"]), Paper3R(robots["paper_3r"])):
        with pytest.raises(RegressorError, match="assumes a camera fixed in the world"):
            reg.in_frame("tool0" if reg.n == 6 else "link3")
        reg.in_frame("universe")  # the world is always fine
    with pytest.raises(ValueError, match="no frame 'hand'"):
        CameraOnly(robots["ur5"]).in_frame("hand")


# ---------------------------------------------------------------------------- errors
def test_paper_3r_errors(robots):
    robot = robots["paper_3r"]
    with pytest.raises(RegressorError, match="unknown placement 'side'; valid: above, below"):
        Paper3R(robot, placement="side")
    with pytest.raises(RegressorError, match="3-joint arm"):
        Paper3R(robots["ur5"])
    reg = Paper3R(robot)
    square = paper_camera(10.0)
    rect = Camera([500.0, 600.0], [0.0, 0.0], square.rotation, square.position)
    with pytest.raises(RegressorError, match="square pixels"):
        reg.true_parameters(rect, BETA)
    with pytest.raises(RegressorError, match=r"needs a camera rotation R_x\(pi\) R_z\(phi\)"):
        reg.true_parameters(paper_camera(10.0, "below"), BETA)
    tilted = Camera(
        [F_PAPER] * 2, [0, 0], rotation_from_sequence([("z", 10.0), ("x", 5.0)]), [0, 0, -1]
    )
    with pytest.raises(RegressorError, match=r"R_z\(phi\)"):
        Paper3R(robot, placement="below").true_parameters(tilted, BETA)
    # a 3R arm of another structure (joint 2 about x instead of horizontal-in-plane)
    model = robot.model.copy()
    model.jointPlacements[2] = pin.SE3(
        rotation_from_sequence([("z", 90.0)]), np.array([0.0, 0.0, 0.1])
    )
    with pytest.raises(RegressorError, match="not the paper's 3R arm"):
        reg.true_parameters(square, BETA, Robot(model, "target"))


def test_camera_geometry_errors(robots):
    urdf = """<robot name="slider">
      <link name="base"/><link name="l1"><inertial><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
      <link name="l2"><inertial><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
      <joint name="rot" type="revolute"><parent link="base"/><child link="l1"/>
        <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="slide" type="prismatic"><parent link="l1"/><child link="l2"/>
        <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    </robot>"""
    slider = Robot(pin.buildModelFromXML(urdf), "l2")
    with pytest.raises(RegressorError, match=r"joint 'slide' .* JointModelPX"):
        CameraGeometry(slider)
    CameraOnly(slider)  # camera-only works for any arm
    with pytest.raises(RegressorError, match="n_samples = 10 is below the 54 raw parameters"):
        CameraGeometry(robots["ur5"], n_samples=10)
    with pytest.raises(RegressorError, match=r"tol must be in \(0, 1\)"):
        CameraGeometry(robots["ur5"], tol=0.0)
    reg = CameraGeometry(robots["ur5"])
    camera = random_camera(np.random.default_rng(6))
    with pytest.raises(RegressorError, match="joint tree"):
        reg.true_parameters(camera, BETA, robots["panda"])
    model = robots["ur5"].model.copy()
    placement = model.jointPlacements[3]
    model.jointPlacements[3] = pin.SE3(
        rotation_from_sequence([("x", 3.0)]) @ placement.rotation, placement.translation
    )
    with pytest.raises(RegressorError, match="placement rotations"):
        reg.true_parameters(camera, BETA, Robot(model, "tool0"))
    with pytest.raises(RegressorError, match="joint tree"):
        CameraOnly(robots["ur5"]).true_parameters(camera, BETA, robots["panda"])


def test_make_kinematic_regressor(robots):
    ur5, arm = robots["ur5"], robots["paper_3r"]
    assert type(make_kinematic_regressor("camera_only", ur5)) is CameraOnly
    reg = make_kinematic_regressor({"type": "paper_3r", "placement": "below"}, arm)
    assert type(reg) is Paper3R and reg.placement == "below"
    assert make_kinematic_regressor("paper_3r", arm).placement == "above"
    reg = make_kinematic_regressor({"type": "camera_geometry", "seed": 3, "tol": 1e-9}, arm)
    assert type(reg) is CameraGeometry and reg.n_z == 14
    valid = "alid: camera_geometry, camera_only, paper_3r, or 'package.module:Class'"
    with pytest.raises(
        ValueError, match=rf"regressor 'paper3r'\. Did you mean 'paper_3r'\? V{valid}"
    ):
        make_kinematic_regressor("paper3r", arm)
    with pytest.raises(
        ValueError, match="has no 'type'; valid types: camera_geometry, camera_only, paper_3r"
    ):
        make_kinematic_regressor({"placement": "above"}, arm)
    with pytest.raises(
        ValueError,
        match=r"unknown option 'phi' for kinematic regressor 'paper_3r'\. Valid options: placement",
    ):
        make_kinematic_regressor({"type": "paper_3r", "phi": 0.0}, arm)
    with pytest.raises(ValueError, match="Valid options: n_samples, seed, tol"):
        make_kinematic_regressor({"type": "camera_geometry", "samples": 5}, arm)
    with pytest.raises(ValueError, match="Valid options: none"):
        make_kinematic_regressor({"type": "camera_only", "seed": 1}, arm)
    with pytest.raises(ValueError, match="unknown placement"):
        make_kinematic_regressor({"type": "paper_3r", "placement": "left"}, arm)
    with pytest.raises(ValueError, match="type name or a dict"):
        make_kinematic_regressor(3, arm)
