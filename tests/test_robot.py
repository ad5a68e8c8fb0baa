"""Tests of vservo.model.robot: target kinematics by finite differences, dynamics identities,
errors."""

from __future__ import annotations

import ast
import os
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from vservo.kernels import compiled
from vservo.model.robot import Robot, RobotError, _cross, available_robots

PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
OFFSET = np.array([0.01, -0.02, 0.05])


@pytest.fixture(scope="module")
def robots() -> dict[str, Robot]:
    return {
        "ur5": Robot.load("ur5", target_offset=OFFSET),
        "panda": Robot.load("panda", target_frame="panda_hand", locked_joints=PANDA_FINGERS),
        "paper_3r": Robot.load("paper_3r"),
    }


NAMES = ["ur5", "panda", "paper_3r"]


def random_state(robot: Robot, seed: int = 0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, robot.n), rng.standard_normal(robot.n)


# ---------------------------------------------------------------- kinematics
@pytest.mark.parametrize("name", NAMES)
def test_jacobian_matches_central_differences(robots, name):
    robot = robots[name]
    h = 1e-6
    for seed in range(3):
        q, _ = random_state(robot, seed)
        fd = np.column_stack(
            [
                (robot.target_position(q + h * e) - robot.target_position(q - h * e)) / (2 * h)
                for e in np.eye(robot.n)
            ]
        )
        np.testing.assert_allclose(robot.target_jacobian(q), fd, rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", NAMES)
def test_jacobian_dot_matches_central_differences_along_v(robots, name):
    robot = robots[name]
    h = 1e-6
    for seed in range(3):
        q, v = random_state(robot, seed)
        fd = (robot.target_jacobian(q + h * v) - robot.target_jacobian(q - h * v)) / (2 * h)
        np.testing.assert_allclose(robot.target_jacobian_dot(q, v), fd, rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", NAMES)
def test_target_kinematics_modes_agree(robots, name):
    robot = robots[name]
    q, v = random_state(robot, 4)
    data = robot.new_data()
    plain = robot.target_kinematics(q, v, data)
    assert plain.J is None and plain.J_dot is None
    with_J = robot.target_kinematics(q, v, robot.new_data(), jacobian=True)
    full = robot.target_kinematics(q, v, robot.new_data(), jacobian_dot=True)
    for kin in (with_J, full):
        np.testing.assert_allclose(kin.p, plain.p, atol=1e-15)
        np.testing.assert_allclose(kin.p_dot, plain.p_dot, atol=1e-14)
    np.testing.assert_allclose(plain.p_dot, with_J.J @ v, atol=1e-14)
    np.testing.assert_allclose(full.J, with_J.J, atol=1e-15)
    assert with_J.J_dot is None and full.J_dot.shape == (3, robot.n)


def test_target_offset_is_expressed_in_the_target_frame(robots):
    robot = robots["ur5"]
    assert robot.target_frame == "tool0"
    plain = Robot(robot.model, "tool0")
    fid = robot.model.getFrameId("tool0")
    data = robot.new_data()
    for seed in range(3):
        q, _ = random_state(robot, seed)
        pin.framesForwardKinematics(robot.model, data, q)
        np.testing.assert_allclose(robot.target_position(q), data.oMf[fid] * OFFSET, atol=1e-15)
        np.testing.assert_allclose(plain.target_position(q), data.oMf[fid].translation, atol=1e-15)
    assert np.linalg.norm(robot.target_position(q) - plain.target_position(q)) == pytest.approx(
        np.linalg.norm(OFFSET)
    )


def test_robot_built_from_another_robots_model_takes_its_own_target(robots):
    shifted = Robot(robots["ur5"].model, "tool0", [0.0, 0.0, 0.1])
    twice = Robot(shifted.model, "vservo_target", [0.0, 0.0, 0.1])
    q = np.zeros(6)
    fid = shifted.model.getFrameId("tool0")
    data = shifted.new_data()
    pin.framesForwardKinematics(shifted.model, data, q)
    np.testing.assert_allclose(
        shifted.target_position(q), data.oMf[fid] * np.array([0, 0, 0.1]), atol=1e-15
    )
    np.testing.assert_allclose(
        twice.target_position(q), data.oMf[fid] * np.array([0, 0, 0.2]), atol=1e-15
    )
    assert len(twice.model.frames) == len(shifted.model.frames) == len(robots["ur5"].model.frames)


def test_paper_3r_initial_target_position(robots):
    robot = robots["paper_3r"]
    assert robot.target_frame == "target"  # the default: the model's last frame
    p = robot.target_position(np.array([0.0, -np.pi / 4, np.pi / 2]))
    np.testing.assert_allclose(p, [0.3677, 0.0, 0.0], atol=5e-5)
    np.testing.assert_allclose(p, [0.52 * np.sqrt(0.5), 0.0, 0.0], atol=1e-15)


def test_paper_3r_joint_signs(robots):
    """θ1 > 0 turns the arm toward +y; θ2 > 0 and θ3 > 0 raise the links."""
    robot = robots["paper_3r"]
    J = robot.target_jacobian(np.zeros(3))
    np.testing.assert_allclose(J, [[0, 0, 0], [0.52, 0, 0], [0, 0.52, 0.26]], atol=1e-15)


# ---------------------------------------------------------------- dynamics
@pytest.mark.parametrize("name", NAMES)
def test_mass_matrix_symmetric_positive_definite(robots, name):
    robot = robots[name]
    for seed in range(3):
        M = robot.mass_matrix(random_state(robot, seed)[0])
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("name", NAMES)
def test_mdot_minus_2c_is_skew_symmetric(robots, name):
    robot = robots[name]
    h = 1e-6
    for seed in range(3):
        q, v = random_state(robot, seed)
        M_dot = (robot.mass_matrix(q + h * v) - robot.mass_matrix(q - h * v)) / (2 * h)
        N = M_dot - 2 * robot.coriolis_matrix(q, v)
        assert np.abs(N).max() > 1e-3  # not trivially zero
        np.testing.assert_allclose(N + N.T, 0, atol=1e-6)


@pytest.mark.parametrize("name", NAMES)
def test_forward_dynamics_consistent_with_m_c_g(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(2)
    for seed in range(3):
        q, v = random_state(robot, seed)
        tau = rng.standard_normal(robot.n)
        qdd = robot.forward_dynamics(q, v, tau)
        lhs = robot.mass_matrix(q) @ qdd + robot.coriolis_matrix(q, v) @ v + robot.gravity(q)
        np.testing.assert_allclose(lhs, tau, rtol=0, atol=1e-10)
        data = robot.new_data()
        np.testing.assert_allclose(
            robot.gravity(q, data), pin.rnea(robot.model, data, q, 0 * v, 0 * v), atol=1e-12
        )


def test_results_do_not_alias_the_scratch_workspace(robots):
    robot = robots["ur5"]
    (q1, v1), (q2, v2) = random_state(robot, 1), random_state(robot, 2)
    results = [
        robot.target_jacobian(q1),
        robot.target_jacobian_dot(q1, v1),
        robot.mass_matrix(q1),
        robot.gravity(q1),
        robot.coriolis_matrix(q1, v1),
        robot.forward_dynamics(q1, v1, np.ones(6)),
    ]
    kept = [r.copy() for r in results]
    robot.target_jacobian_dot(q2, v2)
    robot.mass_matrix(q2)
    robot.coriolis_matrix(q2, v2)
    robot.forward_dynamics(q2, v2, np.zeros(6))
    for r, k in zip(results, kept, strict=True):
        np.testing.assert_array_equal(r, k)


# ---------------------------------------------------------------- loading and errors
def test_locked_joints_reduce_the_model(robots):
    full = Robot.load("panda", target_frame="panda_hand")
    assert full.n == 9
    assert robots["panda"].n == 7
    assert robots["panda"].joint_names == [f"panda_joint{i}" for i in range(1, 8)]


def test_lock_configuration_sets_the_locked_joints():
    closed = Robot.load("paper_3r", locked_joints=["joint3"])
    bent = Robot.load("paper_3r", locked_joints=["joint3"], lock_configuration={"joint3": 0.5})
    q = np.zeros(2)
    np.testing.assert_allclose(closed.target_position(q), [0.52, 0, 0], atol=1e-15)
    expected = [0.26 + 0.26 * np.cos(0.5), 0, 0.26 * np.sin(0.5)]
    np.testing.assert_allclose(bent.target_position(q), expected, atol=1e-15)
    with pytest.raises(RobotError, match="not locked: joint2"):
        Robot.load("paper_3r", locked_joints=["joint3"], lock_configuration={"joint2": 0.1})


def test_unknown_robot_suggests_names():
    with pytest.raises(RobotError, match=r"unknown robot 'ur55'\. Did you mean 'ur5'"):
        Robot.load("ur55")
    assert issubclass(RobotError, ValueError)


def test_unknown_frame_lists_frames():
    with pytest.raises(RobotError, match=r"no frame 'tool1'\. Did you mean 'tool0'.*shoulder_link"):
        Robot.load("ur5", target_frame="tool1")


def test_unknown_locked_joint_lists_joints():
    with pytest.raises(RobotError, match=r"unknown joint 'joint4'.*Joints: joint1, joint2, joint3"):
        Robot.load("paper_3r", locked_joints=["joint4"])


def test_missing_urdf(tmp_path):
    with pytest.raises(RobotError, match="does not exist"):
        Robot.load(str(tmp_path / "missing.urdf"))


def test_urdf_that_does_not_parse(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="bad"><link name="a"/><joint name="j" type="revolute">')
    with pytest.raises(RobotError, match="does not parse"):
        Robot.load(str(bad))


def test_continuous_joint_is_refused_by_name(tmp_path):
    with pytest.raises(RobotError, match=r"joint 'joint1'.*nq=2 != nv=1"):
        Robot.load("double_pendulum_continuous")
    urdf = tmp_path / "wheel.urdf"
    urdf.write_text(
        '<robot name="wheel"><link name="base"/><link name="wheel_link"><inertial>'
        '<mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>'
        '</inertial></link><joint name="spin" type="continuous"><parent link="base"/>'
        '<child link="wheel_link"/><axis xyz="0 0 1"/></joint></robot>'
    )
    with pytest.raises(RobotError, match=r"joint 'spin'.*continuous"):
        Robot.load(str(urdf))


def test_bad_target_offset():
    with pytest.raises(RobotError, match="target_offset must be 3 finite numbers"):
        Robot.load("paper_3r", target_offset=[0.0, 0.1])
    with pytest.raises(RobotError, match="target_offset must be 3 finite numbers"):
        Robot.load("paper_3r", target_offset=[0.0, np.nan, 0.0])


def test_urdf_path_and_shipped_name_load_the_same_robot(tmp_path, monkeypatch):
    path = str(resources.files("vservo.robots") / "paper_3r.urdf")
    by_path, by_name = Robot.load(path), Robot.load("paper_3r")
    q = np.array([0.3, -0.2, 0.7])
    np.testing.assert_array_equal(by_path.target_position(q), by_name.target_position(q))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper_3r").mkdir()  # a folder named like a robot must not shadow it
    assert Robot.load("paper_3r").n == 3
    assert "paper_3r" in available_robots()["shipped"]
    assert "ur5" in available_robots()["example-robot-data"]


def test_user_urdf_with_package_meshes_and_missing_frame(tmp_path):
    """A URDF a user brings: package:// meshes resolve through package_dirs; errors list frames."""
    meshes = tmp_path / "pkgs" / "myarm" / "meshes"
    meshes.mkdir(parents=True)
    (meshes / "tri.stl").write_text(
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\n"
        "vertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n"
    )
    urdf = tmp_path / "arm" / "arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(
        """<robot name="myarm">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0"
      iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://myarm/meshes/tri.stl"/></geometry></visual>
  </link>
  <joint name="tip_joint" type="fixed"><parent link="l1"/><child link="tip"/>
    <origin xyz="0.3 0 0"/></joint>
  <link name="tip"/>
</robot>"""
    )
    robot = Robot.load(str(urdf), "tip", package_dirs=[str(tmp_path / "pkgs")])
    assert robot.visual_model is not None and robot.visual_model.ngeoms == 1
    assert robot.visual_model.geometryObjects[0].meshPath.endswith("tri.stl")
    np.testing.assert_allclose(
        robot.target_position(np.array([np.pi / 2])), [0, 0.3, 0], atol=1e-12
    )
    with pytest.raises(RobotError, match=r"Available frames: .*tip") as info:
        Robot.load(str(urdf), "tool0", package_dirs=[str(tmp_path / "pkgs")])
    assert info.value.key == "target_frame"
    with pytest.raises(RobotError, match="is not a folder"):
        Robot.load(str(urdf), "tip", package_dirs=[str(tmp_path / "nope")])


CHAIN = """<robot name="chain">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip"/>
  <joint name="spin" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/></joint>
  <joint name="slide" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="bend" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.3 0 0.05"/></joint>
</robot>
"""


@pytest.mark.parametrize(("locked", "value"), [("spin", 0.7), ("slide", 0.15), ("bend", -1.1)])
def test_a_locked_joint_sits_where_lock_configuration_puts_it(tmp_path, locked, value):
    """For every joint type (continuous: written as cos, sin), FK of the reduced model equals
    FK of the full model with that joint at the given position."""
    import pinocchio as pin

    urdf = tmp_path / "chain.urdf"
    urdf.write_text(CHAIN)
    full_model = pin.buildModelFromUrdf(str(urdf))
    lock = {"spin": 0.4, locked: value}  # the continuous joint is always locked (nq != nv)
    reduced = Robot.load(str(urdf), "tip", locked_joints=list(lock), lock_configuration=lock)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q_red = rng.uniform(-1.0, 1.0, reduced.n)
        q_full, k = pin.neutral(full_model), 0
        for jid in range(1, full_model.njoints):
            joint, name = full_model.joints[jid], full_model.names[jid]
            if name in lock:
                x = lock[name]
            else:
                x, k = q_red[k], k + 1
            if joint.nq == 2:
                q_full[joint.idx_q : joint.idx_q + 2] = [np.cos(x), np.sin(x)]
            else:
                q_full[joint.idx_q] = x
        data = full_model.createData()
        pin.framesForwardKinematics(full_model, data, q_full)
        expected = data.oMf[full_model.getFrameId("tip")].translation
        np.testing.assert_allclose(reduced.target_position(q_red), expected, atol=1e-12)


def test_a_continuous_joint_must_be_locked_with_an_angle(tmp_path):
    urdf = tmp_path / "chain.urdf"
    urdf.write_text(CHAIN)
    with pytest.raises(RobotError, match=r"lock_configuration\.spin .* needs a number"):
        Robot.load(str(urdf), "tip", locked_joints=["spin"], lock_configuration={"spin": "x"})


def test_a_target_frame_name_shared_by_two_frames_is_refused(tmp_path):
    revolute = CHAIN.replace(
        'type="continuous"><parent link="base"/><child link="l1"/>',
        'type="revolute"><parent link="base"/><child link="l1"/>'
        '<limit lower="-3" upper="3" effort="10" velocity="1"/>',
    )
    twice = revolute.replace('<link name="tip"/>', '<link name="tip"/>\n  <link name="l3b"/>')
    twice = twice.replace(  # a joint named like a link: two frames called "l3"
        "</robot>",
        '  <joint name="l3" type="fixed"><parent link="l3"/><child link="l3b"/></joint>\n</robot>',
    )
    urdf = tmp_path / "twice.urdf"
    urdf.write_text(twice)
    with pytest.raises(RobotError, match=r"2 frames are named 'l3'") as info:
        Robot.load(str(urdf), "l3")
    assert info.value.key == "target_frame"
    with pytest.raises(RobotError, match="Pinocchio cannot lock spin") as info:
        Robot.load(str(urdf), "tip", locked_joints=["spin"])
    assert info.value.key == "locked_joints"


# ------------------------------------------------------------------ relative to a frame
@pytest.mark.parametrize(
    ("target_frame", "offset", "frame"),
    [("universe", [0.61, 0.11, -0.3], "tool0"), ("tool0", [0, 0, 0.1], "forearm_link")],
    ids=["world sphere, camera on the hand", "both on the arm"],
)
def test_kinematics_relative_to_a_frame_match_central_differences(target_frame, offset, frame):
    robot = Robot.load("ur5", target_frame=target_frame, target_offset=offset)
    fid = robot.frame_id(frame)
    rng = np.random.default_rng(4)
    h = 1e-6

    def at(q, **kw):
        return robot.target_kinematics(q, np.zeros(6), robot.new_data(), frame_id=fid, **kw)

    for _ in range(3):
        q, v = rng.uniform(-1.5, 1.5, 6), rng.normal(size=6)
        kin = robot.target_kinematics(
            q, v, robot.new_data(), jacobian=True, jacobian_dot=True, frame_id=fid
        )
        np.testing.assert_allclose(
            kin.p_dot, (at(q + h * v).p - at(q - h * v).p) / (2 * h), atol=1e-8
        )
        np.testing.assert_allclose(kin.J @ v, kin.p_dot, atol=1e-12)
        cols = [(at(q + h * e).p - at(q - h * e).p) / (2 * h) for e in np.eye(6)]
        np.testing.assert_allclose(kin.J, np.column_stack(cols), atol=1e-8)
        J_dot = (at(q + h * v, jacobian=True).J - at(q - h * v, jacobian=True).J) / (2 * h)
        np.testing.assert_allclose(kin.J_dot, J_dot, atol=1e-7)
        # r = R_Fᵀ (p − o_F): the world position taken into the frame
        data = robot.new_data()
        world = robot.target_kinematics(q, v, data)
        placement = pin.updateFramePlacement(robot.model, data, fid)
        np.testing.assert_allclose(
            kin.p, placement.rotation.T @ (world.p - placement.translation), atol=1e-12
        )


def test_kinematics_relative_to_the_world_are_the_world_ones(robots):
    robot = robots["ur5"]
    q, v = np.linspace(-1, 1, 6), np.linspace(0.5, -0.5, 6)
    for world in ("universe", "base_link"):  # base_link is welded to the world at the origin
        rel = robot.target_kinematics(
            q, v, robot.new_data(), jacobian=True, jacobian_dot=True, frame_id=robot.frame_id(world)
        )
        ref = robot.target_kinematics(q, v, robot.new_data(), jacobian=True, jacobian_dot=True)
        for name in ("p", "p_dot", "J", "J_dot"):
            np.testing.assert_allclose(getattr(rel, name), getattr(ref, name), atol=1e-12)


def test_an_unknown_frame_is_named_with_the_choices(robots):
    with pytest.raises(RobotError, match=r"no frame 'tool1'\. Did you mean 'tool0'\?") as info:
        robots["ur5"].frame_id("tool1")
    assert info.value.key == "frame"


def test_a_urdf_is_parsed_once_and_again_when_it_changes(tmp_path):
    text = (resources.files("vservo.robots") / "paper_3r.urdf").read_text()
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    first, second = Robot.load(str(path)), Robot.load(str(path))
    assert first.model is not second.model  # each robot owns its model ...
    parsed = Robot._load_model(str(path), [])
    assert Robot._load_model(str(path), [])[0] is parsed[0]  # ... parsed once
    q = np.array([0.3, -0.2, 0.7])
    np.testing.assert_array_equal(first.target_position(q), second.target_position(q))
    # an edited URDF (here link 2 made 10 cm longer) is read again
    longer = text.replace('<origin xyz="0.26 0 0"', '<origin xyz="0.36 0 0"', 1)
    assert longer != text
    path.write_text(longer)
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))
    edited = Robot.load(str(path))
    assert Robot._load_model(str(path), [])[0] is not parsed[0]
    assert np.linalg.norm(edited.target_position(q) - first.target_position(q)) > 0.05


def test_the_cross_product_helper_is_numpys_bit_for_bit():
    """Robot's hot path uses a three-line cross product (np.cross costs ≈ 60 µs a call on
    numpy 2.4): it must give np.cross's bits, so no run changes by it."""
    rng = np.random.default_rng(9)
    for a, b in rng.normal(0.0, 10.0, (500, 2, 3)):
        np.testing.assert_array_equal(_cross(a, b), np.cross(a, b))


@pytest.mark.skipif(compiled is None, reason="the compiled kernels are not built")
@pytest.mark.parametrize(
    ("target_frame", "offset", "frame"),
    [("universe", [0.61, 0.11, -0.3], "tool0"), ("tool0", [0, 0, 0.1], "forearm_link")],
    ids=["world sphere, camera on the hand", "both on the arm"],
)
def test_the_compiled_relative_kinematics_are_the_reference(target_frame, offset, frame):
    """_relative_kinematics through vservo/_mounts.c equals _relative_kinematics_reference
    (numpy) to 1e-12 with and without J and J̇, and a pickled robot rebuilds its views."""
    import pickle

    robot = Robot.load("ur5", target_frame=target_frame, target_offset=offset)
    fid, data = robot.frame_id(frame), robot.new_data()
    rng = np.random.default_rng(9)
    for _ in range(10):
        q, v = rng.uniform(-1.5, 1.5, 6), rng.normal(size=6)
        for flags in ((False, False), (True, False), (True, True)):
            fast = robot._relative_kinematics(q, v, data, fid, *flags)
            ref = robot._relative_kinematics_reference(q, v, robot.new_data(), fid, *flags)
            for name in ("p", "p_dot", "J", "J_dot"):
                got, want = getattr(fast, name), getattr(ref, name)
                if want is None:
                    assert got is None, name
                    continue
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert robot._views[(id(data), fid)][1] is not None
    again = pickle.loads(pickle.dumps(robot))
    assert again._views == {}  # views into data do not survive a pickle
    kin = again.target_kinematics(q, v, again.new_data(), jacobian=True, frame_id=fid)
    np.testing.assert_allclose(kin.J, ref.J, rtol=0, atol=1e-12 * np.abs(ref.J).max())


# ---------------------------------------------------------------- pickling
def _geometry_summary(geometry: pin.GeometryModel) -> list[tuple]:
    """Name, parent joint, placement and vertex count of every geometry object."""
    return [
        (
            obj.name,
            obj.parentJoint,
            tuple(float(x) for x in np.round(obj.placement.homogeneous.ravel(), 12)),
            int(getattr(obj.geometry, "num_vertices", -1)),
        )
        for obj in geometry.geometryObjects
    ]


def test_a_loaded_robot_pickles_without_its_meshes_and_reads_them_again(tmp_path):
    """The UR5's meshes made a 187 MB pickle; a robot from Robot.load leaves them out and a
    fresh process (no parse cache) reads the same geometry from the source when asked."""
    import pickle
    import subprocess
    import sys

    robot = Robot.load("panda", target_frame="panda_hand", locked_joints=PANDA_FINGERS)
    blob = pickle.dumps(robot)
    assert len(blob) < 1_000_000
    (tmp_path / "robot.pkl").write_bytes(blob)
    script = (
        "import pickle, sys, numpy as np\n"
        "sys.path.insert(0, sys.argv[2])\n"
        "from test_robot import _geometry_summary\n"
        "robot = pickle.load(open(sys.argv[1], 'rb'))\n"
        "print(repr((_geometry_summary(robot.visual_model), "
        "_geometry_summary(robot.collision_model), robot.n)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path / "robot.pkl"), str(Path(__file__).parent)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    visual, collision, n = ast.literal_eval(out.stdout)
    assert n == robot.n == 7
    assert visual == _geometry_summary(robot.visual_model)
    assert collision == _geometry_summary(robot.collision_model)
    assert len(visual) == robot.visual_model.ngeoms > 0


def test_a_robot_whose_urdf_is_gone_unpickles_without_meshes(tmp_path):
    """A URDF that moved after pickling: dynamics and kinematics are intact, the geometry is
    None with a warning (visualization falls back to cylinders)."""
    import pickle
    import shutil

    src = resources.files("vservo.robots") / "paper_3r.urdf"
    urdf = tmp_path / "arm.urdf"
    shutil.copy(str(src), urdf)
    robot = Robot.load(str(urdf))
    blob = pickle.dumps(robot)
    urdf.unlink()
    Robot._load_model_cached.cache_clear()
    again = pickle.loads(blob)
    q, v = random_state(robot)
    np.testing.assert_array_equal(
        again.target_kinematics(q, v, again.new_data()).p,
        robot.target_kinematics(q, v, robot.new_data()).p,
    )
    with pytest.warns(RuntimeWarning, match="could not be read again"):
        assert again.visual_model is None
    assert again.collision_model is None


def test_a_robot_built_from_geometry_models_keeps_them_in_its_pickle(robots):
    import pickle

    ur5 = robots["ur5"]
    robot = Robot(ur5.model, ur5.target_frame, visual_model=ur5.visual_model)
    again = pickle.loads(pickle.dumps(robot))
    assert _geometry_summary(again.visual_model) == _geometry_summary(ur5.visual_model)
    assert again.collision_model is None


def test_a_shallow_copy_keeps_the_geometry_and_drops_the_views(robots):
    import copy

    ur5 = robots["ur5"]
    ur5.target_kinematics(*random_state(ur5), ur5.new_data(), jacobian=True)
    other = copy.copy(ur5)
    assert other._geometry is ur5._geometry and other.visual_model is ur5.visual_model
    assert other._views == {} and ur5._views
