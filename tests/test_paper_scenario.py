"""The paper's Section 4 experiment end to end (configs/paper_3r.yaml), as the CLI runs it.

Thresholds come from the core issue and shared/design/paper-scenario.md. These are the
slowest tests of the suite (≈ 30 s in all): one 30 s run per integrator and variant.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict, load_experiment
from vservo.simulation.integrators import make_integrator


@pytest.fixture(scope="module")
def rk4_result():
    exp = load_experiment()
    exp.integrator = make_integrator("rk4", dt=1e-3)
    return exp.run()


@pytest.fixture(scope="module")
def adaptive_result():
    exp = load_experiment()  # the shipped default integrator
    assert exp.integrator.describe().startswith("adaptive")
    return exp.run()


def _variant(mutate):
    data, _ = load_yaml(None)
    data = copy.deepcopy(data)
    mutate(data)
    return experiment_from_dict(data, "<variant>").run()


def _check_converged(result):
    s = result.summary
    assert s["stop_reason"] is None
    assert s["rms_exy_window"] <= 0.5
    assert s["rms_ea_window"] <= 0.15
    assert s["rms_eo_window"] <= 0.1
    assert s["converged"]


def test_rk4_converges_with_the_papers_transient(rk4_result):
    r = rk4_result
    _check_converged(r)
    t = r.t
    e = np.linalg.norm(r["e_xy"], axis=1)
    # Peak centroid error of ~25 px near 0.3 s from the 120° rotated prior.
    assert 15.0 <= e.max() <= 35.0
    assert 0.1 <= t[e.argmax()] <= 0.8
    assert e[t >= 5.0].max() <= 3.0
    # Short torque spike on joint 1 (tens of N·m) before 1 s, then τ2 carries gravity.
    tau = r["tau"]
    assert np.abs(tau[:, 0]).max() >= 10.0
    assert t[np.abs(tau[:, 0]).argmax()] <= 1.0
    assert np.abs(tau[t > 10.0, 0]).max() <= 2.0
    assert 3.0 <= tau[t > 10.0, 1].mean() <= 12.0


def test_estimates_behave_as_the_paper_describes(rk4_result):
    r = rk4_result
    t, a_perp = r.t, r["a_perp"]
    early = t <= 1.0
    # The cosine components (a1, a2) start negative (φ̂ = 120°) and change sign within 1 s.
    for i in (0, 1):
        assert a_perp[0, i] < 0 and np.any(a_perp[early, i] > 0)
    truth = r.summary["true_parameters"]
    a_d, a_d_true = r["a_d"], np.array(truth["a_d"])
    # Gravity terms approach the truth (no PE for the inertial ones).
    for i in (4, 5):
        assert abs(a_d[-1, i] - a_d_true[i]) < abs(a_d[0, i] - a_d_true[i])


def test_projection_keeps_estimates_in_their_annuli(rk4_result):
    r = rk4_result
    norm_perp = np.linalg.norm(r["a_perp"], axis=1)
    norm_z = np.linalg.norm(r["a_z"], axis=1)
    # RK4 steps across the switching surface: the overshoot is O(dt), measured ≈ 2e-5 relative.
    assert norm_perp.min() >= 2.0 * (1 - 1e-4) and norm_perp.max() <= 28.28 * (1 + 1e-4)
    assert norm_z.min() >= 0.03 * (1 - 1e-4) and norm_z.max() <= 0.13 * (1 + 1e-4)
    assert np.any(r["projection_z"] != 0)  # â_z rides its lower bound at times


def test_adaptive_integrator_converges_and_matches_rk4(rk4_result, adaptive_result):
    _check_converged(adaptive_result)
    a, b = rk4_result, adaptive_result
    np.testing.assert_array_equal(a.t, b.t)
    late = a.t >= 1.0
    assert np.abs(a["p_v"][late] - b["p_v"][late]).max() <= 0.01
    assert b.summary["rhs_evaluations"] < a.summary["rhs_evaluations"] / 2


def test_printed_az_law_also_converges():
    def printed(d):
        d["kinematic_loop"]["params"]["az_law"] = "printed"
        d["simulation"]["integrator"] = "adaptive"
        d["simulation"].pop("dt", None)

    _check_converged(_variant(printed))


def test_camera_below_diverges_early_with_a_reason():
    """paper-scenario.md: the literal R = R_z(φ) camera (1 m below) fails at ≈ 0.37 s.

    Measured: u̇ and τ grow without bound from ≈ 0.3 s while the Hadamard ratio of Ĵ* is
    still ≈ 0.03 (â⊥ leaves the consistent manifold), and the state turns non-finite at
    0.3685 s with RK4 at 1 ms (0.419 s at 0.1 ms); the shipped adaptive integrator stops on
    step-size underflow at 0.42 s, as the solution blows up: the stop is reported, data kept.
    """

    def below(d):
        d["camera"]["position"] = [0.0, 0.0, -1.0]
        d["camera"]["rotation"] = [["z", 0.0]]
        d["kinematic_loop"]["params"]["parameterization"]["placement"] = "below"

    r = _variant(below)
    assert r.stop_reason is not None
    assert any(cause in r.stop_reason for cause in ("singular", "non-finite", "underflow"))
    assert 0.1 <= r.t[-1] <= 1.0
    assert np.all(np.isfinite(r["p_v"]))  # everything up to the stop is kept
