"""vservo.experiments.stability: RK4's step limit for the σ dynamics, a warning before, a hint
after."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from vservo import load_experiment
from vservo.experiments.config import _parse_text
from vservo.experiments.experiment import experiment_from_dict
from vservo.experiments.stability import (
    RK4_REAL_AXIS,
    fastest_mode,
    rk4_hint,
    rk4_limit,
    stiffness_hint,
)
from vservo.experiments.starter import starter_config
from vservo.simulation.integrators import make_integrator


def test_the_limit_is_the_largest_eigenvalue_of_m_inverse_k_d():
    exp = load_experiment("panda_camera_only.yaml")
    lam, h = rk4_limit(exp)
    import pinocchio as pin

    M = pin.crba(exp.nominal.model, exp.nominal.new_data(), exp.q0)
    M = np.triu(M) + np.triu(M, 1).T
    K = np.diag([10.0, 10, 10, 10, 2, 2, 1])
    assert lam == pytest.approx(np.linalg.eigvals(np.linalg.solve(M, K)).real.max(), rel=1e-9)
    assert h == pytest.approx(RK4_REAL_AXIS / lam)
    assert rk4_hint(exp) is None  # adaptive integrator: no hint
    exp.integrator = make_integrator("rk4", dt=1e-3)
    assert rk4_hint(exp) is None  # 1 ms is within the Panda's limit (≈ 16 ms)


def test_a_light_wrist_at_1_ms_is_named_as_the_cause(tmp_path: Path):
    """xArm7 with a uniform K_D = 10 (copied from the UR5): the wrist's σ mode needs a step
    below ≈ 39 µs, and at 1 ms the run blows up in 3.5 ms — reported as RK4 instability."""
    data = _parse_text(starter_config("xarm7"), "<xarm7>")
    data["dynamic_loop"]["params"]["K_D"] = 10.0
    data["simulation"].update(duration=0.2, integrator="rk4", dt=1e-3)
    exp = experiment_from_dict(data, "<xarm7>")
    assert rk4_limit(exp)[1] < 1e-4
    config = tmp_path / "xarm7.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False))
    script = Path(sys.executable).parent / "vservo"
    proc = subprocess.run(
        [str(script), "run", str(config), "--out", str(tmp_path / "out")],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 1
    assert proc.stderr.startswith("vservo: warning: RK4 at dt = 1 ms is unstable")
    assert "likely cause" in proc.stdout and "integrator: adaptive" in proc.stdout


def test_an_adaptive_run_that_crawls_names_the_mode_and_its_joint(tmp_path: Path):
    """The same xArm7 with the adaptive integrator does not blow up: it crawls (46 µs steps).
    ``vservo run`` says so during the run, naming λ_max(M⁻¹ K_D) and the joint."""
    data = _parse_text(starter_config("xarm7"), "<xarm7>")
    data["dynamic_loop"]["params"]["K_D"] = 10.0
    data["simulation"].update(duration=0.2)
    exp = experiment_from_dict(data, "<xarm7>")
    lam, joint = fastest_mode(exp)
    assert lam == pytest.approx(rk4_limit(exp)[0])
    name = exp.nominal.joint_names[joint]
    hint = stiffness_hint(exp)
    assert f"λ_max(M(q0)^-1 K_D) = {lam:.3g} 1/s, mostly joint {name!r}" in hint
    config = tmp_path / "xarm7.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False))
    script = Path(sys.executable).parent / "vservo"
    proc = subprocess.run(
        [str(script), "run", str(config), "--out", str(tmp_path / "out"), "--quiet"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "vservo: warning: the adaptive step size has collapsed" in proc.stderr
    assert hint in proc.stderr and proc.stderr.count("collapsed") == 1
