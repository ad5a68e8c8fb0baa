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

import numpy as np
import pytest

from vservo.experiments.config import _parse_text, load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.experiments.starter import arm_chain, arm_status, starter_config
from vservo.model.robot import Robot, RobotError

ARMS = ["ur5", "ur10", "panda", "xarm7", "z1", "talos_arm", "paper_3r", "so101", "a1"]
BUDGET = 30_000  # evaluations for the 20 s of a starter (so101 took 452,804 with K_D >= 0.5)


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
    assert s["rhs_evaluations"] <= BUDGET


def test_grippers_and_free_flyers_are_locked_continuous_joints_refused():
    text = starter_config("panda")
    assert "locked_joints:                 # held at 0 (or lock_configuration)\n" in text
    assert "\n    - panda_finger_joint1\n    - panda_finger_joint2\n  q0:" in text
    with pytest.raises(RobotError, match="three image features need at least 3"):
        starter_config("double_pendulum")


def test_every_continuous_joint_is_named_with_both_ways_out():
    with pytest.raises(RobotError) as caught:
        starter_config("bravo7_no_ee")
    text = str(caught.value)
    for joint in ("'joint1'", "'joint4'", "'joint6'"):
        assert joint in text
    assert 'type="revolute"' in text and "<limit" in text
    assert "robot.locked_joints: [joint1, joint4, joint6]" in text


@pytest.mark.parametrize(
    ("name", "frame", "not_frame"),
    [("baxter", "left_gripper", "sonar_ring"), ("a1", "FL_foot", "imu_link")],
)
def test_the_target_is_an_end_effector_never_a_sensor_frame(name, frame, not_frame):
    chain = arm_chain(name)
    assert chain.frame == frame and frame != not_frame
    text = starter_config(name)
    assert f"  target_frame: {frame} " in text
    others = [f for f, _ in chain.candidates if f != frame]
    assert others and all(f in text for f in others[:3])  # the candidates, in the comments
    robot = Robot.load(name, frame, locked_joints=chain.locked)
    assert robot.n == len(chain.joints) >= 3  # everything off the chain is locked


@pytest.mark.parametrize("name", ["solo8", "quadruped"])
def test_two_joint_legs_are_refused_not_started_singular(name):
    with pytest.raises(RobotError, match="has 2 movable joint"):
        starter_config(name)


def test_ur3_is_not_silently_a_ur5():
    with pytest.raises(RobotError, match=r"UR5Loader.*'ur3_limited'"):
        starter_config("ur3")
    assert "ur3_limited" in starter_config("ur3_limited")


def test_an_ambiguous_base_gives_a_full_starter_that_says_why(tmp_path: Path):
    """The Bravo with joints 1, 4, 6 made revolute (what its refusal asks for): its rpy of
    3.141592654 leaves columns 2e-10 of the largest, which no rank test can decide."""
    urdf = tmp_path / "bravo.urdf"
    urdf.write_text(_bravo_revolute())
    text = starter_config(str(urdf))
    assert "regressor: full                # not base: its rank decision is ambiguous" in text
    robot = Robot.load(str(urdf), arm_chain(str(urdf)).frame)
    q0 = np.array(load_yaml_text(text)["robot"]["q0"])
    g = robot.gravity(q0)
    assert np.all(np.abs(g) <= 0.8 * robot.model.effortLimit)  # was 12-15 N m on joint2 (9)
    summary = experiment_from_dict(load_yaml_text(text), str(urdf)).run().summary
    assert summary["converged"] and summary["over_effort_limit"] == {}


def _bravo_revolute() -> str:
    import re

    import example_robot_data as erd

    path = erd.ROBOTS["bravo7_no_ee"](verbose=False).df_path
    text = Path(path).read_text()
    return re.sub(
        r'(<joint name="joint[146]") type="continuous">',
        r'\1 type="revolute"><limit lower="-3.14159" upper="3.14159" effort="9" velocity="1"/>',
        text,
    )


def load_yaml_text(text: str) -> dict:
    return _parse_text(text, "<starter>")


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
    assert arm_status("ur5") == (True, "6 joints to tool0")
    ok, detail = arm_status("panda")
    assert ok and "locking 2: panda_finger_joint1, panda_finger_joint2" in detail
    ok, detail = arm_status("kinova")
    assert not ok and "are continuous" in detail and "j2s6s200_joint_6" in detail
    ok, detail = arm_status("double_pendulum")
    assert not ok and "at least 3" in detail
    ok, detail = arm_status("ur3")
    assert not ok and detail.startswith("example-robot-data") and "ur3_limited" in detail


def test_run_refuses_a_config_naming_ur3(tmp_path: Path):
    script = Path(sys.executable).parent / "vservo"
    out = tmp_path / "arm.yaml"
    made = subprocess.run(
        [str(script), "init", "ur3_limited", "--out", str(out)], capture_output=True, text=True,
        check=False,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    out.write_text(out.read_text().replace("source: ur3_limited", "source: ur3"))
    proc = subprocess.run(
        [str(script), "run", str(out)], capture_output=True, text=True,
        cwd=tmp_path, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "robot.source" in proc.stderr and "UR5Loader" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_init_says_when_its_starter_does_not_run(tmp_path: Path):
    """TIAGo's starter stops (step size underflow at 0.32 s): init writes it for editing,
    but exits 1 and says why instead of presenting it as a working starter."""
    script = Path(sys.executable).parent / "vservo"
    out = tmp_path / "tiago.yaml"
    proc = subprocess.run(
        [str(script), "init", "tiago_no_hand", "--out", str(out)], capture_output=True,
        text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 1 and out.is_file()
    assert "does not run as written: the starter stops: step size underflow" in proc.stderr
    assert "its first run converges" not in proc.stdout


def test_the_gains_follow_the_arms_inertia():
    """The SO-101 (M_ii from 4e-5 to 0.02 kg m²): the old K_D >= 0.5 floor and gamma_d = 0.5
    made its σ and adaptation loops run at 12,505 and 418 1/s (452,804 evaluations for 20 s);
    the UR5 keeps M_ii / 0.05 s and 0.5 (its loops at 48 and 33 1/s)."""
    import pinocchio as pin

    from vservo.experiments import starter
    from vservo.model.dynamic_regressors import BaseParameters

    for name, scaled in (("so101", True), ("ur5", False)):
        chain = arm_chain(name)
        robot = Robot.load(name, chain.frame, locked_joints=chain.locked)
        q0 = np.array(load_yaml_text(starter_config(name))["robot"]["q0"])
        M = pin.crba(robot.model, robot.new_data(), q0)
        M = np.triu(M) + np.triu(M, 1).T
        K, rate = starter.damping_gains(M)
        assert rate == pytest.approx(np.linalg.eigvals(np.linalg.solve(M, np.diag(K))).real.max())
        assert rate <= starter.DAMPING_RATE_MAX * (1 + 1e-12)
        ratio = K / np.minimum(np.diag(M) / starter.DAMPING_TIME, starter.K_D_MAX)
        np.testing.assert_allclose(ratio, ratio[0])  # one scale for all joints
        assert (ratio[0] < 1) == scaled
        zero = np.zeros(robot.n)
        Y_g = BaseParameters(robot).regressor(q0, zero, zero, zero)
        gamma, omega = starter.adaptation_gain(M, Y_g)
        w2 = np.linalg.eigvals(np.linalg.solve(M, gamma * Y_g @ Y_g.T)).real.max()
        assert np.sqrt(w2) == pytest.approx(omega) and omega <= starter.ADAPTATION_RATE_MAX + 1e-9
        assert (gamma < starter.GAMMA_D) == scaled
