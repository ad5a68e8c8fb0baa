"""Ctrl-C during ``vservo run`` leaves a loadable partial result with stop reason
"interrupted" (ideal and sampled-data runners), and exit status 1."""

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
