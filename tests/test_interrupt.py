"""Ctrl-C during ``vservo run`` leaves a loadable partial result with stop reason
"interrupted" (ideal and sampled-data runners), and exit status 1; during ``vservo sweep`` on
local Dask workers it prints one line, exits 130 and the same command resumes."""

from __future__ import annotations

import copy
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from vservo.simulation.results import Result

ROOT = Path(__file__).resolve().parent.parent
BASE = yaml.safe_load((ROOT / "configs" / "paper_3r.yaml").read_text())


def vservo_script() -> str:
    candidate = Path(sys.executable).parent / "vservo"
    if candidate.is_file() and os.access(candidate, os.X_OK):
        return str(candidate)
    found = shutil.which("vservo")
    assert found, "the vservo console script is not installed"
    return found


@pytest.mark.parametrize("sampled", [False, True], ids=["ideal", "sampled"])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_saves_a_partial_result(tmp_path: Path, sampled: bool, signum) -> None:
    """Ctrl-C, and SIGTERM as ``timeout``, SLURM and ``docker stop`` send it."""
    data = copy.deepcopy(BASE)
    data["simulation"]["duration"] = 300.0
    if sampled:
        data["sensing"] = {"frame_rate": 250.0, "pixel_noise": 0.2}
        data["simulation"]["controller_rate"] = 1000.0
        data["kinematic_loop"]["params"].update(a_perp0=[15.1, 15.1, 0.0, 0.0])
    config = tmp_path / "long.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [vservo_script(), "run", str(config), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the first progress line: the run has started
            line = proc.stderr.readline()
            if not line or "t = " in line:
                break
        time.sleep(1.0)
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr, stderr
    result = Result.load(out)
    assert result.stop_reason == "interrupted"
    assert 0.0 < result.t[-1] < 300.0
    assert "interrupted" in stdout


def test_ctrl_c_on_a_sweep_on_dask_workers_prints_one_line_and_resumes(tmp_path: Path) -> None:
    """Ctrl-C on a terminal signals the whole foreground process group: the coordinator and
    every Dask nanny and worker process (here: SIGINT to the group, as the terminal sends)."""
    sweep = {
        "name": "interrupted",
        "base": "paper_3r.yaml",
        "overrides": {"simulation": {"duration": 1.0, "integrator": "rk4", "dt": 0.001}},
        "parameters": {
            "pixel_noise": {"values": [0.0, 0.5, 1.0, 1.5], "set": "sensing.pixel_noise"}
        },
        "variants": {"nominal": {}},
    }
    config = tmp_path / "sweep.yaml"
    config.write_text(yaml.safe_dump(sweep, sort_keys=False))
    out = tmp_path / "out"
    command = [vservo_script(), "sweep", str(config), "--out", str(out), "--workers", "2"]
    command += ["--quiet", "--no-plot"]
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    index = out / "index.jsonl"
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:  # the first run finished
            if index.is_file() and index.read_text().count("\n") >= 1:
                break
            time.sleep(0.05)
        done = index.read_text().count("\n")
        assert 0 < done < 4, "the sweep must be interrupted while runs are in flight"
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert stderr == f"vservo sweep: interrupted; rerun the same command to resume ({out})\n"
    assert stdout == ""
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert resumed.returncode == 0, resumed.stderr
    assert resumed.stderr == ""
    rows = index.read_text().splitlines()
    assert len(rows) == 4 and len({yaml.safe_load(row)["run_id"] for row in rows}) == 4
