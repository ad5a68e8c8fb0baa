"""The benchmark helpers build what they claim and time it (no timing assertions)."""

from __future__ import annotations

import numpy as np

from vservo.reports.bench import panda_runner, pinocchio_floor_us, rhs_cost_us


def test_panda_setup_is_the_generic_one_and_costs_are_measured():
    runner = panda_runner()
    assert runner.plant.n == 7
    assert type(runner.kinematic.regressor_).__name__ == "CameraOnly"
    assert type(runner.dynamic.regressor_).__name__ == "BaseParameters"
    x = runner.initial_state()
    assert np.all(np.isfinite(runner.rhs(0.0, x)))
    # both are timed (finite, positive); their order is not asserted: two medians taken on a
    # host whose speed drifts by 2x (seen on a shared VM) can come out either way
    costs = rhs_cost_us(runner, calls=200, repeats=5), pinocchio_floor_us(runner, True, 200, 5)
    assert all(np.isfinite(c) and c > 0 for c in costs)
