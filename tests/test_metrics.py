"""Tests of vservo.simulation.metrics.summarize on hand-built signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vservo.simulation.metrics import CONVERGED_EA, CONVERGED_EXY, DEFAULT_WINDOW, summarize

T = np.linspace(0.0, 20.0, 2001)  # 10 ms samples, t[1000] == 10.0 exactly


def signals(exy_in, exy_out, ea_in, ea_out, window: float = DEFAULT_WINDOW, **extra):
    """Constant-magnitude errors: ``*_in`` over the last ``window`` s, ``*_out`` before."""
    inside = T >= T[-1] - window
    direction = np.array([0.6, 0.8])  # unit vector: ‖e_xy‖ is the given magnitude
    e_xy = np.where(inside[:, None], exy_in, exy_out) * direction
    # Alternate the sign of e_a so a plain mean would be 0 while the RMS is |value|.
    sign = np.where(np.arange(T.size) % 2 == 0, 1.0, -1.0)
    e_a = np.where(inside, ea_in, ea_out) * sign
    return {"t": T, "e_xy": e_xy, "e_a": e_a, **extra}


def test_window_rms_uses_only_the_last_window_seconds() -> None:
    s = summarize(signals(0.5, 50.0, 0.2, 7.0), None)
    assert s["window"] == DEFAULT_WINDOW
    assert s["t_end"] == 20.0
    assert s["rms_exy_window"] == pytest.approx(0.5, rel=1e-12)
    assert s["rms_ea_window"] == pytest.approx(0.2, rel=1e-12)
    # Peaks are over the whole run.
    assert s["peak_exy"] == pytest.approx(50.0, rel=1e-12)
    assert s["peak_ea"] == pytest.approx(7.0, rel=1e-12)


@pytest.mark.parametrize("window", [2.0, 5.0, 15.0])
def test_window_length_is_respected(window: float) -> None:
    s = summarize(signals(1.5, 40.0, 0.1, 9.0, window=window), None, window=window)
    assert s["window"] == window
    assert s["rms_exy_window"] == pytest.approx(1.5, rel=1e-12)
    assert s["rms_ea_window"] == pytest.approx(0.1, rel=1e-12)


def test_window_rms_mixes_values_by_sample_count() -> None:
    # The default 10 s window covers 1001 samples: [10, 20]; make the first half of it
    # (t in [10, 15)) 3 px and the rest 0 px, and the pre-window part huge.
    e_xy = np.zeros((T.size, 2))
    e_xy[T < 10.0, 0] = 1000.0
    e_xy[(T >= 10.0) & (T < 15.0), 0] = 3.0
    s = summarize({"t": T, "e_xy": e_xy, "e_a": np.zeros(T.size)}, None)
    n_window = np.count_nonzero(T >= 10.0)
    n_three = np.count_nonzero((T >= 10.0) & (T < 15.0))
    assert s["rms_exy_window"] == pytest.approx(3.0 * math.sqrt(n_three / n_window), rel=1e-12)
    assert s["peak_exy"] == 1000.0


def test_window_longer_than_the_run_uses_everything() -> None:
    t = np.linspace(0.0, 2.0, 5)
    e_a = np.array([1.0, -1.0, 1.0, -1.0, 3.0])
    s = summarize({"t": t, "e_xy": np.zeros((5, 2)), "e_a": e_a}, None, window=10.0)
    assert s["rms_ea_window"] == pytest.approx(math.sqrt(13.0 / 5.0))
    assert s["t_end"] == 2.0


def test_converged_when_small_errors_and_no_stop() -> None:
    s = summarize(signals(0.5 * CONVERGED_EXY, 100.0, 0.5 * CONVERGED_EA, 100.0), None)
    assert s["converged"] is True


def test_not_converged_when_stopped_early() -> None:
    s = summarize(signals(0.0, 0.0, 0.0, 0.0), "target outside the image at t = 3.0000 s")
    assert s["rms_exy_window"] == 0.0
    assert s["converged"] is False


def test_converged_thresholds_are_inclusive() -> None:
    # RMS exactly at the thresholds (‖[1, 0]‖ = 1 and |±0.5| = 0.5 are exact in floats).
    e_xy = np.zeros((T.size, 2))
    e_xy[:, 0] = CONVERGED_EXY
    e_a = np.full(T.size, CONVERGED_EA)
    e_a[::2] *= -1.0
    s = summarize({"t": T, "e_xy": e_xy, "e_a": e_a}, None)
    assert s["rms_exy_window"] == CONVERGED_EXY
    assert s["rms_ea_window"] == CONVERGED_EA
    assert s["converged"] is True


def test_not_converged_when_centroid_error_too_large() -> None:
    s = summarize(signals(1.01 * CONVERGED_EXY, 0.0, 0.0, 0.0), None)
    assert s["converged"] is False


def test_not_converged_when_area_error_too_large() -> None:
    s = summarize(signals(0.0, 0.0, 1.01 * CONVERGED_EA, 0.0), None)
    assert s["converged"] is False


def test_thresholds() -> None:
    assert CONVERGED_EXY == 1.0
    assert CONVERGED_EA == 0.5
    assert DEFAULT_WINDOW == 10.0


def test_observer_error_is_optional() -> None:
    base = signals(0.5, 5.0, 0.1, 1.0)
    s = summarize(base, None)
    assert "rms_eo_window" not in s
    assert "peak_eo" not in s
    e_o = np.zeros((T.size, 2))
    e_o[T >= 10.0] = [0.0, -2.0]
    e_o[T < 10.0] = [30.0, 40.0]
    s = summarize({**base, "e_o": e_o}, None)
    assert s["rms_eo_window"] == pytest.approx(2.0, rel=1e-12)
    assert s["peak_eo"] == pytest.approx(50.0, rel=1e-12)
    # e_o does not change the convergence verdict.
    assert s["converged"] is True


def test_tau_and_jacobian_ratio() -> None:
    tau = np.zeros((T.size, 3))
    tau[5] = [1.0, -7.0, 2.0]
    tau[1500] = [-4.0, 3.0, 0.5]
    ratio = np.linspace(0.9, 0.2, T.size)
    s = summarize({**signals(0, 0, 0, 0), "tau": tau, "jacobian_ratio": ratio}, None)
    assert s["peak_tau"] == [4.0, 7.0, 2.0]
    assert s["min_jacobian_ratio"] == pytest.approx(0.2)
    assert "peak_tau" not in summarize(signals(0, 0, 0, 0), None)
    assert "min_jacobian_ratio" not in summarize(signals(0, 0, 0, 0), None)


def test_empty_run() -> None:
    s = summarize({"t": np.zeros(0)}, "non-finite state at t = 0.0000 s")
    assert s["t_end"] == 0.0
    assert math.isnan(s["rms_exy_window"])
    assert math.isnan(s["peak_ea"])
    assert s["converged"] is False


def test_empty_run_without_stop_reason_is_not_converged() -> None:
    # NaN RMS must never count as "small enough".
    s = summarize({"t": np.zeros(0)}, None)
    assert s["converged"] is False


def test_values_are_plain_python_types() -> None:
    s = summarize(signals(0.5, 5.0, 0.1, 1.0), None)
    for key in ("t_end", "rms_exy_window", "rms_ea_window", "peak_exy", "peak_ea"):
        assert type(s[key]) is float, key
    assert type(s["converged"]) is bool
