"""Tests of vservo.experiments.compare: comparison files and `vservo compare` (merging is in
test_spec.py)."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import pytest
import yaml
from sweep_helpers import tiny_base

from vservo.cli import main
from vservo.experiments.compare import load_comparison, run_comparison
from vservo.experiments.config import ConfigError

TESTS = Path(__file__).parent


# ----------------------------------------------------------------------------- files
def write(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_base_relative_to_the_file_or_shipped(tmp_path: Path) -> None:
    shipped = load_comparison({"base": "paper_3r.yaml", "variants": {"a": {}}}, "<t>")
    assert shipped.variants["a"].robot.source == "paper_3r"
    local = dict(shipped.base.to_dict(), name="mine")
    local["simulation"] = dict(local["simulation"], duration=1.0)
    sub = tmp_path / "sub"
    sub.mkdir()
    write(sub / "base.yaml", local)
    comp_file = write(tmp_path / "c.yaml", {"base": "sub/base.yaml", "variants": {"v": {}}})
    comp = load_comparison(comp_file)
    assert comp.base_label == str(sub / "base.yaml")
    assert comp.variants["v"].simulation.duration == 1.0
    assert comp.variants["v"].name == "v"


def test_variants_must_share_the_time_grid() -> None:
    data = {"base": "paper_3r.yaml", "variants": {"a": {"simulation": {"duration": 3.0}}}}
    with pytest.raises(ConfigError, match=r"variants\.a\.simulation\.duration: every variant"):
        load_comparison(data, "<t>")


def test_changes_are_set_in_every_variant_and_win_over_the_file() -> None:
    data = {
        "base": "paper_3r.yaml",
        "variants": {"a": {}, "b": {"kinematic_loop": {"params": {"K_o": 7.0}}}},
    }
    changes = {"simulation.duration": 0.5, "kinematic_loop.params.K_o": 3.0}
    comp = load_comparison(data, "<t>", changes=changes)
    assert comp.grid["duration"] == 0.5  # the grid follows the change
    for spec in comp.variants.values():
        assert spec.simulation.duration == 0.5
        assert spec.kinematic_loop.params["K_o"] == 3.0
    with pytest.raises(ConfigError, match=r"--set: .*simulation\.durration: unknown key"):
        load_comparison(data, "<t>", changes={"simulation.durration": 1.0})


def test_compare_set_on_the_command_line(tmp_path: Path, capsys) -> None:
    code = main(["compare", str(tiny_comparison(tmp_path)), "--out", str(tmp_path / "o"),
                 "--set", "simulation.durration=1", "--quiet"])  # fmt: skip
    assert code == 2
    assert "Did you mean 'duration'?" in capsys.readouterr().err


def test_unknown_top_level_key_is_an_error() -> None:
    with pytest.raises(ConfigError, match="unknown key"):
        load_comparison({"base": "paper_3r.yaml", "variants": {"a": {}}, "varients": 1}, "<t>")


# ----------------------------------------------------------------------------- running
def tiny_comparison(tmp_path: Path) -> Path:
    return write(
        tmp_path / "cmp.yaml",
        {
            "name": "tiny",
            "base": "paper_3r.yaml",
            "overrides": tiny_base(0.3),
            "variants": {
                "paper": {},
                "computed torque": {"dynamic_loop": {"type": "computed_torque"}},
                "bad gain": {"kinematic_loop": {"params": {"K_k": -1.0}}},
                "explodes": {"dynamic_loop": {"type": "sweep_helpers:Exploding"}},
            },
        },
    )


def test_run_comparison_records_failures_and_writes_outputs(tmp_path: Path) -> None:
    comp = load_comparison(tiny_comparison(tmp_path))
    out = tmp_path / "out"
    outcomes = {o.name: o for o in run_comparison(comp, out)}
    assert outcomes["paper"].status == "ok"
    assert outcomes["computed torque"].status == "ok"
    assert outcomes["bad gain"].status == "failed"
    assert "kinematic_loop.params.K_k" in outcomes["bad gain"].message
    assert outcomes["explodes"].status == "failed"
    assert "RuntimeError: boom at t =" in outcomes["explodes"].message
    # same time grid for every run, one result folder per successful run
    from vservo.simulation.results import Result

    ts = [Result.load(out / "runs" / n).t for n in ("paper", "computed_torque")]
    assert (ts[0] == ts[1]).all() and ts[0][-1] == pytest.approx(0.3)
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert [r["variant"] for r in rows] == list(outcomes)
    assert float(rows[0]["rms_exy_window"]) > 0
    md = (out / "comparison.md").read_text()
    assert "| paper |" in md and "boom" in md
    assert (out / "overlay.png").stat().st_size > 1000
    saved = json.loads((out / "metrics.json").read_text())
    assert saved[2]["status"] == "failed"


def test_variants_on_dask_workers_give_the_same_outcomes_in_file_order(
    tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.setenv(  # the workers import the Exploding test controller
        "PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])
    )
    monkeypatch.chdir(tmp_path)
    comp = load_comparison(tiny_comparison(tmp_path))
    lines: list[str] = []
    here = run_comparison(comp, tmp_path / "here", plot=False)
    dask = run_comparison(comp, Path("dask"), plot=False, workers=2, log=lines.append)
    assert [o.name for o in dask] == list(comp.variants)
    for a, b in zip(here, dask, strict=True):
        assert (a.status, a.message) == (b.status, b.message)
        same = [{k: v for k, v in o.metrics.items() if k != "wall_time"} for o in (a, b)]
        assert json.dumps(same[0], sort_keys=True) == json.dumps(same[1], sort_keys=True)  # NaN
    # the workers wrote each run into the (relative) output folder of this process
    assert (tmp_path / "dask" / "runs" / "paper" / "summary.json").is_file()
    assert lines[0] == "4 variants on 2 Dask worker(s)"
    assert sorted(line.split("] ", 1)[1].split(":")[0] for line in lines[1:]) == sorted(
        comp.variants
    )


def test_cli_compare(tmp_path: Path, capsys) -> None:
    path = tiny_comparison(tmp_path)
    code = main(["compare", str(path), "--out", str(tmp_path / "o"), "--no-plot", "--quiet"])
    assert code == 1  # some variants failed
    assert (tmp_path / "o" / "comparison.md").is_file()
    assert not (tmp_path / "o" / "overlay.png").exists()
    code = main(["compare", str(tmp_path / "missing.yaml")])
    assert code == 2
    assert "no such file" in capsys.readouterr().err
