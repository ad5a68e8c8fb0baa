"""The bad-input corpus (tests/data/bad_configs/) through the command line.

Each ``*.yaml`` file says what is wrong with it on its first line and which key the error must
name on the second (``# expect-key: camera.focal``; ``<file>`` for file-level problems:
empty file, invalid YAML, YAML tags, a top level that is not a mapping). ``vservo run`` must
reject each with exit status 2 and exactly one line on stderr,
``vservo: error: <file>: <key>: <message>``, never a traceback, and write nothing.
Most files run in-process through :func:`vservo.cli.main`; a few through the installed
console script, where C++ output (urdfdom) on file descriptor 2 would also show.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vservo.cli import main

CORPUS = Path(__file__).resolve().parent / "data" / "bad_configs"
FILES = sorted(CORPUS.glob("*.yaml"))
SUBPROCESS = [
    "urdf_does_not_parse.yaml",
    "python_tag.yaml",
    "empty.yaml",
    "camera_looking_away.yaml",
    "nan_pixel_noise.yaml",
]


def expected_key(path: Path) -> str:
    for line in path.read_text().splitlines()[:3]:
        if line.startswith("# expect-key:"):
            return line.split(":", 1)[1].strip()
    return "<file>"


def check_message(path: Path, stderr: str, shown: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    line = lines[0]
    prefix = f"vservo: error: {shown}: "
    assert line.startswith(prefix), line
    key = expected_key(path)
    if key != "<file>":
        assert line[len(prefix) :].startswith(f"{key}: "), (key, line)
    return line


def test_the_corpus_is_large_and_covers_the_brief():
    names = {p.stem for p in FILES}
    assert len(names) >= 50
    for fragment in (
        "wrong_type",
        "missing",
        "unknown",
        "nan",
        "inf",
        "zero",
        "negative",
        "size",
        "lower_above_upper",
        "unknown_target_frame",
        "urdf_does_not_parse",
        "camera_looking_away",
        "empty",
        "tag",
    ):
        assert any(fragment in n for n in names), fragment


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_rejected_in_process(path: Path, tmp_path: Path, capsys, monkeypatch):
    monkeypatch.chdir(CORPUS.parent.parent.parent)  # the repo root: paths as a user types them
    shown = str(path.relative_to(Path.cwd()))
    out = tmp_path / "out"
    code = main(["run", shown, "--out", str(out), "--quiet"])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert captured.out == ""
    check_message(path, captured.err, shown)
    assert not out.exists()  # nothing written


def vservo_script() -> str:
    candidate = Path(sys.executable).parent / "vservo"
    if candidate.is_file() and os.access(candidate, os.X_OK):
        return str(candidate)
    found = shutil.which("vservo")
    assert found, "the vservo console script is not installed"
    return found


@pytest.mark.parametrize("name", SUBPROCESS)
def test_rejected_by_the_console_script(name: str, tmp_path: Path):
    path = CORPUS / name
    proc = subprocess.run(
        [vservo_script(), "run", str(path), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    line = check_message(path, proc.stderr, str(path))
    if name == "urdf_does_not_parse.yaml":
        assert "does not parse" in line
    if name == "python_tag.yaml":
        assert "could not determine a constructor" in line
    if name == "camera_looking_away.yaml":
        assert "target behind the camera" in line


@pytest.mark.parametrize(
    ("change", "key", "says"),
    [
        (
            {"camera": {"rotation": {"look_at": "targte"}}},
            "camera.rotation.look_at",
            "expected [x, y, z] or 'target', got 'targte'. Did you mean 'target'?",
        ),
        (
            {"dynamic_loop": {"type": "pd_gravity"}},  # its basis and params left over
            "dynamic_loop.basis",
            "PDGravity has no regressor with a_d0, so this basis (left over from another "
            "controller?) does not apply: delete dynamic_loop.basis",
        ),
    ],
)
def test_the_message_says_the_fix_once(change, key, says, tmp_path: Path, capsys) -> None:
    import yaml

    data = yaml.safe_load((CORPUS.parents[2] / "configs" / "paper_3r.yaml").read_text())
    for section, values in change.items():
        data[section].update(values)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    line = check_message(path, capsys.readouterr().err, str(path))
    assert line == f"vservo: error: {path}: {key}: {says}"  # the file named once
