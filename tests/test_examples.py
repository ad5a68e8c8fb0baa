"""The shipped examples run (subprocesses, short horizons)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
VSERVO = shutil.which("vservo") or str(Path(sys.executable).with_name("vservo"))


def _run(cmd: list[str], **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        cmd,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=ROOT,
        env={**os.environ, **env},
    )


def test_custom_controller_example_checks_registers_and_runs():
    proc = _run([sys.executable, str(EXAMPLES / "custom_controller.py"), "--duration", "6"])
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "check_controller: 10 checks passed" in out
    assert "custom_controller: IntegralPDGravity, 6 s simulated" in out
    assert "stopped early: no" in out
    exy = float(re.search(r"RMS \|e_xy\| over the last 2 s: ([\d.]+) px", out).group(1))
    ea = float(re.search(r"RMS \|e_a\|  over the last 2 s: ([\d.]+) px", out).group(1))
    assert exy <= 1.5 and ea <= 0.6  # t ∈ [4, 6] s: ≈ 0.75 px and 0.32 px


def test_custom_controller_runs_from_the_cli_by_module_reference(tmp_path):
    """What the YAML's comment promises: ``type: custom_controller:IntegralPDGravity``."""
    data = yaml.safe_load((EXAMPLES / "custom_controller.yaml").read_text())
    data["dynamic_loop"]["type"] = "custom_controller:IntegralPDGravity"
    data["simulation"]["duration"] = 0.2
    config = tmp_path / "custom.yaml"
    config.write_text(yaml.safe_dump(data))
    proc = _run(
        [VSERVO, "run", str(config), "--out", str(tmp_path / "out"), "--quiet"],
        PYTHONPATH=str(EXAMPLES),
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out").is_dir()


def test_script_scene_example_builds_a_scene_from_the_public_helpers():
    proc = _run([sys.executable, str(EXAMPLES / "script_scene.py")])
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "initial features: [0.0, 0.0, 220.68]" in out  # the camera looks at the target
    assert "stopped early: no" in out
    exy = float(re.search(r"RMS \|e_xy\| over the last 2 s: ([\d.]+) px", out).group(1))
    ea = float(re.search(r"RMS \|e_a\|  over the last 2 s: ([\d.]+) px", out).group(1))
    assert exy <= 1.0 and ea <= 0.5  # t ∈ [10, 12] s
