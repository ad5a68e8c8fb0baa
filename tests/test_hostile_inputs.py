"""Hostile inputs through the real CLI, each in a process capped at 3 GiB and 60 s.

The corpus is ``tests/data/hostile/`` (and two files made here: too big to ship). Every
input must end in exit 2 with one line naming the file — never a traceback, a hang or a
runaway allocation — or, for names that try to leave ``runs/``, run normally inside it.
"""

from __future__ import annotations

import resource
import subprocess
import sys
from pathlib import Path

import pytest

HOSTILE = Path(__file__).parent / "data" / "hostile"
MEMORY_CAP = 3 << 30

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
}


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


def test_the_corpus_is_complete():
    shipped = {p.name for p in HOSTILE.glob("*.yaml")}
    assert set(EXPECTED) | {"name_escapes.yaml", "absolute_name.yaml"} == shipped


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
