"""``vservo list``: the installed console script prints what a config can name."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = shutil.which("vservo") or str(Path(sys.executable).with_name("vservo"))


def vservo(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([SCRIPT, *args], capture_output=True, text=True, timeout=120, check=False)


@pytest.fixture(scope="module")
def listing() -> str:
    proc = vservo("list")
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_lists_every_builtin_controller_with_class_description_and_params(listing):
    assert "kinematic controllers (kinematic_loop.type)" in listing
    assert "dynamic controllers (dynamic_loop.type)" in listing
    for name, cls in [
        ("indirect_adaptive_ibvs", "vservo.controllers.indirect_ibvs:IndirectAdaptiveIBVS"),
        ("slotine_li", "vservo.controllers.slotine_li:SlotineLiAdaptive"),
        ("sliding_mode", "vservo.controllers.sliding_mode:SlidingMode"),
        ("vs_relay", "vservo.controllers.vs_relay:VSRelayAdaptive"),
        ("computed_torque", "vservo.controllers.computed_torque:ComputedTorque"),
        ("pd_gravity", "vservo.controllers.pd_gravity:PDGravity"),
        ("velocity_servo", "vservo.controllers.velocity_servo:VelocityServo"),
    ]:
        assert any(line.split()[:2] == [name, cls] for line in listing.splitlines()), name
    # one-line description (first docstring line) and parameters with defaults
    assert "Slotine-Li adaptive torque control in cascade with a kinematic loop." in listing
    assert "params: a_d0=<required>, regressor='base', K_D=2.0, gamma_d=1.0" in listing
    assert "params: time_constant=0.0, tau_min=0.01" in listing


def test_lists_parameterizations_robots_and_configs(listing):
    for name in ("camera_only", "camera_geometry", "paper_3r", "full", "base"):
        assert f"\n  {name} " in listing
    assert "robots (robot.source; or a URDF path)" in listing
    assert "paper_3r" in listing and "ur5" in listing and "panda" in listing
    for config in ("paper_3r.yaml", "ur5_camera_only.yaml", "panda_camera_only.yaml"):
        assert re.search(rf"\n  {re.escape(config)} +run ", listing), config


def test_one_section_and_json():
    proc = vservo("list", "robots")
    assert proc.returncode == 0
    assert proc.stdout.startswith("robots") and "controllers" not in proc.stdout
    proc = vservo("list", "controllers", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    dynamic = {c["name"]: c for c in data["controllers"]["dynamic"]}
    assert dynamic["computed_torque"]["params"] == {"K_v": 10.0}
    assert dynamic["sliding_mode"]["loop"] == "dynamic"


def test_unknown_section_is_a_usage_error():
    proc = vservo("list", "widgets")
    assert proc.returncode == 2
    assert "invalid choice" in proc.stderr


def test_a_reader_that_stops_early_gets_no_traceback() -> None:
    """``vservo list | head -1``: the pipe closes while vservo still writes."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(sys.executable).parent / "vservo"
    proc = subprocess.Popen(
        [str(script), "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0
    )
    proc.stdout.close()  # gone before vservo writes (its imports take ~0.5 s), like `head -0`
    stderr = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in stderr and "BrokenPipe" not in stderr, stderr
    assert proc.returncode == 0


def test_check_shows_progress_reads_its_cache_and_keeps_reasons_whole(tmp_path):
    """``list robots --check`` reads example-robot-data's answers from the per-version cache
    (it took 129-153 s every time), shows progress on stderr, and prints reasons uncut."""
    import os

    from vservo.model.robot import available_robots
    from vservo.reports.catalog import check_cache_path

    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path)}
    code = "from vservo.reports.catalog import check_cache_path; print(check_cache_path())"
    path = Path(
        subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        ).stdout.strip()
    )
    assert path.parent == tmp_path / "vservo" and "erd-" in path.name
    assert check_cache_path().name == path.name  # one key per installed versions
    long = "a reason of 300 characters " + "x" * 273
    cached = [
        {"name": name, "usable": False, "detail": long}
        for name in available_robots()["example-robot-data"]
    ]
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(cached))
    proc = subprocess.run(
        [SCRIPT, "list", "robots", "--check"], env=env, capture_output=True, text=True,
        timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "checking 1/1: paper_3r" in proc.stderr  # only the shipped robot is run
    assert re.search(r"usable paper_3r +3 joints to ", proc.stdout)
    assert f"ur5{' ' * 25} {long}\n" in proc.stdout  # whole, from the cache
    assert f"1 of {len(cached) + 1} usable" in proc.stdout


def test_check_writes_its_cache_atomically(tmp_path, monkeypatch):
    from vservo.reports import catalog

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(
        catalog, "available_robots", lambda: {"shipped": [], "example-robot-data": ["a", "b"]}
    )
    calls: list[str] = []

    def status(name: str) -> tuple[bool, str]:
        calls.append(name)
        return name == "a", f"status of {name}"

    monkeypatch.setattr("vservo.experiments.starter.arm_status", status)
    seen: list[tuple[int, int, str]] = []
    first = catalog.check_robots(lambda *p: seen.append(p))
    assert seen == [(1, 2, "a"), (2, 2, "b")] and calls == ["a", "b"]
    assert [r["usable"] for r in first] == [True, False]
    assert [p.name for p in (tmp_path / "vservo").iterdir()] == [catalog.check_cache_path().name]
    assert catalog.check_robots() == first and calls == ["a", "b"]  # read, not checked again
