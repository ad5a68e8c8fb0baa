"""VariableStructureIBVS: conformance, u̇ vs directional difference, convergence with a
misaligned prior (cos δ > 0) and failure with the paper's 120° prior."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from kinematic_scenarios import (
    PAPER_Q0,
    configured,
    inputs,
    paper_camera,
    paper_config,
    paper_reference,
    run_config,
    u_dot_by_directional_difference,
)

from vservo.controllers import ParameterError, VariableStructureIBVS
from vservo.controllers.registry import resolve
from vservo.experiments.experiment import load_experiment
from vservo.model.robot import Robot
from vservo.testing import check_controller

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper_3r_vs.yaml"
NOMINAL = dict(focal=500.0, beta=0.08)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.load("paper_3r")


@pytest.mark.parametrize("placement", ["above", "below"])
def test_check_controller(robot, placement):
    assert resolve("kinematic", "variable_structure_ibvs") is VariableStructureIBVS
    check_controller(VariableStructureIBVS, robot, dict(NOMINAL, phi0=30.0, placement=placement))


@pytest.mark.parametrize("epsilon", [0.5, 5.0])
def test_u_dot_matches_directional_difference(robot, epsilon):
    rng = np.random.default_rng(2)
    reference = paper_reference()
    camera = paper_camera(20.0)
    ctrl = configured(
        VariableStructureIBVS,
        robot,
        **NOMINAL,
        phi0=10.0,
        epsilon=epsilon,
        S_p=[[1.0, 0.2], [0.2, 0.8]],
        p_f0=[0.0, 0.0],
    )
    for _ in range(3):
        q = PAPER_Q0 + 0.1 * rng.standard_normal(3)
        v = 0.4 * rng.standard_normal(3)
        t = float(rng.uniform(0, 10))
        inp = inputs(robot, camera, reference, t, q, v)
        x = inp.p_d[:2] + rng.normal(0, 2, 2)  # near the boundary layer
        # u depends on the filtered centroid (a state), not on p_xy: no image velocity needed.
        # ṗ_f is ~1e4 px/s here (p_f far from p_xy) and ε small: a short step, h = 1e-8.
        ref = ctrl.compute(t, x, inp)[0]
        fd = u_dot_by_directional_difference(ctrl, reference, t, x, inp, h=1e-8)
        np.testing.assert_allclose(ref.u_dot, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def _run(phi0, duration=15.0):
    data = paper_config("variable_structure_ibvs", dict(NOMINAL, phi0=float(phi0)), duration)
    data["simulation"] = {"duration": duration, "integrator": "adaptive", "metrics_window": 5.0}
    return run_config(data).summary


def test_converges_with_a_30_degree_prior_error_and_wrong_intrinsics():
    # true φ = 0, fα = 581.8, β = 0.1; nominal φ0 = 30°, fα̂ = 500, β̂ = 0.08
    s = _run(30.0)
    assert s["stop_reason"] is None and s["converged"]
    assert s["rms_exy_window"] < 1.0  # measured 0.28 px (boundary layer ε = 0.5 px)
    assert abs(s["rms_ea_window"]) < 0.05  # measured 0.011 px²
    assert s["peak_exy"] < 5.0


def test_negative_control_prior_rotated_by_120_degrees_does_not_converge():
    s = _run(120.0, duration=5.0)
    assert not s["converged"]
    assert s["stop_reason"] is not None or s["rms_exy_window"] > 10.0
    assert s["peak_exy"] > 20.0


def test_bad_parameters_are_named(robot):
    for override, param in [
        (dict(epsilon=0.0), "epsilon"),
        (dict(rho0=-1.0), "rho0"),
        (dict(S_p=[[1, 2], [2, 1]]), "S_p"),
        (dict(placement="side"), "placement"),
    ]:
        with pytest.raises(ParameterError) as info:
            configured(VariableStructureIBVS, robot, **dict(NOMINAL, p_f0=[0, 0], **override))
        assert info.value.param == param, override


def test_config_runs():
    exp = load_experiment(CONFIG)
    assert isinstance(exp.kinematic, VariableStructureIBVS)
    exp.duration = 1.0
    assert exp.run().summary["stop_reason"] is None
