"""Tests of vservo.model.dynamic_regressors against Pinocchio's M, C (Christoffel) and g."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pinocchio as pin
import pytest

from vservo.model.dynamic_regressors import (
    BaseParameters,
    FullInertial,
    Paper3RDynamics,
    make_dynamic_regressor,
)
from vservo.model.robot import Robot

PAPER_3R_URDF = str(resources.files("vservo.robots") / "paper_3r.urdf")
PAPER_3R_TRUE = [0.15, 0.26392, 0.0100, 0.0104, 9.92772, 0.3924]
BASE_COUNTS = {"ur5": 36, "panda": 43, "paper_3r": 15}


@pytest.fixture(scope="module")
def base(robots) -> dict[str, BaseParameters]:
    return {name: BaseParameters(robot) for name, robot in robots.items()}


def random_states(n: int, count: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, n), *rng.standard_normal((3, n))


def slotine_li(robot: Robot, q, v, v_r, a_r) -> np.ndarray:
    """M(q) a_r + C(q, v) v_r + g(q) from independent Pinocchio algorithms."""
    model, data = robot.model, robot.new_data()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    C = pin.computeCoriolisMatrix(model, data, q, v).copy()
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    return M @ a_r + C @ v_r + g


def assert_reproduces_dynamics(reg, plant: Robot, tol: float = 1e-12, count: int = 10):
    true = reg.true_parameters(plant)
    assert true.shape == (reg.n_params,)
    for q, v, v_r, a_r in random_states(plant.n, count):
        Y = reg.regressor(q, v, v_r, a_r)
        assert Y.shape == (plant.n, reg.n_params)
        expected = slotine_li(plant, q, v, v_r, a_r)
        np.testing.assert_allclose(Y @ true, expected, rtol=0, atol=tol * np.abs(expected).max())


def perturbed(robot: Robot, scale: float) -> Robot:
    """Same kinematics, every body's inertia changed (mass, COM and tensor)."""
    model = robot.model.copy()
    rng = np.random.default_rng(7)
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        lever = inertia.lever + 0.01 * rng.standard_normal(3)
        model.inertias[j] = pin.Inertia(scale * inertia.mass, lever, scale * inertia.inertia)
    return Robot(model, robot.target_frame, name=f"{robot.name}-perturbed")


def thin_3r(l2=0.3, m2=3.0, lc2=0.1, I2=0.05, m3=0.5, lc3=0.25, I3=0.004, Iz1=0.2) -> Robot:
    """A thin-link 3R arm other than the paper's, built by editing the paper's model."""
    model = pin.buildModelFromUrdf(PAPER_3R_URDF)
    model.inertias[1] = pin.Inertia(1.5, np.array([0.0, 0.0, 0.05]), np.diag([0.1, 0.1, Iz1]))
    model.inertias[2] = pin.Inertia(m2, np.array([lc2, 0.0, 0.0]), np.diag([0.0, I2, I2]))
    model.inertias[3] = pin.Inertia(m3, np.array([lc3, 0.0, 0.0]), np.diag([0.0, I3, I3]))
    model.jointPlacements[3] = pin.SE3(np.eye(3), np.array([l2, 0.0, 0.0]))
    return Robot(model, "target", name="thin_3r")


# ---------------------------------------------------------------- full and base parameters
@pytest.mark.parametrize("name", ["ur5", "panda", "paper_3r"])
def test_full_inertial_reproduces_slotine_li_dynamics(robots, name):
    reg = FullInertial(robots[name])
    assert reg.n_params == 10 * robots[name].n == len(reg.parameter_names)
    assert_reproduces_dynamics(reg, robots[name])


@pytest.mark.parametrize("name", ["ur5", "panda", "paper_3r"])
def test_base_parameters_reproduce_slotine_li_dynamics(robots, base, name):
    reg = base[name]
    assert reg.n_params == BASE_COUNTS[name] == len(reg.parameter_names)
    assert_reproduces_dynamics(reg, robots[name])


@pytest.mark.parametrize("name", ["ur5", "paper_3r"])
def test_true_parameters_are_those_of_the_plant(robots, base, name):
    """Built on the nominal robot, the regressor must reproduce a plant with other inertias."""
    plant = perturbed(robots[name], 1.3)
    for reg in (FullInertial(robots[name]), base[name]):
        assert not np.allclose(reg.true_parameters(plant), reg.true_parameters(robots[name]))
        assert_reproduces_dynamics(reg, plant)


def test_full_parameters_follow_pinocchio_order(robots):
    robot = robots["ur5"]
    reg = FullInertial(robot)
    expected = [robot.model.inertias[j].toDynamicParameters() for j in range(1, 7)]
    np.testing.assert_array_equal(reg.true_parameters(robot), np.concatenate(expected))
    assert reg.parameter_names[:4] == [
        "shoulder_link.m",
        "shoulder_link.mcx",
        "shoulder_link.mcy",
        "shoulder_link.mcz",
    ]
    assert reg.parameter_names[-1] == "wrist_3_link.Izz"


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_base_combination_holds_for_any_standard_parameters(robots, base, name):
    """W π = W_1 (π_1 + K π_2) for arbitrary π, at states other than the QR samples."""
    reg, full = base[name], FullInertial(robots[name])
    pi = np.random.default_rng(3).standard_normal(full.n_params)
    beta = pi[reg.independent_columns] + reg.combination @ pi[reg.dependent_columns]
    for q, v, v_r, a_r in random_states(robots[name].n, 5, seed=11):
        Y_full = full.regressor(q, v, v_r, a_r)
        np.testing.assert_allclose(
            reg.regressor(q, v, v_r, a_r) @ beta, Y_full @ pi, rtol=0, atol=1e-10
        )


@pytest.mark.parametrize("name", ["ur5", "panda", "paper_3r"])
def test_base_regressor_has_full_column_rank(robots, base, name):
    reg = base[name]
    stacked = np.vstack([reg.regressor(*s) for s in random_states(robots[name].n, 15, seed=5)])
    assert np.linalg.matrix_rank(stacked) == reg.n_params


def test_base_count_does_not_depend_on_the_samples(robots):
    """The pivoting may pick other columns for other samples; the count and exactness hold."""
    robot = robots["paper_3r"]
    for n_samples, seed in ((10, 1), (40, 9)):
        reg = BaseParameters(robot, n_samples=n_samples, seed=seed)
        assert reg.n_params == 15
        assert_reproduces_dynamics(reg, robot, count=3)


def test_polarized_regressor_is_not_the_naive_one(robots):
    """Y(q, v, a_r) gives C(q, v) v, not C(q, v) v_r: far off when v != v_r, equal when v = v_r."""
    robot = robots["ur5"]
    reg = FullInertial(robot)
    true = reg.true_parameters(robot)
    data = robot.new_data()
    for q, v, v_r, a_r in random_states(robot.n, 5):
        naive = pin.computeJointTorqueRegressor(robot.model, data, q, v, a_r).copy()
        polarized = reg.regressor(q, v, v_r, a_r)
        C = pin.computeCoriolisMatrix(robot.model, data, q, v).copy()
        difference = naive @ true - polarized @ true
        np.testing.assert_allclose(difference, C @ (v - v_r), rtol=0, atol=1e-12)
        assert np.abs(difference).max() > 0.2 * np.abs(C @ v_r).max() > 0.05
        np.testing.assert_allclose(reg.regressor(q, v, v, a_r), naive, rtol=0, atol=1e-12)


def test_regressor_returns_fresh_arrays(robots):
    reg = FullInertial(robots["ur5"])
    states = list(random_states(6, 2))
    first = reg.regressor(*states[0])
    kept = first.copy()
    reg.regressor(*states[1])
    np.testing.assert_array_equal(first, kept)


def test_true_parameters_refuse_other_kinematics(robots):
    with pytest.raises(ValueError, match="structure"):
        FullInertial(robots["ur5"]).true_parameters(robots["panda"])
    model = robots["ur5"].model.copy()
    model.jointPlacements[3] = pin.SE3(np.eye(3), model.jointPlacements[3].translation * 1.1)
    longer = Robot(model, "tool0", name="ur5-longer")
    with pytest.raises(ValueError, match="different kinematics"):
        FullInertial(robots["ur5"]).true_parameters(longer)
    model = robots["paper_3r"].model.copy()
    model.gravity = pin.Motion(np.array([0.0, 0.0, -1.62]), np.zeros(3))
    moon = Robot(model, "target", name="moon_3r")
    with pytest.raises(ValueError, match="gravity"):
        FullInertial(robots["paper_3r"]).true_parameters(moon)


def test_base_parameters_need_enough_samples(robots):
    with pytest.raises(ValueError, match="n_samples must be an integer >= 10"):
        BaseParameters(robots["ur5"], n_samples=5)


# ---------------------------------------------------------------- the paper's 6-parameter model
def test_paper_3r_true_parameters(robots):
    reg = Paper3RDynamics(robots["paper_3r"])
    assert reg.n_params == 6 == len(reg.parameter_names)
    np.testing.assert_allclose(reg.true_parameters(robots["paper_3r"]), PAPER_3R_TRUE, atol=1e-14)


def test_paper_3r_matches_pinocchio(robots):
    assert_reproduces_dynamics(Paper3RDynamics(), robots["paper_3r"], tol=1e-13, count=50)


def test_paper_3r_matches_another_thin_link_arm():
    robot = thin_3r()
    reg = Paper3RDynamics(robot)
    g = 9.81
    expected = [0.2, 3 * 0.01 + 0.05 + 0.5 * 0.09, 0.5 * 0.0625 + 0.004, 0.5 * 0.3 * 0.25]
    expected += [g * (3 * 0.1 + 0.5 * 0.3), g * 0.5 * 0.25]
    np.testing.assert_allclose(reg.true_parameters(robot), expected, rtol=1e-14)
    assert_reproduces_dynamics(reg, robot, tol=1e-13)


def test_paper_3r_is_the_christoffel_form(robots):
    """C(q, v) w = C(q, w) v and Ṁ − 2C skew-symmetric, from the regressor alone."""
    reg = Paper3RDynamics()
    a = reg.true_parameters(robots["paper_3r"])
    zero = np.zeros(3)
    for q, v, w, _ in random_states(3, 5):
        g = reg.regressor(q, zero, zero, zero) @ a

        def C(q, x, reg=reg, g=g):
            return np.column_stack([reg.regressor(q, x, e, zero) @ a - g for e in np.eye(3)])

        np.testing.assert_allclose(C(q, v) @ w, C(q, w) @ v, atol=1e-14)
        h = 1e-6

        def M(q):
            return np.column_stack(
                [reg.regressor(q, zero, zero, e) @ a - reg.regressor(q, zero, zero, zero) @ a
                 for e in np.eye(3)]
            )  # fmt: skip

        M_dot = (M(q + h * v) - M(q - h * v)) / (2 * h)
        N = M_dot - 2 * C(q, v)
        np.testing.assert_allclose(N + N.T, 0, atol=1e-8)


def test_paper_3r_refuses_other_robots(robots):
    with pytest.raises(ValueError, match=r"ur5.*3R structure.*3 joints"):
        Paper3RDynamics(robots["ur5"])
    with pytest.raises(ValueError, match="3R structure"):
        Paper3RDynamics().true_parameters(robots["ur5"])


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m.inertias.__setitem__(2, pin.Inertia(4.0, np.array([0.24, 0.0, 0.01]),
                                                         np.diag([0.0, 0.02, 0.02]))),
         "COM of the body of 'joint2' is not on the link axis"),
        (lambda m: m.inertias.__setitem__(3, pin.Inertia(0.2, np.array([0.2, 0.0, 0.0]),
                                                         np.diag([1e-4, 0.002, 0.002]))),
         "inertia of the body of 'joint3'"),
        (lambda m: m.jointPlacements.__setitem__(3, pin.SE3(np.eye(3), np.array([0.26, 0.05, 0]))),
         "link 2 must be horizontal"),
        (lambda m: m.jointPlacements.__setitem__(2, pin.SE3(np.eye(3), np.array([0.05, 0, 0]))),
         "joint 2 is not on joint 1's axis"),
        (lambda m: setattr(m, "gravity", pin.Motion(np.array([0, -9.81, 0]), np.zeros(3))),
         "not along gravity"),
    ],
    ids=["com_off_axis", "axial_inertia", "joint3_off_plane", "shoulder_offset", "gravity"],
)  # fmt: skip
def test_paper_3r_names_what_breaks_the_structure(edit, message):
    model = pin.buildModelFromUrdf(PAPER_3R_URDF)
    edit(model)
    with pytest.raises(ValueError, match=message):
        Paper3RDynamics().true_parameters(Robot(model, "target", name="edited_3r"))


# ---------------------------------------------------------------- factory
def test_make_dynamic_regressor(robots, base):
    assert isinstance(make_dynamic_regressor("full", robots["ur5"]), FullInertial)
    reg = make_dynamic_regressor({"type": "base", "n_samples": 30, "seed": 2}, robots["ur5"])
    assert isinstance(reg, BaseParameters)
    assert reg.n_params == 36
    assert isinstance(make_dynamic_regressor("paper_3r", robots["paper_3r"]), Paper3RDynamics)


def test_make_dynamic_regressor_errors(robots):
    ur5 = robots["ur5"]
    with pytest.raises(ValueError, match=r"'bse'.*Did you mean 'base'.*base, full, paper_3r"):
        make_dynamic_regressor("bse", ur5)
    with pytest.raises(ValueError, match=r"'samples'.*Valid options: n_samples, seed, tol"):
        make_dynamic_regressor({"type": "base", "samples": 30}, ur5)
    with pytest.raises(ValueError, match=r"'tol'.*Valid options: none"):
        make_dynamic_regressor({"type": "full", "tol": 1e-6}, ur5)
    with pytest.raises(ValueError, match="no 'type'"):
        make_dynamic_regressor({"n_samples": 30}, ur5)
    with pytest.raises(ValueError, match="3R structure"):
        make_dynamic_regressor("paper_3r", ur5)
    with pytest.raises(ValueError, match="a type name or a dict"):
        make_dynamic_regressor(["base"], ur5)
    with pytest.raises(ValueError, match=r"tol must be a number in \(0, 1\)"):
        make_dynamic_regressor({"type": "base", "tol": "small"}, ur5)
    with pytest.raises(ValueError, match=r"tol must be a number in \(0, 1\)"):
        make_dynamic_regressor({"type": "base", "tol": 1.5}, ur5)


def test_the_bound_polarized_functions_give_the_regressor_as_two_terms(robots):
    """What Slotine-Li's kernel step binds: Y_g(q, (v + v_r)/2, a_r) − Y_0(q, (v − v_r)/2, 0)."""
    robot = robots["ur5"]
    reg = FullInertial(robot)
    Y_g, Y_0, zero = reg.polarized_functions()
    assert not zero.any() and not zero.flags.writeable
    for q, v, v_r, a_r in random_states(robot.n, 4):
        terms = Y_g(q, 0.5 * (v + v_r), a_r).copy() - Y_0(q, 0.5 * (v - v_r), zero)
        np.testing.assert_array_equal(terms, reg.regressor(q, v, v_r, a_r))
