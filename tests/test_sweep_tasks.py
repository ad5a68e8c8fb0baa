"""Tests of vservo.experiments.sweep.tasks: one run's record."""

from __future__ import annotations

import warnings

import pytest
from sweep_helpers import sweep_data

from vservo.experiments.sweep import load_sweep, run_task


@pytest.mark.parametrize("sensing", [{}, {"frame_rate": 1000.0}], ids=["continuous", "sampled"])
def test_an_overflowing_run_is_a_record_with_its_stop_reason_and_no_numpy_warnings(
    sensing: dict,
) -> None:
    data = sweep_data(duration=0.2, parameters={"s": {"values": [1.0], "effect": "mass_scale"}})
    data["overrides"]["sensing"] = sensing
    data["variants"] = {"overflows": {"dynamic_loop": {"type": "sweep_helpers:Overflowing"}}}
    sw = load_sweep(data, "<t>")
    bundle = {"variants": sw.variants, "parameters": sw.parameters}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        record = run_task(bundle, next(sw.tasks()))
    assert record["status"] == "stopped"
    assert record["message"].startswith("non-finite")
    assert 0.03 <= record["metrics"]["t_end"] < 0.06  # stopped at t = 0.05 s
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]
    assert 0 < record["metrics"]["cpu_time"] <= record["metrics"]["wall_time"] * 1.05
