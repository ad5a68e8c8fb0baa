"""The base-parameter selection is decided by structure, not by roundoff (vservo.model.basis).

The same robot must give the same base columns, names and combination on every CPU and BLAS.
Pivoted QR did not (OpenBLAS kernels broke ties between pivots differently); the fixed-order
rank test must give one answer whatever the samples: 10 seeds, twice the samples, permuted
rows and rows scaled by random factors.
"""

from __future__ import annotations

import numpy as np
import pytest

from vservo.model.basis import BasisError, independent_columns
from vservo.model.dynamic_regressors import BaseParameters, FullInertial
from vservo.model.kinematic_regressors import CameraGeometry
from vservo.model.robot import Robot


@pytest.fixture(scope="module")
def robots() -> dict[str, Robot]:
    return {
        "ur5": Robot.load("ur5", target_frame="tool0", target_offset=[0, 0, 0.1]),
        "panda": Robot.load(
            "panda",
            target_frame="panda_hand",
            target_offset=[0, 0, 0.1],
            locked_joints=["panda_finger_joint1", "panda_finger_joint2"],
        ),
        "paper_3r": Robot.load("paper_3r"),
    }


def dynamic_samples(robot: Robot, count: int, seed: int) -> np.ndarray:
    full, rng, n = FullInertial(robot), np.random.default_rng(seed), robot.n
    return np.vstack(
        [
            full.regressor(rng.uniform(-np.pi, np.pi, n), *rng.standard_normal((3, n)))
            for _ in range(count)
        ]
    )


@pytest.mark.parametrize("name", ["ur5", "panda", "paper_3r"])
def test_dynamic_selection_is_the_same_for_any_samples(robots, name):
    robot = robots[name]
    reference = BaseParameters(robot)
    for seed in range(10):
        other = BaseParameters(robot, seed=seed)
        assert np.array_equal(other.independent_columns, reference.independent_columns)
        assert other.parameter_names == reference.parameter_names
        np.testing.assert_allclose(other.combination, reference.combination, atol=1e-9)
    doubled = BaseParameters(robot, n_samples=40)
    assert np.array_equal(doubled.independent_columns, reference.independent_columns)
    rng = np.random.default_rng(5)
    W = dynamic_samples(robot, 20, seed=3)
    for rows in (W[rng.permutation(len(W))], W * rng.uniform(0.2, 5.0, (len(W), 1))):
        basis = independent_columns(rows)
        assert np.array_equal(basis.independent, reference.independent_columns)
        np.testing.assert_allclose(basis.combination, reference.combination, atol=1e-9)


@pytest.mark.parametrize("name", ["ur5", "panda", "paper_3r"])
def test_rank_decisions_have_a_wide_margin(robots, name):
    basis = independent_columns(dynamic_samples(robots[name], 20, seed=0))
    kept = basis.residuals[basis.independent]
    dropped = basis.residuals[basis.dependent]
    assert kept.min() > 0.1  # measured ≥ 0.48
    assert dropped.max() < 1e-12  # rounding level


def test_combination_reproduces_the_dependent_columns(robots):
    W = dynamic_samples(robots["ur5"], 25, seed=9)
    basis = independent_columns(W)
    scale = np.abs(W).max()
    assert np.abs(W[:, basis.dependent] - W[:, basis.independent] @ basis.combination).max() < (
        1e-10 * scale
    )
    pi = np.random.default_rng(0).standard_normal(W.shape[1])
    np.testing.assert_allclose(W @ pi, W[:, basis.independent] @ basis.reduce(pi), atol=1e-9)


def test_camera_geometry_selection_is_the_same_for_any_samples(robots):
    robot = robots["ur5"]
    reference = CameraGeometry(robot)
    for seed in range(1, 10):
        other = CameraGeometry(robot, seed=seed)
        assert other.perp_names == reference.perp_names
        assert other.z_names == reference.z_names
        np.testing.assert_allclose(other._combination, reference._combination, atol=1e-9)
    doubled = CameraGeometry(robot, n_samples=8 * 9 * len(reference._slots))
    assert doubled.z_names == reference.z_names


def test_first_column_of_a_dependent_group_is_kept():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((2, 30))
    W = np.column_stack([np.zeros(30), a, 2.0 * a, b, a - 3.0 * b, a + b * 1e-3])
    basis = independent_columns(W)
    assert basis.independent.tolist() == [1, 3]
    assert basis.dependent.tolist() == [0, 2, 4, 5]
    np.testing.assert_allclose(basis.combination, [[0, 2, 1, 1], [0, 0, -3, 1e-3]], atol=1e-12)


def test_an_ambiguous_column_is_refused():
    rng = np.random.default_rng(1)
    a, b = rng.standard_normal((2, 30))
    nearly = a + 1e-8 * b  # residual ≈ 1e-8 of its norm: tol = 1e-8 cannot decide
    with pytest.raises(BasisError, match="column 1 is ambiguous"):
        independent_columns(np.column_stack([a, nearly]), tol=1e-8)
    # ... and a tolerance far from it decides
    assert independent_columns(np.column_stack([a, nearly]), tol=1e-4).rank == 1
    with pytest.raises(BasisError, match="tol must be in"):
        independent_columns(np.column_stack([a, b]), tol=0.0)


def test_a_tiny_column_far_above_rounding_is_kept():
    """A column 1e-6 of the largest (a URDF axis tilted by 1e-6 rad) is real, not roundoff:
    the decision is relative to the largest column norm, so it is kept, and its dependent
    copy (residual at rounding level) is eliminated."""
    rng = np.random.default_rng(2)
    a, b = rng.standard_normal((2, 40))
    W = np.column_stack([a, 1e-6 * b, 2e-6 * b, a + b])
    basis = independent_columns(W)
    assert basis.independent.tolist() == [0, 1]
    assert basis.dependent.tolist() == [2, 3]


def test_the_so101_base_is_decided_and_the_refusal_names_the_way_out():
    robot = Robot.load("so101", locked_joints=["root_joint", "gripper"])
    base = BaseParameters(robot)  # was refused: column 1's norm 1.47e-6 was "ambiguous"
    assert "shoulder_link.mcx" in base.parameter_names
    W = dynamic_samples(robot, 20, seed=0)
    np.testing.assert_allclose(
        W[:, base.dependent_columns], W[:, base.independent_columns] @ base.combination,
        atol=1e-10 * np.abs(W).max(),
    )  # fmt: skip
    with pytest.raises(BasisError, match="use regressor: full instead"):
        BaseParameters(robot, tol=1.3e-6)
