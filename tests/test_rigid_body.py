"""vservo/_rigid_body.c: Slotine-Li without forming the regressor, against Pinocchio's.

The kernel ``slotine_li_tree`` takes ``τ = Y â − K_D σ`` and ``â̇ = −Γ Yᵀ σ`` in one O(n)
Newton-Euler pass over the packed tree (:func:`kinematic_tree`). Its reference is
:meth:`FullInertial.regressor`, Pinocchio's torque regressor in the polarized Slotine-Li form;
they must agree to 1e-12 on the shipped arms and on a hand-built tree with every joint kind
the packer knows (axis-aligned and unaligned, revolute and prismatic, a branch), with the
full and the base parameters, a full and a diagonal Γ.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

from vservo.controllers import ControllerContext, SlotineLiAdaptive
from vservo.controllers.base import DynamicInput
from vservo.kernels import compiled
from vservo.model.dynamic_regressors import (
    TREE_RECORD,
    BaseParameters,
    FullInertial,
    kinematic_tree,
)
from vservo.model.robot import Robot

kernels = pytest.importorskip("vservo._kernels", reason="the compiled kernels are not built")
needs_kernels = pytest.mark.skipif(
    compiled is None, reason="the kernels are switched off (VSERVO_KERNELS=0)"
)


def _branching_tree() -> pin.Model:
    """Every joint kind the packer knows, off-axis placements, and two branches from joint 2;
    gravity not along z."""
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.3, -1.2, -9.6]), np.zeros(3))
    rng = np.random.default_rng(11)
    joints = [
        pin.JointModelRZ(),
        pin.JointModelRevoluteUnaligned(np.array([0.6, 0.0, 0.8])),
        pin.JointModelPX(),
        pin.JointModelPrismaticUnaligned(np.array([0.0, 0.28, 0.96])),
        pin.JointModelRY(),
        pin.JointModelRX(),
    ]
    parents = [0, 1, 2, 3, 2, 5]  # joints 3 and 5 both hang from joint 2
    for i, (joint, parent) in enumerate(zip(joints, parents, strict=True)):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(0.0, 0.3, 3))
        jid = model.addJoint(parent, joint, placement, f"j{i}")
        inertia = pin.Inertia(
            rng.uniform(0.5, 3.0), rng.normal(0.0, 0.1, 3), np.diag(rng.uniform(0.01, 0.1, 3))
        )
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        model.addFrame(pin.Frame(f"b{i}", jid, pin.SE3.Identity(), pin.FrameType.BODY))
    return model


@pytest.fixture(scope="module")
def trees(robots) -> dict[str, Robot]:
    """The shipped arms (tests/conftest.py) and the branching tree."""
    return {**robots, "branching tree": Robot(_branching_tree(), "b5", name="branching tree")}


def _call(reg, gamma, q, v, u, u_dot, a_hat):
    n, d = q.size, a_hat.size
    columns = getattr(reg, "independent_columns", np.zeros(0, dtype=np.int64))
    K_D = np.diag(np.linspace(1.0, 2.0, n)) + 0.1  # not diagonal either
    tau, sigma, a_dot = np.empty(n), np.empty(n), np.empty(d)
    tree = reg.tree if isinstance(reg, FullInertial) else reg._full.tree
    kernels.slotine_li_tree(
        tree, np.ascontiguousarray(columns, dtype=np.int64), u, u_dot, K_D, gamma, tau, sigma,
        q, v, a_hat, a_dot,
    )  # fmt: skip
    return K_D, tau, sigma, a_dot


@pytest.mark.parametrize("name", ["ur5", "panda", "paper_3r", "branching tree"])
@pytest.mark.parametrize("parameters", ["full", "base"])
@pytest.mark.parametrize("gamma_form", ["full", "diagonal"])
def test_the_tree_kernel_is_the_polarized_regressor(trees, name, parameters, gamma_form):
    robot = trees[name]
    reg = FullInertial(robot) if parameters == "full" else BaseParameters(robot)
    assert kinematic_tree(robot.model) is not None
    n, d = robot.n, reg.n_params
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        v, u, u_dot = rng.normal(0.0, 2.0, (3, n))
        a_hat = rng.normal(0.0, 1.0, d)
        if gamma_form == "full":
            A = rng.normal(size=(d, d))
            gamma = A @ A.T / d + np.eye(d)
            gamma_matrix = gamma
        else:
            gamma = rng.uniform(0.1, 1.0, d)
            gamma_matrix = np.diag(gamma)
        K_D, tau, sigma, a_dot = _call(reg, gamma, q, v, u, u_dot, a_hat)
        Y = reg.regressor(q, v, u, u_dot)
        np.testing.assert_array_equal(sigma, v - u)
        expected_tau = Y @ a_hat - K_D @ (v - u)
        expected_rate = -gamma_matrix @ (Y.T @ (v - u))
        scale_tau, scale_rate = np.abs(expected_tau).max(), np.abs(expected_rate).max()
        np.testing.assert_allclose(tau, expected_tau, rtol=0, atol=1e-12 * scale_tau)
        np.testing.assert_allclose(a_dot, expected_rate, rtol=0, atol=1e-12 * scale_rate)


def test_the_tree_kernel_reproduces_pinocchio_dynamics(trees):
    """With the plant's own parameters, u = v and u̇ = q̈: the torque is Pinocchio's RNEA."""
    robot = trees["branching tree"]
    reg = FullInertial(robot)
    rng = np.random.default_rng(2)
    q, v, a = rng.normal(size=(3, robot.n))
    _, tau, sigma, _ = _call(reg, np.ones(reg.n_params), q, v, v, a, reg.true_parameters(robot))
    np.testing.assert_array_equal(sigma, 0.0)
    expected = pin.rnea(robot.model, robot.new_data(), q, v, a)
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_the_packed_tree_follows_the_model(trees):
    tree = kinematic_tree(trees["branching tree"].model)
    n = 6
    assert tree.shape == (4 + TREE_RECORD * n,)
    assert tree[0] == n
    np.testing.assert_array_equal(tree[1:4], [0.3, -1.2, -9.6])
    records = tree[4:].reshape(n, TREE_RECORD)
    np.testing.assert_array_equal(records[:, 0], [0, 1, 2, 3, 2, 5])  # parents
    np.testing.assert_array_equal(records[:, 1], [0, 0, 1, 1, 0, 0])  # revolute, prismatic
    np.testing.assert_allclose(records[1, 3:6], [0.6, 0.0, 0.8])
    np.testing.assert_allclose(records[3, 3:6], [0.0, 0.28, 0.96])


@pytest.mark.parametrize(
    "joint",
    [pin.JointModelHZ(0.1), pin.JointModelRUBZ(), pin.JointModelSpherical()],
    ids=["helical", "continuous", "spherical"],
)
def test_an_unknown_joint_leaves_the_tree_unpacked(joint):
    model = pin.Model()
    model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "a")
    model.addJoint(1, joint, pin.SE3.Identity(), "b")
    assert kinematic_tree(model) is None


@needs_kernels
def test_without_a_tree_slotine_li_keeps_pinocchios_regressor():
    """A helical joint (nq = nv = 1, so vservo takes it): the controller falls back to the two
    polarized Pinocchio regressors, with the same law."""
    model = _branching_tree()
    model.addJoint(6, pin.JointModelHZ(0.05), pin.SE3(np.eye(3), np.array([0, 0, 0.1])), "h")
    model.appendBodyToJoint(7, pin.Inertia.Random(), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", 7, pin.SE3.Identity(), pin.FrameType.BODY))
    robot = Robot(model, "tip")
    ctrl = SlotineLiAdaptive(np.zeros(70), "full", K_D=2.0, gamma_d=0.5)
    ctrl.configure(ControllerContext(robot))
    assert ctrl.tree_ is None and ctrl.kernel_ready_
    assert not isinstance(ctrl.kernel_step(*np.zeros((6, 7))), functools.partial)
    rng = np.random.default_rng(3)
    q, v, u, u_dot = rng.normal(size=(4, 7))
    a_hat = rng.normal(size=70)
    tau, a_dot, _ = ctrl.compute(0.0, a_hat, DynamicInput(q, v, u, u_dot))
    Y = ctrl.regressor_.regressor(q, v, u, u_dot)
    np.testing.assert_allclose(tau, Y @ a_hat - 2.0 * (v - u), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a_dot, -0.5 * (Y.T @ (v - u)), rtol=1e-12, atol=1e-12)


@needs_kernels
def test_slotine_li_takes_the_tree_kernel_with_a_diagonal_gain_as_its_diagonal(trees):
    robot = trees["ur5"]
    for gamma_d, diagonal in ((0.5, True), (np.eye(36) + 0.01, False)):
        ctrl = SlotineLiAdaptive(np.zeros(36), "base", gamma_d=gamma_d)
        ctrl.configure(ControllerContext(robot))
        step = ctrl.kernel_step(*np.zeros((6, robot.n)))
        assert step.func is kernels.slotine_li_tree
        assert ctrl.gamma_kernel_.shape == ((36,) if diagonal else (36, 36))


def _bad_call(tree, columns, d=60, n=6, gamma=None):
    z = np.zeros(n)
    kernels.slotine_li_tree(
        tree, np.array(columns, dtype=np.int64), z, z, np.eye(n),
        np.ones(d) if gamma is None else gamma, np.empty(n), np.empty(n), z, z, np.zeros(d),
        np.empty(d),
    )  # fmt: skip


def test_the_tree_kernel_refuses_what_does_not_fit(trees):
    tree = kinematic_tree(trees["ur5"].model)
    _bad_call(tree, [])  # fits
    _bad_call(tree, [0, 5, 59], d=3)
    bad_parent = tree.copy()
    bad_parent[4 + TREE_RECORD * 2] = 3.0  # joint 3's parent is itself
    bad_kind = tree.copy()
    bad_kind[4 + 1] = 2.0
    cases = [
        (tree[:-1], [], 60, None),  # a truncated tree
        (bad_parent, [], 60, None),
        (bad_kind, [], 60, None),
        (tree, [0, 60], 2, None),  # a column outside the regressor
        (tree, [5, 5], 2, None),  # columns not ascending
        (tree, [], 59, None),  # a_hat not 10 n without columns
        (tree, [], 60, np.ones(59)),  # Γ neither d × d nor d
    ]
    for bad_tree, columns, d, gamma in cases:
        with pytest.raises(ValueError, match="slotine_li_tree"):
            _bad_call(bad_tree, columns, d=d, gamma=gamma)
