"""Output folders (vservo.experiments.output): never shared, never escaped, claimed before any
work."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.output import LOCK_FILE, claim_folder, safe_name
from vservo.simulation.results import Result


@pytest.mark.parametrize(
    ("name", "safe"),
    [
        ("paper_3r", "paper_3r"),
        ("../../x", "x"),
        ("/etc/passwd", "etc_passwd"),
        (".", "run"),
        ("..", "run"),
        (".hidden", "hidden"),
        ("a b/c", "a_b_c"),
        ("x" * 500, "x" * 80),
    ],
)
def test_safe_name(name, safe):
    assert safe_name(name) == safe
    assert "/" not in safe_name(name) and safe_name(name) not in (".", "..")


def test_default_folders_never_collide(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with claim_folder(None, "../../escape") as a, claim_folder(None, "../../escape") as b:
        assert a != b
        assert a.parent == b.parent == Path("runs")  # inside runs/, whatever the name
    assert not (tmp_path.parent / "escape").exists()


def test_a_claimed_folder_refuses_a_second_claimant(tmp_path: Path):
    out = tmp_path / "out"
    with claim_folder(out, "x"):
        assert (out / LOCK_FILE).read_text().strip() == str(os.getpid())
        with pytest.raises(ConfigError, match=f"process {os.getpid()} is writing into"):
            with claim_folder(out, "x", force=True):
                pass
    assert not (out / LOCK_FILE).exists()  # released


def test_a_lock_left_by_a_killed_process_is_taken_over(tmp_path: Path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_FILE).write_text(f"{dead.pid}\n")
    with claim_folder(out, "x") as folder:
        assert folder == out


def test_unusable_outputs_are_refused_before_any_work(tmp_path: Path):
    afile = tmp_path / "file"
    afile.write_text("x")
    with pytest.raises(ConfigError, match="exists and is not a folder"):
        with claim_folder(afile, "x"):
            pass
    with pytest.raises(ConfigError, match="a parent is a file"):
        with claim_folder(afile / "sub", "x"):
            pass
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "mine.txt").write_text("user data")
    with pytest.raises(ConfigError, match="not empty"):
        with claim_folder(tmp_path / "full", "x"):
            pass
    assert (tmp_path / "full" / "mine.txt").read_text() == "user data"


# ------------------------------------------------------------------ real processes
def _script() -> str:
    return str(Path(sys.executable).parent / "vservo")


def _config(folder: Path, duration: float) -> Path:
    data, _ = load_yaml("paper_3r.yaml")
    data.pop("name")  # folders are then named after the file
    data["simulation"]["duration"] = duration
    path = folder / "c.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _start(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [_script(), "run", *args, "--quiet"],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_two_runs_on_one_out_one_refused_nothing_mixed(tmp_path: Path):
    config = _config(tmp_path, 3.0)
    out = tmp_path / "shared-out"
    procs = [_start(str(config), "--out", str(out), cwd=tmp_path) for _ in range(2)]
    results = [(p.wait(timeout=120), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    refused = next(err for code, err in results if code == 2)
    assert "is writing into this folder" in refused or "not empty" in refused
    Result.load(out)  # one complete, consistent result
    assert not (out / LOCK_FILE).exists()


def test_two_runs_started_together_without_out_get_their_own_folders(tmp_path: Path):
    config = _config(tmp_path, 0.5)
    procs = [_start(str(config), cwd=tmp_path) for _ in range(3)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0, 0]
    folders = sorted((tmp_path / "runs").iterdir())
    assert len(folders) == 3
    for folder in folders:
        assert folder.name.startswith("c-")  # named after the config file (no name: key)
        Result.load(folder)


def test_an_output_under_a_file_fails_before_the_simulation(tmp_path: Path):
    config = _config(tmp_path, 600.0)  # ≈ 30 s of simulation if it ran
    (tmp_path / "afile").write_text("x")
    start = time.monotonic()
    proc = _start(str(config), "--out", str(tmp_path / "afile" / "out"), cwd=tmp_path)
    assert proc.wait(timeout=60) == 2
    assert time.monotonic() - start < 15.0
    assert "a parent is a file" in proc.stderr.read()


def test_a_forced_claim_removes_what_a_killed_writer_left_and_nothing_else(tmp_path: Path):
    from vservo.files import _temporary_name

    out = tmp_path / "out"
    out.mkdir()
    left = out / _temporary_name("result.npz")  # as a save killed mid-write leaves it
    left.write_bytes(b"PK\x03\x04half")
    (out / "notes.tmp").write_text("a user's file")
    with claim_folder(out, "x", force=True):
        assert not left.exists()
    assert (out / "notes.tmp").read_text() == "a user's file"
