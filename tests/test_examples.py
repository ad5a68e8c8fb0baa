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
    ea = float(re.search(r"RMS \|e_a\|  over the last 2 s: ([\d.]+) px²$", out, re.M).group(1))
    assert exy <= 1.5 and ea <= 0.6  # t ∈ [4, 6] s: ≈ 0.75 px and 0.32 px²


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


def _socket_example():
    import importlib.util

    spec = importlib.util.spec_from_file_location("socket_robot", EXAMPLES / "socket_robot.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_socket_example_drives_a_robot_process_with_the_simulators_controller():
    """The robot in a child process over the Unix socket gives exactly the in-process
    trajectory, and that is the simulator's sampled run (which integrates the plant
    adaptively) to 1e-8."""
    import dataclasses

    import numpy as np

    from vservo import load_experiment

    example = _socket_example()
    config = "paper_3r_camera_250hz.yaml"
    remote = example.run(config, 0.4, realtime=False, in_process=False, tick_timeout=5.0)
    local = example.run(config, 0.4, realtime=False, in_process=True)
    assert remote["q"].shape == (400, 3)
    np.testing.assert_array_equal(remote["q"], local["q"])
    exp = dataclasses.replace(load_experiment(config), duration=0.4, record_dt=0.001)
    simulated = exp.run()
    np.testing.assert_allclose(remote["q"], simulated["q"][:400], rtol=0, atol=1e-8)
    assert remote["p99_us"] > 0

    script = [sys.executable, str(EXAMPLES / "socket_robot.py")]
    proc = _run([*script, "--duration", "0.2", "--tick-timeout", "5"])
    assert proc.returncode == 0, proc.stderr
    assert "0.200 s at 1000 Hz (robot in another process, Unix socket)" in proc.stdout
    assert re.search(r"round trip per tick: p50 \d+ µs, p99 \d+ µs", proc.stdout)


def test_the_readme_discrete_twin_of_the_example_passes_the_checks_and_runs(monkeypatch):
    """The README's discrete-time snippet, on the example's class, checked and run at 1 kHz."""
    from vservo import ExperimentSpec
    from vservo.testing import check_controller

    monkeypatch.syspath_prepend(str(EXAMPLES))
    import custom_controller

    readme = (ROOT / "README.md").read_text()
    block = readme.split("**Discrete-time laws.**", 1)[1].split("```python\n", 1)[1]
    namespace = {"IntegralPDGravity": custom_controller.IntegralPDGravity}
    exec(block.split("```", 1)[0], namespace)  # the README's own code
    cls = namespace["DiscreteIntegralPDGravity"]
    check_controller(cls, params={"K_D": [5.0, 5.0, 0.5], "K_I": 1.0})
    spec = ExperimentSpec.load(EXAMPLES / "custom_controller.yaml").set(
        {"simulation.duration": 0.5, "simulation.controller_rate": 1000.0}
    )
    runs = {}
    for name, dyn in (("continuous", custom_controller.IntegralPDGravity), ("discrete", cls)):
        exp = spec.build()
        exp.dynamic = dyn(K_D=[5.0, 5.0, 0.5], K_I=1.0)
        runs[name] = exp.run()
    assert runs["discrete"].stop_reason is None
    for key in ("q", "sigma_integral"):
        assert (runs["discrete"][key] == runs["continuous"][key]).all(), key
