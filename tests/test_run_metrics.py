"""Tests of vservo.simulation.metrics.run_metrics (the compare/sweep metric set) on hand-built
signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vservo.simulation.metrics import run_metrics, summarize
from vservo.simulation.results import Result

T = np.linspace(0.0, 20.0, 2001)  # 10 ms samples


def base_signals(**extra) -> dict[str, np.ndarray]:
    e_xy = np.zeros((T.size, 2))
    e_xy[:, 0] = 3.0  # ‖e_xy‖ = 5 everywhere
    e_xy[:, 1] = 4.0
    return {"t": T, "e_xy": e_xy, "e_a": np.full(T.size, -0.25), **extra}


def result(signals, stop_reason=None, wall=1.5, duration=20.0, window=10.0) -> Result:
    summary = {
        "stop_reason": stop_reason,
        "wall_time": wall,
        "duration": duration,
        "window": window,
    }
    return Result(signals, summary)


def test_rms_and_max_overall_and_window() -> None:
    s = base_signals()
    s["e_xy"][T < 10.0] *= 10.0  # 50 px before the window, 5 px inside
    m = run_metrics(result(s))
    assert m["rms_exy_window"] == pytest.approx(5.0)
    assert m["max_exy_window"] == pytest.approx(5.0)
    assert m["max_exy"] == pytest.approx(50.0)
    n_out = np.sum(T < 10.0)
    assert m["rms_exy"] == pytest.approx(math.sqrt((n_out * 2500 + (T.size - n_out) * 25) / T.size))
    assert m["rms_ea"] == pytest.approx(0.25)
    assert m["max_ea"] == pytest.approx(0.25)
    assert "rms_eo" not in m  # no observer signal, no observer metric


def test_observer_error_metrics_when_reported() -> None:
    e_o = np.zeros((T.size, 2))
    e_o[:, 1] = -2.0
    m = run_metrics(result(base_signals(e_o=e_o)))
    assert m["rms_eo"] == pytest.approx(2.0)
    assert m["max_eo_window"] == pytest.approx(2.0)


def test_itae_of_a_constant_error() -> None:
    m = run_metrics(result(base_signals()))
    # ∫_0^20 t · 5 dt = 5 · 200 (trapezoid is exact for a linear integrand)
    assert m["itae_exy"] == pytest.approx(1000.0)
    assert m["itae_ea"] == pytest.approx(0.25 * 200.0)


def test_settling_time_is_the_last_violation() -> None:
    s = base_signals()
    s["e_xy"][:] = 0.0
    s["e_a"][:] = 0.0
    s["e_xy"][T <= 3.0, 0] = 2.0  # ‖e_xy‖ > 1 px until t = 3
    s["e_a"][(T > 4.0) & (T <= 4.5)] = 0.6  # |e_a| > 0.5 px until t = 4.5
    assert run_metrics(result(s))["settling_time"] == pytest.approx(4.5)
    s["e_a"][:] = 0.0
    assert run_metrics(result(s))["settling_time"] == pytest.approx(3.0)
    s["e_xy"][:] = 0.0
    assert run_metrics(result(s))["settling_time"] == 0.0
    s["e_xy"][-1, 0] = 2.0  # still violating at the end: not settled
    assert math.isnan(run_metrics(result(s))["settling_time"])


def test_torque_metrics() -> None:
    tau = np.zeros((T.size, 2))
    tau[:, 0] = 2.0
    tau[:, 1] = np.where(np.arange(T.size) % 2 == 0, 1.0, -1.0)  # chattering ±1
    m = run_metrics(result(base_signals(tau=tau)))
    assert m["peak_tau_j1"] == 2.0
    assert m["rms_tau_j1"] == pytest.approx(2.0)
    assert m["peak_tau_j2"] == 1.0
    assert m["rms_tau_j2"] == pytest.approx(1.0)
    assert m["control_energy"] == pytest.approx(5.0 * 20.0)  # ‖τ‖² = 5 for 20 s
    # joint 1 constant: no variation; joint 2 jumps by 2 at each of 2000 steps in 20 s
    assert m["chattering"] == pytest.approx(2.0 * 2000 / 20.0)


def test_jacobian_and_projection_metrics() -> None:
    ratio = np.linspace(1.0, 0.1, T.size)
    proj = np.zeros(T.size)
    proj[:500] = 1.0
    proj[500:700] = -1.0  # either sign counts as active
    extra = {
        "jacobian_ratio": ratio,
        "jacobian_det": np.linspace(-2.0, 3.0, T.size),
        "jacobian_cond": np.linspace(1.0, 40.0, T.size),
        "projection_perp": proj,
        "projection_z": np.zeros(T.size),
    }
    m = run_metrics(result(base_signals(**extra)))
    assert m["min_jacobian_ratio"] == pytest.approx(0.1)
    assert m["min_abs_det_jacobian"] == pytest.approx(np.min(np.abs(extra["jacobian_det"])))
    assert m["max_cond_jacobian"] == pytest.approx(40.0)
    assert m["projection_perp_active"] == pytest.approx(700 / T.size)
    assert m["projection_z_active"] == 0.0


def test_success_and_stop_reason() -> None:
    s = base_signals()
    s["e_xy"][T >= 10.0] = 0.1
    s["e_a"][T >= 10.0] = 0.05
    m = run_metrics(result(s))
    assert m["success"] is True
    assert m["stop_reason"] is None
    assert m["wall_time"] == 1.5
    assert m["success"] == summarize(s, None)["converged"]
    stopped = run_metrics(result(s, stop_reason="singular at t = 3 s"))
    assert stopped["success"] is False
    assert stopped["stop_reason"] == "singular at t = 3 s"
    assert math.isnan(stopped["settling_time"])
    short = run_metrics(result(s, duration=30.0))  # record ends before the planned time
    assert short["success"] is False


def test_plain_signal_dict_and_window_argument() -> None:
    s = base_signals()
    s["e_xy"][T < 15.0] = 100.0
    m = run_metrics(s, window=5.0)
    assert m["window"] == 5.0
    assert m["rms_exy_window"] == pytest.approx(5.0)
    assert m["wall_time"] is None
    assert m["stop_reason"] is None


def test_empty_record_does_not_crash() -> None:
    m = run_metrics({"t": np.zeros(0), "e_xy": np.zeros((0, 2)), "e_a": np.zeros(0)})
    assert m["t_end"] == 0.0
    assert m["success"] is False


def test_non_finite_last_samples_are_left_out() -> None:
    tau = np.ones((T.size, 2))
    tau[-3:] = np.nan
    s = base_signals(tau=tau)
    s["e_xy"][-1] = np.inf
    m = run_metrics(result(s, stop_reason="non-finite state at t = 20 s"))
    assert m["peak_tau_j1"] == 1.0
    assert m["max_exy"] == pytest.approx(5.0)
    assert m["t_end"] == pytest.approx(T[-4])
