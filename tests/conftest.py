"""Test-session set-up: the browser the viz tests drive, and the shipped arms.

The browser tests (``tests/test_viz_*.py``) need Debian's ``chromium`` (never Playwright's
own download). So that the README's test command works on a fresh Debian machine, a session
that runs them installs it when it is missing and this process may (root, ``apt-get``
present), as ``.ci/run`` does. Anywhere else a missing browser still FAILS those tests with
the command to run — they never skip.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from vservo.model.robot import Robot

CHROMIUM = "/usr/bin/chromium"


def _install_chromium() -> None:
    sys.stderr.write("conftest: installing Debian's chromium for the browser tests...\n")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for cmd in (["apt-get", "update", "-qq"], ["apt-get", "install", "-y", "-qq", "chromium"]):
        if subprocess.run(cmd, env=env, check=False, capture_output=True).returncode != 0:
            sys.stderr.write(f"conftest: `{' '.join(cmd)}` failed; the browser tests will fail\n")
            return


def pytest_collection_finish(session) -> None:
    wants_browser = any("test_viz_" in item.nodeid for item in session.items)
    can_install = hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get")
    if wants_browser and not os.path.exists(CHROMIUM) and can_install:
        _install_chromium()


@pytest.fixture(scope="session")
def robots() -> dict[str, Robot]:
    """The UR5, the Panda (fingers locked) and the paper 3R, loaded once (robots are
    immutable)."""
    return {
        "ur5": Robot.load("ur5"),
        "panda": Robot.load(
            "panda",
            target_frame="panda_hand",
            locked_joints=["panda_finger_joint1", "panda_finger_joint2"],
        ),
        "paper_3r": Robot.load("paper_3r"),
    }
