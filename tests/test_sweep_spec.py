"""Tests of vservo.experiments.sweep.spec: sweep files, their validation and the seeded tasks."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from sweep_helpers import sweep_data

from vservo.experiments.config import ConfigError
from vservo.experiments.sweep import load_sweep


def test_tasks_are_seeded_and_shared_across_variants() -> None:
    sw = load_sweep(sweep_data(samples=3), "<t>")
    tasks = list(sw.tasks())
    assert len(tasks) == sw.n_runs() == 2 * 3 * 2
    assert [t["index"] for t in tasks] == list(range(12))
    again = list(load_sweep(sweep_data(samples=3), "<t>").tasks())
    assert tasks == again
    by_point: dict[int, list[dict]] = {}
    for t in tasks:
        by_point.setdefault(t["point"], []).append(t)
    for group in by_point.values():  # common random numbers: same draws for every variant
        assert len({json.dumps(t["params"]) for t in group}) == 1
        assert len({t["seed"] for t in group}) == 1
    draws = [g[0]["params"]["focal_error"] for g in by_point.values()]
    assert len(set(draws)) == len(draws) and all(-0.1 <= d <= 0.1 for d in draws)
    other = list(load_sweep(sweep_data(samples=3, seed=12), "<t>").tasks())
    assert other[0]["params"]["focal_error"] != tasks[0]["params"]["focal_error"]


def test_common_draws_share_the_samples_across_grid_points() -> None:
    def draws(**extra) -> dict[tuple, tuple]:
        tasks = load_sweep(sweep_data(samples=3, **extra), "<t>").tasks()
        return {
            (t["params"]["misalignment"], t["sample"]): (t["params"]["focal_error"], t["seed"])
            for t in tasks
        }

    per_point, common = draws(), draws(common_draws=True)
    for sample in range(3):  # sample k is the same draw (and noise seed) at 90 and at 120 deg
        assert common[(90.0, sample)] == common[(120.0, sample)]
        assert per_point[(90.0, sample)] != per_point[(120.0, sample)]
    assert len({common[(90.0, k)] for k in range(3)}) == 3
    assert per_point[(90.0, 0)] == common[(90.0, 0)]  # point 0 is sample 0 either way
    with pytest.raises(ConfigError, match="common_draws: expected true or false, got 'yes'"):
        load_sweep(sweep_data(common_draws="yes"), "<t>")


@pytest.mark.parametrize(
    ("param", "match"),
    [
        ({"values": [1], "effect": "nope"}, "unknown sweep effect 'nope'"),
        ({"effect": "mass_scale"}, "exactly one source"),
        ({"values": [1], "uniform": [0, 1], "set": "a.b"}, "exactly one source"),
        ({"values": [1]}, "exactly one target"),
        ({"grid": {"start": 0, "stop": 1}, "set": "a"}, "grid"),
        ({"uniform": [0], "set": "a"}, r"expected \[a, b\]"),
        ({"values": [1], "set": "a[x]"}, "bad path"),
        ({"values": [1], "effect": "mass_scale", "axis": "z"}, r"axis: unknown key\. Valid keys"),
    ],
)
def test_parameter_errors(param, match) -> None:
    with pytest.raises(ConfigError, match=match):
        load_sweep(sweep_data(parameters={"p": param}), "<t>")


@pytest.mark.parametrize(
    ("source", "spec", "match"),
    [
        ("uniform", [1, float("nan")], r"uniform: expected two finite numbers, got \[1, nan\]"),
        ("uniform", [float("-inf"), 1], "uniform: expected two finite numbers"),
        ("uniform", [9 * 10**400, 1], "uniform: expected two finite numbers, got"),
        ("uniform", [2, 1], r"uniform: needs lo <= hi, got \[2, 1\]"),
        ("uniform", [-1e308, 1e308], "uniform: hi - lo overflows"),
        ("normal", [0, float("inf")], "normal: expected two finite numbers"),
        ("normal", [0, -1], "normal: the standard deviation must be >= 0"),
        ("loguniform", [1, float("inf")], "loguniform: expected two finite numbers"),
        ("loguniform", [0, 1], "loguniform: needs 0 < lo <= hi"),
        ("integers", [1, 1e300], "integers: expected two whole numbers within ±2\\^53"),
        ("integers", [0, 1.5], "integers: expected two whole numbers"),
        ("integers", [5, 1], "integers: needs lo <= hi"),
    ],
)
def test_random_ranges_are_checked_for_their_draw(source, spec, match) -> None:
    """Refused when loaded, in one line, instead of an OverflowError or a NaN draw at run time."""
    with pytest.raises(ConfigError, match=match):
        load_sweep(sweep_data(parameters={"p": {source: spec, "set": "a.b"}}), "<t>")


@pytest.mark.parametrize(
    ("source", "spec"), [("uniform", [2, 2]), ("integers", [-3, 3.0]), ("normal", [0, 0])]
)
def test_degenerate_but_valid_ranges_draw(source, spec) -> None:
    sweep = load_sweep(sweep_data(parameters={"p": {source: spec, "set": "a.b"}}), "<t>")
    values = [t["params"]["p"] for t in sweep.tasks()]
    assert values and all(np.isfinite(values))


def test_grid_values_run_from_start_to_stop_by_step() -> None:
    data = sweep_data(
        parameters={"g": {"grid": {"start": -180, "stop": 180, "step": 90}, "set": "x"}}
    )
    assert load_sweep(data, "<t>").parameters[0].grid_values() == [-180, -90, 0, 90, 180]


def test_seeds_follow_the_documented_seed_sequence() -> None:
    """Run seeds are SeedSequence(seed, spawn_key=(point,)) (or (sample,) with common_draws)."""
    for common in (False, True):
        sw = load_sweep(sweep_data(samples=3, common_draws=common), "<t>")
        for task in sw.tasks():
            key = task["sample"] if common else task["point"]
            ss = np.random.SeedSequence(11, spawn_key=(key,))
            assert task["seed"] == int(ss.generate_state(1, np.uint32)[0]), (common, task)


@pytest.mark.parametrize(
    ("grid", "match"),
    [
        ({"start": 0.0, "stop": 1.0, "step": "small"}, "expected a finite number"),
        ({"start": 0.0, "stop": 1.0, "num": 2.5}, "whole number"),
        ({"start": 1.0, "stop": 0.0, "step": 0.1}, "stop must be >= start"),
        ({"start": 0.0, "stop": 360.0, "step": 1e-9}, "runs; the bound is"),
    ],
)
def test_bad_or_huge_grids_are_refused_in_one_line_and_fast(grid, match) -> None:
    data = sweep_data()
    data["parameters"]["misalignment"] = {"grid": grid, "set": "robot.q0[0]"}
    start = time.monotonic()
    with pytest.raises(ConfigError, match=match):
        load_sweep(data, "<t>")
    assert time.monotonic() - start < 1.0


def test_an_unknown_parameter_key_is_named_with_a_suggestion() -> None:
    data = sweep_data()
    data["parameters"]["misalignment"] = {"valeus": [1.0, 2.0], "set": "robot.q0[0]"}
    with pytest.raises(
        ConfigError, match=r"parameters\.misalignment\.valeus: unknown key\. Did you mean 'values'"
    ):
        load_sweep(data, "<t>")


def test_parameters_carry_their_units_for_the_plots() -> None:
    sw = load_sweep(sweep_data(), "<t>")
    assert {p.name: p.unit for p in sw.parameters} == {
        "misalignment": "deg",
        "focal_error": "relative",
    }
    data = sweep_data()
    data["parameters"]["focal_error"]["unit"] = 3
    with pytest.raises(ConfigError, match="unit: expected text"):
        load_sweep(data, "<t>")


def test_changes_reach_every_variant_and_the_config_hash() -> None:
    plain = load_sweep(sweep_data(), "<t>")
    changed = load_sweep(sweep_data(), "<t>", changes={"kinematic_loop.params.K_o": 3.0})
    assert all(v.kinematic_loop.params["K_o"] == 3.0 for v in changed.variants.values())
    assert changed.config_hash() != plain.config_hash()  # a resume with other changes is refused
    same = load_sweep(sweep_data(), "<t>", changes={"kinematic_loop.params.K_o": 3.0})
    assert same.config_hash() == changed.config_hash()
