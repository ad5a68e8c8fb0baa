"""Tests of running a sweep (vservo.experiments.sweep.execution, .storage, .summary):
reproducibility
across workers, resume after a kill, failures, the summary."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from sweep_helpers import sweep_data

from vservo.experiments.cluster import local_cluster
from vservo.experiments.config import ConfigError
from vservo.experiments.sweep import load_sweep, read_index, run_sweep

TESTS = Path(__file__).parent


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
    from vservo.experiments.output import lock_folder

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


def test_rows_and_run_files_of_no_run_of_this_sweep_are_not_counted(tmp_path: Path) -> None:
    """A foreign index row or run file (another sweep's, or edited) never counts as finished:
    before, "finished 5/4"."""
    sw = load_sweep(sweep_data(), "<t>")  # 4 runs
    out = tmp_path / "out"
    run_sweep(sw, out, workers=0, plot=False)
    row = json.loads((out / "index.jsonl").read_text().splitlines()[0])
    foreign = [
        {**row, "run_id": "000099", "index": 99},  # beyond the sweep
        {**row, "run_id": "000001", "index": 1, "variant": "not a variant"},
        {**row, "run_id": "run-x", "index": 2},
    ]
    with open(out / "index.jsonl", "a") as fh:
        fh.writelines(json.dumps(r) + "\n" for r in foreign)
    record = json.loads((out / "runs" / "000000.json").read_text())
    (out / "runs" / "000042.json").write_text(json.dumps({**record, "run_id": "000042"}))
    again = run_sweep(sw, out, workers=0, plot=False)
    assert (again.skipped, again.ran) == (4, 0)
    assert again.summary["finished"] == again.summary["runs"] == 4
    assert sorted(read_index(out / "index.jsonl", sw)) == [f"{i:06d}" for i in range(4)]
    assert json.loads((out / "summary.json").read_text())["finished"] == 4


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


@pytest.mark.parametrize(("variants", "code"), [(["broken"], 1), (["broken", "fine"], 0)])
def test_a_sweep_whose_every_run_failed_exits_1(tmp_path: Path, variants, code, capsys) -> None:
    from vservo.cli import main

    data = sweep_data()
    all_variants = {"broken": {"kinematic_loop": {"params": {"K_k": -1.0}}}, "fine": {}}
    data["variants"] = {v: all_variants[v] for v in variants}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data))
    argv = ["sweep", str(path), "--workers", "0", "--out", str(tmp_path / "o"), "--no-plot"]
    assert main(argv) == code
    captured = capsys.readouterr()
    n_points = load_sweep(data, "<t>").n_points()
    assert f"broken: {n_points} runs, success 0 %, {n_points} failed" in captured.out
    assert ("every run failed" in captured.err) == (code == 1)
