"""vservo.experiments.starter / ``vservo init``: a starter experiment converges on its first run.

Every fixed-base arm the suite knows (and a URDF of one's own) gets a generated config that
is run as written (20 s, adaptive) and must converge (RMS ‖e_xy‖ ≤ 1 px and |e_a| ≤ 0.5 px²
over its last 5 s) without exceeding the Ĵ* health margin of the shipped scenes.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from importlib import resources
from pathlib import Path

import pytest

from vservo.experiments.config import _parse_text, load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.experiments.starter import starter_config
from vservo.model.robot import RobotError

ARMS = ["ur5", "ur10", "panda", "xarm7", "z1", "talos_arm", "paper_3r"]


def _run(name: str) -> dict:
    text = starter_config(name)
    return experiment_from_dict(_parse_text(text, f"<{name}>"), f"<{name}>").run().summary


@pytest.fixture(scope="module")
def summaries() -> dict[str, dict]:
    with ProcessPoolExecutor(2) as pool:
        return dict(zip(ARMS, pool.map(_run, ARMS), strict=True))


@pytest.mark.parametrize("name", ARMS)
def test_the_starter_converges_on_its_first_run(summaries, name):
    s = summaries[name]
    assert s["stop_reason"] is None
    assert s["converged"], (s["rms_exy_window"], s["rms_ea_window"])
    assert s["min_jacobian_ratio"] >= 0.05


def test_grippers_and_free_flyers_are_locked_continuous_joints_refused():
    text = starter_config("panda")
    assert "locked_joints: ['panda_finger_joint1', 'panda_finger_joint2']" in text
    with pytest.raises(RobotError, match="is continuous"):
        starter_config("kinova")
    with pytest.raises(RobotError, match="three image features need at least 3"):
        starter_config("double_pendulum")


def test_init_writes_a_config_that_loads_from_any_folder(tmp_path: Path):
    urdf = tmp_path / "arms" / "my_arm.urdf"
    urdf.parent.mkdir()
    shutil.copy(resources.files("vservo.robots") / "paper_3r.urdf", urdf)
    (tmp_path / "configs").mkdir()
    out = tmp_path / "configs" / "mine.yaml"
    script = Path(sys.executable).parent / "vservo"
    proc = subprocess.run(
        [str(script), "init", str(urdf), "--out", str(out), "--target-frame", "target"],
        capture_output=True, text=True, cwd=tmp_path, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}" in proc.stdout
    data, label = load_yaml(out)
    assert data["robot"]["source"] == "../arms/my_arm.urdf"  # relative to the file
    exp = experiment_from_dict(data, label)
    assert exp.plant.n == 3
    again = subprocess.run(
        [str(script), "init", str(urdf), "--out", str(out)], capture_output=True, text=True,
        check=False,
    )  # fmt: skip
    assert again.returncode == 2 and "exists (use --force" in again.stderr


def test_arm_status_tells_usable_arms_from_the_others():
    from vservo.experiments.starter import arm_status

    assert arm_status("ur5") == (True, "6 joints")
    ok, detail = arm_status("panda")
    assert ok and "locking panda_finger_joint1, panda_finger_joint2" in detail
    ok, detail = arm_status("kinova")
    assert not ok and "is continuous" in detail
    ok, detail = arm_status("double_pendulum")
    assert not ok and "at least 3" in detail
