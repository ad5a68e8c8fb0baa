"""vservo.model.erd_loaders: example-robot-data names that would not give the robot named."""

from __future__ import annotations

import example_robot_data as erd
import pinocchio as pin
import pytest

from vservo.model.erd_loaders import loader_problem


@pytest.mark.skipif(
    erd.ROBOTS.get("ur3") is not erd.ROBOTS.get("ur5"),
    reason="this example-robot-data loads 'ur3' with its own loader",
)
def test_a_loader_serving_another_robot_is_named():
    text = loader_problem("ur3")  # example-robot-data 5.0.0: ROBOTS["ur3"] is UR5Loader
    assert "loads 'ur3' with its UR5Loader (ur5_robot.urdf)" in text
    assert "'ur3_limited'" in text and "'ur5' if you meant it" in text
    for name in ("ur5", "ur3_limited", "panda", "panda_collision", "paper_3r", "arm.urdf"):
        assert loader_problem(name) is None, name


@pytest.mark.skipif(pin.WITH_SDFORMAT, reason="this Pinocchio reads SDF models")
def test_an_sdf_model_without_sdformat_says_so_not_an_old_pinocchio():
    text = loader_problem("cassie")
    assert "built without SDFormat" in text and pin.__version__ in text
    assert "'requires pinocchio >= 3.0.0'" in text  # quoted as example-robot-data's wording
