"""Tests of vservo.sweep: reproducibility across workers, resume after a kill, failures."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from sweep_helpers import tiny_base

from vservo.cluster import local_cluster
from vservo.config import ConfigError
from vservo.sweep import (
    build_run,
    load_sweep,
    read_index,
    run_sweep,
    run_task,
    set_path,
)

TESTS = Path(__file__).parent


def sweep_data(duration: float = 0.3, **extra) -> dict:
    data = {
        "name": "tiny",
        "base": "paper_3r.yaml",
        "overrides": tiny_base(duration),
        "seed": 11,
        "variants": {
            "cascade": {},
            "computed torque": {"dynamic_loop": {"type": "computed_torque"}},
        },
        "parameters": {
            "misalignment": {
                "values": [90.0, 120.0],
                "effect": "paper_camera_angle",
                "prior_angle": 120.0,
            },
            "focal_error": {"uniform": [-0.1, 0.1], "effect": "prior_focal_error"},
        },
    }
    data.update(extra)
    return data


def records(out: Path, keep_host: bool = False) -> dict[str, dict]:
    """Run files without the timings and host (which legitimately differ)."""
    recs = {}
    for path in sorted((out / "runs").glob("*.json")):
        r = json.loads(path.read_text())
        if not keep_host:
            r.pop("host", None)
        r["metrics"].pop("wall_time", None)
        r["metrics"].pop("cpu_time", None)
        recs[r["run_id"]] = r
    return recs


# ----------------------------------------------------------------------------- config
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
        ({"values": [1], "effect": "nope"}, "unknown 'nope'"),
        ({"effect": "mass_scale"}, "exactly one source"),
        ({"values": [1], "uniform": [0, 1], "set": "a.b"}, "exactly one source"),
        ({"values": [1]}, "exactly one target"),
        ({"grid": {"start": 0, "stop": 1}, "set": "a"}, "grid"),
        ({"uniform": [0], "set": "a"}, r"expected \[a, b\]"),
        ({"values": [1], "set": "a[x]"}, "bad path"),
        ({"values": [1], "effect": "mass_scale", "axis": "z"}, "unknown key 'axis'"),
    ],
)
def test_parameter_errors(param, match) -> None:
    with pytest.raises(ConfigError, match=match):
        load_sweep(sweep_data(parameters={"p": param}), "<t>")


def test_grid_and_paths() -> None:
    data = sweep_data(
        parameters={"g": {"grid": {"start": -180, "stop": 180, "step": 90}, "set": "x"}}
    )
    assert load_sweep(data, "<t>").parameters[0].grid_values() == [-180, -90, 0, 90, 180]
    cfg = {"robot": {"q0": [1.0, 2.0, 3.0]}, "k": {"v": [1.0, 2.0]}}
    set_path(cfg, "robot.q0[1]", 5.0)
    set_path(cfg, "k.v", 2.0, "scale")
    set_path(cfg, "new.key", 1)
    assert cfg == {"robot": {"q0": [1.0, 5.0, 3.0]}, "k": {"v": [2.0, 4.0]}, "new": {"key": 1}}


def test_effects_change_the_run() -> None:
    data = sweep_data(
        parameters={
            "m": {"values": [0.0], "effect": "paper_camera_angle", "prior_angle": 120.0},
            "r": {"values": [30.0], "effect": "prior_rotation"},
            "s": {"values": [2.0], "effect": "mass_scale"},
        }
    )
    sw = load_sweep(data, "<t>")
    bundle = {"base_label": sw.base_label, "variants": sw.variants, "parameters": sw.parameters}
    task = next(sw.tasks())
    exp = build_run(bundle, task)
    # true phi = 120 deg, theta1(0) = -120 deg; the image at t = 0 is the paper's
    assert exp.q0[0] == pytest.approx(-np.radians(120.0))
    runner = exp.runner()
    a_perp = runner.true_parameters()["a_perp"]
    assert np.degrees(np.arctan2(a_perp[2], a_perp[0])) == pytest.approx(120.0)
    # the prior is the true camera rotated by 30 deg about its optical axis: phi_hat = 90 deg
    prior = exp.config["kinematic_loop"]["params"]["a_perp0"]
    assert np.degrees(np.arctan2(prior[2], prior[0])) == pytest.approx(90.0)
    # the plant is twice as heavy, the controllers' nominal model is not
    assert exp.plant.model.inertias[2].mass == pytest.approx(2 * exp.nominal.model.inertias[2].mass)


@pytest.mark.parametrize("sensing", [{}, {"frame_rate": 1000.0}], ids=["continuous", "sampled"])
def test_an_overflowing_run_is_a_record_with_its_stop_reason_and_no_numpy_warnings(
    sensing: dict,
) -> None:
    data = sweep_data(duration=0.2, parameters={"s": {"values": [1.0], "effect": "mass_scale"}})
    data["overrides"]["sensing"] = sensing
    data["variants"] = {"overflows": {"dynamic_loop": {"type": "sweep_helpers:Overflowing"}}}
    sw = load_sweep(data, "<t>")
    bundle = {"base_label": sw.base_label, "variants": sw.variants, "parameters": sw.parameters}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        record = run_task(bundle, next(sw.tasks()))
    assert record["status"] == "stopped"
    assert record["message"].startswith("non-finite")
    assert 0.03 <= record["metrics"]["t_end"] < 0.06  # stopped at t = 0.05 s
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]
    assert 0 < record["metrics"]["cpu_time"] <= record["metrics"]["wall_time"] * 1.05


# ----------------------------------------------------------------------------- execution
def test_same_metrics_with_one_and_two_workers_and_worker_failures(
    tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])
    )
    data = sweep_data()
    data["variants"]["explodes"] = {"dynamic_loop": {"type": "sweep_helpers:Exploding"}}
    sw = load_sweep(data, "<t>")
    one = run_sweep(sw, tmp_path / "one", workers=1, plot=False)  # a LocalCluster of its own
    with local_cluster(2) as cluster:  # an "existing cluster", reached through --scheduler
        two = run_sweep(
            sw, tmp_path / "two", scheduler=cluster.scheduler_address, security=cluster.security
        )
    assert one.workers == 1 and two.workers == 2
    assert one.ran == two.ran == sw.n_runs() == 6
    a, b = records(tmp_path / "one"), records(tmp_path / "two")
    assert a == b
    failed = [r for r in a.values() if r["variant"] == "explodes"]
    assert len(failed) == 2 and one.failed == 2
    for r in failed:
        assert r["status"] == "failed"
        assert "RuntimeError: boom at t =" in r["message"]
    ok = [r for r in a.values() if r["variant"] != "explodes"]
    assert all(r["status"] == "ok" and r["metrics"]["rms_exy_window"] > 0 for r in ok)
    summary = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert summary["variants"]["explodes"]["failed"] == 2
    # per grid point and variant: converged / ran to the end / runs, in task order
    assert summary["grid"] == ["misalignment"]
    assert [p["at"] for p in summary["points"]] == [{"misalignment": 90.0}, {"misalignment": 120.0}]
    for point in summary["points"]:
        cells = point["variants"]
        assert cells["explodes"] == {"runs": 1, "converged": 0, "completed": 0}
        at = point["at"]["misalignment"]
        for v in ("cascade", "computed torque"):
            (row,) = [
                r for r in a.values() if r["variant"] == v and r["params"]["misalignment"] == at
            ]
            assert cells[v] == {
                "runs": 1,
                "converged": int(row["metrics"]["success"]),
                "completed": 1,
            }
    md = (tmp_path / "two" / "summary.md").read_text()
    assert "| misalignment | cascade | computed torque | explodes |" in md
    assert "| 120 | " in md and "| 0 / 0 / 1 |" in md
    assert (tmp_path / "two" / "success_region.png").is_file()
    assert (tmp_path / "two" / "index.csv").read_text().count("\n") == 7


def test_interrupted_sweep_resumes_without_redoing_runs(tmp_path: Path) -> None:
    sw = load_sweep(sweep_data(samples=2), "<t>")
    out = tmp_path / "out"
    first = run_sweep(sw, out, workers=0, max_runs=3, plot=False)  # "interrupted" after 3
    assert (first.ran, first.skipped) == (3, 0)
    done = {p.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*.json")}
    lines = (out / "index.jsonl").read_text().splitlines(keepends=True)
    # a crash after writing run 000002's file, in the middle of its index line
    (out / "index.jsonl").write_text("".join(lines[:2]) + lines[2][:25])
    second = run_sweep(sw, out, workers=0, plot=False)
    assert (second.skipped, second.ran) == (3, sw.n_runs() - 3)
    for name, mtime in done.items():  # finished runs were not rewritten
        assert (out / "runs" / name).stat().st_mtime_ns == mtime
    index = read_index(out / "index.jsonl")
    assert sorted(index) == [f"{i:06d}" for i in range(sw.n_runs())]
    valid = [ln for ln in (out / "index.jsonl").read_text().splitlines() if ln.endswith("}")]
    assert len(valid) == sw.n_runs()
    third = run_sweep(sw, out, workers=0, plot=False)
    assert third.ran == 0
    changed = load_sweep(sweep_data(samples=2, seed=99), "<t>")
    with pytest.raises(ConfigError, match="different config"):
        run_sweep(changed, out, workers=0)


def test_sweep_killed_with_sigkill_then_restarted_finishes_the_rest(tmp_path: Path) -> None:
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(sweep_data(duration=1.0, samples=3)))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "vservo.cli", "sweep", str(cfg), "--out", str(out)]
    proc = subprocess.Popen([*cmd, "--workers", "0", "--quiet", "--no-plot"])
    index_path = out / "index.jsonl"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if index_path.is_file() and len(index_path.read_text().splitlines()) >= 2:
                break
            time.sleep(0.01)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    done = set(read_index(index_path))
    total = 12
    assert 2 <= len(done) < total, "the sweep was not killed halfway"
    sw = load_sweep(cfg)
    report = run_sweep(sw, out, workers=0, plot=False)
    # runs whose file was written before the kill are recovered, never redone
    assert report.skipped >= len(done)
    assert report.skipped + report.ran == total
    assert sorted(read_index(index_path)) == [f"{i:06d}" for i in range(total)]
    assert len(index_path.read_text().splitlines()) == total


def test_a_folder_that_holds_no_sweep_is_never_touched(tmp_path: Path) -> None:
    (tmp_path / "precious.txt").write_text("keep me")
    sw = load_sweep(sweep_data(), "<t>")
    for force in (False, True):
        with pytest.raises(ConfigError, match="holds no sweep"):
            run_sweep(sw, tmp_path, workers=0, force=force)
    assert (tmp_path / "precious.txt").read_text() == "keep me"


# ------------------------------------------------------------------ nothing lost, no one in
def test_seeds_follow_the_documented_seed_sequence() -> None:
    """Run seeds are SeedSequence(seed, spawn_key=(point,)) (or (sample,) with common_draws)."""
    for common in (False, True):
        sw = load_sweep(sweep_data(samples=3, common_draws=common), "<t>")
        for task in sw.tasks():
            key = task["sample"] if common else task["point"]
            ss = np.random.SeedSequence(11, spawn_key=(key,))
            assert task["seed"] == int(ss.generate_state(1, np.uint32)[0]), (common, task)


def test_force_starts_over_but_keeps_a_users_other_files(tmp_path: Path) -> None:
    sw = load_sweep(sweep_data(), "<t>")
    out = tmp_path / "out"
    run_sweep(sw, out, workers=0, plot=False, max_runs=2)
    (out / "my-notes.txt").write_text("keep me")
    (out / "analysis").mkdir()
    (out / "analysis" / "fig.py").write_text("print(1)")
    again = run_sweep(sw, out, workers=0, plot=False, force=True)
    assert (again.skipped, again.ran) == (0, sw.n_runs())
    assert (out / "my-notes.txt").read_text() == "keep me"
    assert (out / "analysis" / "fig.py").is_file()


def test_a_second_sweep_on_the_same_folder_is_refused(tmp_path: Path) -> None:
    from vservo.output import lock_folder

    sw = load_sweep(sweep_data(), "<t>")
    out = tmp_path / "out"
    out.mkdir()
    with lock_folder(out):  # as another live process would hold it
        with pytest.raises(ConfigError, match="is writing into this folder"):
            run_sweep(sw, out, workers=0, plot=False)
    assert not (out / "index.jsonl").exists()


def test_corrupt_index_lines_and_run_files_are_redone_not_fatal(tmp_path: Path) -> None:
    sw = load_sweep(sweep_data(samples=3), "<t>")  # 12 runs
    out = tmp_path / "out"
    run_sweep(sw, out, workers=0, plot=False)
    lines = (out / "index.jsonl").read_bytes().splitlines(keepends=True)
    # keep runs 0-3; damage the rest: a number, an empty object, non-UTF-8 bytes
    (out / "index.jsonl").write_bytes(b"".join(lines[:4]) + b'42\n{}\n\xff\xfe{"run\n')
    for run_id in ("000004", "000005"):
        (out / "runs" / f"{run_id}.json").write_bytes(b"\x00\x01binary\xff")
    (out / "runs" / "000006.json").write_text('{"run_id": "000099"}')  # not this run's file
    resumed = run_sweep(sw, out, workers=0, plot=False)
    assert resumed.skipped + resumed.ran == sw.n_runs()
    assert resumed.skipped == 4 + 5  # 0-3 indexed; 7-11 recovered from their intact run files
    assert resumed.ran == 3  # the damaged runs 4, 5, 6 were redone
    assert sorted(read_index(out / "index.jsonl")) == [f"{i:06d}" for i in range(sw.n_runs())]


def test_retry_failed_redoes_only_failed_runs(tmp_path: Path) -> None:
    data = sweep_data()
    data["variants"]["broken"] = {"kinematic_loop": {"params": {"K_k": -1.0}}}  # always fails
    sw = load_sweep(data, "<t>")
    out = tmp_path / "out"
    first = run_sweep(sw, out, workers=0, plot=False)
    n_failed = first.failed
    assert n_failed == sw.n_points()  # every run of the broken variant
    broken = [r for r in records(out, keep_host=True).values() if r["variant"] == "broken"]
    assert broken and all("host" not in r for r in broken)  # refused on the coordinator
    assert run_sweep(sw, out, workers=0, plot=False).ran == 0
    retried = run_sweep(sw, out, workers=0, plot=False, retry_failed=True)
    assert (retried.ran, retried.failed) == (n_failed, n_failed)
    assert retried.skipped == sw.n_runs() - n_failed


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


def test_ctrl_c_stops_a_sequential_sweep_and_resume_redoes_the_interrupted_run(
    tmp_path: Path,
) -> None:
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(sweep_data(duration=2.0, samples=2)))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "vservo.cli", "sweep", str(cfg), "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "0", "--no-plot"], stderr=subprocess.PIPE, text=True
    )
    index_path = out / "index.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if index_path.is_file() and len(index_path.read_text().splitlines()) >= 1:
            break
        time.sleep(0.01)
    time.sleep(0.05)  # inside the next run
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "rerun the same command to resume" in stderr
    assert "Traceback" not in stderr
    rows = read_index(index_path)
    assert all(r["message"] != "interrupted" for r in rows.values())
    assert 0 < len(rows) < 8
    resumed = run_sweep(load_sweep(cfg), out, workers=0, plot=False)
    assert resumed.skipped + resumed.ran == 8
    assert sorted(read_index(index_path)) == [f"{i:06d}" for i in range(8)]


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
