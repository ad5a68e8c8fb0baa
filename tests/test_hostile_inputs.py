"""Hostile inputs through the real CLI, each in a process capped at 3 GiB and 60 s.

The corpus is ``tests/data/hostile/`` (and two files made here: too big to ship): experiment
files for ``vservo run`` and ``inspect``, sweep files (``sweep_*.yaml``) for ``vservo sweep``.
Every input must end in exit 2 with one line naming the file — never a traceback, a hang or a
runaway allocation — or, for names that try to leave ``runs/``, run normally inside it. Bad
command-line values (``--set``, ``--dt``, ``--fps``) and a SIGTERM while a config is built
end in one line too.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vservo.experiments import config
from vservo.shipped import shipped_folder

HOSTILE = Path(__file__).parent / "data" / "hostile"
MEMORY_CAP = 3 << 30
HUGE = str(9 * 10**400)  # 401 digits: no float holds it

EXPECTED = {
    "billion_laughs_description.yaml": "expands to more than 100,000 nodes",
    "billion_laughs_q0.yaml": "expands to more than 100,000 nodes",
    "deep_nesting.yaml": "nested too deeply",
    "huge_integer.yaml": "invalid value: Exceeds the limit",
    "binary.yaml": "not UTF-8 text",
    "latin1.yaml": "not UTF-8 text",
    "duration_forever.yaml": "exceeds the 2 GiB bound",
    "record_after_end.yaml": "is longer than the duration",
    "huge_q0_value.yaml": "robot.q0: expected 3 numbers",
    "python_object.yaml": "invalid YAML",
    "top_level_scalar.yaml": "the top level must be a mapping",
    "comparison_as_run.yaml": "is a comparison file",
    "alias_bytes_q0.yaml": "the document's text expands to more than 4 MiB through YAML aliases",
    "aliases_before_their_anchor_is_counted.yaml": "expands to more than 100,000 nodes",
    "huge_integer_duration.yaml": "simulation.duration: an integer of 401 digits is out of range",
    "tiny_focal.yaml": "camera.focal: each must be in [1, 1e+06] px, got [1e-300, 1e-300]",
    "tiny_beta.yaml": "target.beta: must be in [1e-09, 10000] 1/(m·px), got 1e-300",
    "tiny_dt.yaml": "simulation.dt: must be in [1e-06, 0.1] s, got 1e-12",
    "tiny_min_step.yaml": "simulation.min_step: must be in [1e-10, 0.01] s, got 1e-15",
    "fast_controller.yaml": "simulation.controller_rate: must be in [1, 100000] Hz, got 1e+09",
    "fast_camera.yaml": "sensing.frame_rate: must be in [1, 100000] Hz, got 1e+09",
}

SWEEPS = {
    "sweep_alias_bytes.yaml": "the document's text expands to more than 4 MiB through YAML",
    "sweep_uniform_nan.yaml": "parameters.noise.uniform: expected two finite numbers, got [1, nan]",
}
"""Sweep files: ``vservo sweep`` must refuse them before it writes anything."""


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def vservo(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    script = Path(sys.executable).parent / "vservo"
    return subprocess.run(
        [str(script), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=60,
        preexec_fn=_cap,
        check=False,
    )


def one_line(proc: subprocess.CompletedProcess, *expected: str) -> str:
    """The one ``vservo: error:`` line of an exit-2 process, with every ``expected`` part."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("vservo: error: "), proc.stderr[-2000:]
    assert all(part in lines[0] for part in expected), lines[0]
    assert len(lines[0]) < 600  # never echoes a huge value
    return lines[0]


def test_the_corpus_is_complete():
    shipped = {p.name for p in HOSTILE.glob("*.yaml")}
    assert set(EXPECTED) | set(SWEEPS) | {"name_escapes.yaml", "absolute_name.yaml"} == shipped


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_hostile_config_is_one_line_exit_2(tmp_path: Path, name: str):
    for command in ("run", "inspect"):
        args = (command, str(HOSTILE / name), *(("--quiet",) if command == "run" else ()))
        proc = vservo(*args, cwd=tmp_path)
        assert proc.returncode == 2, (command, proc.returncode, proc.stderr[-2000:])
        lines = proc.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("vservo: error: "), proc.stderr[-2000:]
        assert name in lines[0] and EXPECTED[name] in lines[0], lines[0]
        assert len(lines[0]) < 600  # never echoes a huge value
    assert not (tmp_path / "runs").exists()  # nothing written


def test_files_too_big_to_ship(tmp_path: Path):
    padded = tmp_path / "padded.yaml"
    padded.write_text("name: x\n#" + "x" * (2 << 20) + "\n")
    proc = vservo("run", str(padded), cwd=tmp_path)
    assert proc.returncode == 2 and "larger than 1 MiB" in proc.stderr
    folder = tmp_path / "a-folder.yaml"
    folder.mkdir()
    proc = vservo("run", str(folder), cwd=tmp_path)
    assert proc.returncode == 2 and "is a folder, not a config file" in proc.stderr


@pytest.mark.parametrize("name", ["name_escapes.yaml", "absolute_name.yaml"])
def test_a_name_cannot_leave_runs(tmp_path: Path, name: str):
    work = tmp_path / "work"
    work.mkdir()
    config = tmp_path / "short.yaml"
    config.write_text((HOSTILE / name).read_text().replace("duration: 30.0", "duration: 0.1", 1))
    proc = vservo("run", str(config), "--quiet", cwd=work)
    assert proc.returncode == 0, proc.stderr
    (folder,) = (work / "runs").iterdir()
    assert folder.name.startswith(("tmp_escaped-", "etc_vservo-escape-"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.yaml", "work"]


@pytest.mark.parametrize("name", sorted(SWEEPS))
def test_hostile_sweep_is_one_line_exit_2(tmp_path: Path, name: str):
    out = tmp_path / "sweep"
    proc = vservo("sweep", str(HOSTILE / name), "--out", str(out), "--workers", "0", cwd=tmp_path)
    one_line(proc, name, SWEEPS[name])
    assert not out.exists()  # no sweep.json, no runs


def test_every_shipped_file_is_far_inside_the_expansion_budget(monkeypatch):
    """Shipped configs, comparisons and sweeps load with a budget 100 times smaller."""
    monkeypatch.setattr(config, "MAX_EXPANDED_BYTES", config.MAX_EXPANDED_BYTES // 100)
    files = sorted(shipped_folder("configs").glob("*.yaml"))
    assert len(files) > 10
    for path in files:
        config.load_yaml(path)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ("run", "--set", f"simulation.duration={HUGE}"),
            "--set simulation.duration: an integer of 401 digits is out of range",
        ),
        (
            ("inspect", "--set", f"kinematic_loop.params.K_k={HUGE}"),
            "--set kinematic_loop.params.K_k: an integer of 401 digits",
        ),
        (
            ("inspect", "--set", f"robot.q0=[0, {HUGE}, 0]"),
            "--set robot.q0: [1]: an integer of 401 digits",
        ),
        (("inspect", "--set", "camera.focal=[1e-300, 1e-300]"), "camera.focal: each must be in"),
        (
            ("inspect", "--set", "target={radius: 1e300}"),
            "target.radius: must be in [0.0001, 100] m",
        ),
        (
            ("run", "--integrator", "rk4", "--dt", "1e-12"),
            "simulation.dt: must be in [1e-06, 0.1] s",
        ),
        (
            ("run", "--set", "simulation.duration=0.1", "--html", "r.html", "--fps", "1e9"),
            "--fps: must be in [1, 240] frames/s, got 1e+09",
        ),
        (("run", "--fps", "nan"), "--fps: must be in [1, 240] frames/s, got nan"),
    ],
    ids=["duration", "gain", "q0", "focal", "radius", "dt", "fps", "fps-nan"],
)
def test_hostile_arguments_are_one_line_exit_2(tmp_path: Path, args, expected):
    proc = vservo(*args, *(("--quiet",) if args[0] == "run" else ()), cwd=tmp_path)
    one_line(proc, expected)
    assert not (tmp_path / "runs").exists() and not (tmp_path / "r.html").exists()


def test_a_replay_at_a_billion_frames_per_second_is_one_line_exit_2(tmp_path: Path):
    result = tmp_path / "result"
    proc = vservo(
        "run", "--set", "simulation.duration=0.1", "--out", str(result), "--quiet", cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    proc = vservo("replay", str(result), "--html", "r.html", "--fps", "1e9", cwd=tmp_path)
    one_line(proc, "--fps: must be in [1, 240] frames/s, got 1e+09")
    assert not (tmp_path / "r.html").exists()


SLOW_IMPORT = """
import os, pathlib, time
pathlib.Path(os.environ["VSERVO_TEST_MARK"]).touch()  # the config is being built now
time.sleep(60)
"""


def test_sigterm_while_a_config_is_built_is_one_line_exit_130(tmp_path: Path):
    """A loop type ``module:Class`` whose import takes a minute holds the build: SIGTERM then
    (what ``timeout`` sends) ends vservo with 130 and one line, no traceback."""
    (tmp_path / "slow_loop.py").write_text(SLOW_IMPORT)
    mark = tmp_path / "building"
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "VSERVO_TEST_MARK": str(mark)}
    script = Path(sys.executable).parent / "vservo"
    proc = subprocess.Popen(
        [str(script), "inspect", "--set", "kinematic_loop.type=slow_loop:Loop"],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_cap,
    )
    try:
        deadline = time.monotonic() + 60
        while not mark.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert mark.exists(), proc.communicate(timeout=10)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert stderr == "vservo: interrupted (SIGTERM)\n"
