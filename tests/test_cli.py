"""Tests of the ``vservo`` command line, run as the installed console script."""

from __future__ import annotations

import copy
import hashlib
import io
import json
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import vservo as vservo_pkg
from vservo.cli import Progress
from vservo.experiments.config import load_yaml
from vservo.simulation.results import Result

ROOT = Path(__file__).resolve().parent.parent
BASE = yaml.safe_load((ROOT / "configs" / "paper_3r.yaml").read_text())
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = [
    "fig1_image_plane.png",
    "fig2_errors.png",
    "fig3_kinematic_estimates.png",
    "fig4_torques.png",
    "fig5_jacobian_health.png",
]


def vservo_script() -> str:
    """The console script of the running interpreter's environment, else the one on PATH."""
    candidate = Path(sys.executable).parent / "vservo"
    if candidate.is_file() and os.access(candidate, os.X_OK):
        return str(candidate)
    found = shutil.which("vservo")
    assert found, "the vservo console script is not installed"
    return found


def vservo(*args: str, cwd: Path, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [vservo_script(), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def write_config(folder: Path, name: str, duration: float = 0.5, **camera) -> Path:
    data = copy.deepcopy(BASE)
    data["simulation"]["duration"] = duration
    data["camera"].update(camera)
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def strict_json(text: str):
    def reject(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=reject)


def assert_one_error_line(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("vservo: error: "), proc.stderr
    assert proc.stdout == ""
    return lines[0]


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("cli")
    write_config(folder, "short.yaml")
    return folder


@pytest.fixture(scope="module")
def quiet_run(work: Path) -> tuple[subprocess.CompletedProcess, Path]:
    out = work / "quiet-out"
    proc = vservo("run", "short.yaml", "--out", "quiet-out", "--quiet", cwd=work)
    return proc, out


# ------------------------------------------------------------------------ runs
def test_script_is_installed() -> None:
    assert Path(vservo_script()).name == "vservo"


def test_quiet_run_exits_0_and_saves_a_loadable_result(quiet_run) -> None:
    proc, out = quiet_run
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""  # --quiet: no summary
    assert proc.stderr == ""  # --quiet: no progress
    assert sorted(p.name for p in out.iterdir()) == ["result.npz", "summary.json"]
    result = Result.load(out)
    assert result.stop_reason is None
    assert result.t[0] == 0.0
    assert result.t[-1] == pytest.approx(0.5)
    assert len(result.t) == 51  # record_dt = 10 ms
    for name in ("q", "v", "p_v", "p_d", "e_xy", "e_a", "tau", "a_perp", "a_z", "a_d", "e_o"):
        assert name in result, name
        assert np.all(np.isfinite(result[name])), name
    summary = strict_json((out / "summary.json").read_text())
    digest = hashlib.sha256((out / "result.npz").read_bytes()).hexdigest()
    assert summary.pop("result_sha256") == digest  # the pair belongs together
    assert summary == result.summary
    assert summary["name"] == "paper_3r"
    assert summary["duration"] == 0.5
    assert summary["config"]["simulation"]["duration"] == 0.5
    assert summary["integrator"].startswith("adaptive dopri5")  # the shipped default
    assert 0 < summary["steps"] < 500  # fewer steps than RK4 at 1 ms
    assert summary["converged"] is False  # 0.5 s is far too short to converge
    assert set(summary["true_parameters"]) == {"a_perp", "a_z", "a_d"}


def test_plot_run_writes_four_pngs_and_a_summary(work: Path) -> None:
    out = work / "plot-out"
    proc = vservo("run", str(work / "short.yaml"), "--out", str(out), "--plot", cwd=work)
    assert proc.returncode == 0, proc.stderr
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == FIGURES
    for name in pngs:
        data = (out / name).read_bytes()
        assert data.startswith(PNG_MAGIC), name
        assert len(data) > 10_000, name
    assert Result.load(out).stop_reason is None
    # Not quiet: a summary table on stdout naming the folder and the figures...
    assert f"paper_3r: results in {out}/" in proc.stdout
    assert "converged" in proc.stdout
    for name in FIGURES:
        assert f"figure: {out / name}" in proc.stdout
    # ...and progress lines (stderr is not a terminal) ending at 100 %.
    assert proc.stderr.startswith("vservo: paper_3r")
    progress = [line for line in proc.stderr.splitlines() if line.startswith("paper_3r: t = ")]
    assert len(progress) == 11
    assert "(100 %)" in progress[-1]
    assert "\r" not in proc.stderr


def test_integrator_override(work: Path) -> None:
    out = work / "adaptive-out"
    proc = vservo(
        "run", "short.yaml", "--out", str(out), "--quiet", "--integrator", "adaptive", cwd=work
    )
    assert proc.returncode == 0, proc.stderr
    summary = Result.load(out).summary
    assert summary["integrator"].startswith("adaptive dopri5")
    assert summary["steps"] < 500


def test_help_mentions_config(tmp_path: Path) -> None:
    proc = vservo("run", "--help", cwd=tmp_path)
    assert proc.returncode == 0
    assert "CONFIG" in proc.stdout
    assert "--out" in proc.stdout
    assert "--force" in proc.stdout
    assert "--plot" in proc.stdout


def test_no_command_is_a_usage_error(tmp_path: Path) -> None:
    proc = vservo(cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "usage: vservo" in proc.stderr


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("command", ["sweep", "compare"])
@pytest.mark.parametrize("value", ["-2", "two"])
def test_bad_worker_count_is_a_usage_error(command: str, value: str, tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "vservo.cli", command, "x.yaml", "--workers", value],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert f"argument --workers: must be a whole number >= 0, got '{value}'" in proc.stderr


def _bad_gain(folder: Path) -> tuple[str, str]:
    data = copy.deepcopy(BASE)
    data["kinematic_loop"]["params"]["K_k"] = -1
    (folder / "bad.yaml").write_text(yaml.safe_dump(data))
    return "bad.yaml", "bad.yaml: kinematic_loop.params.K_k: must be positive definite"


def _bad_yaml(folder: Path) -> tuple[str, str]:
    (folder / "broken.yaml").write_text("robot:\n  source: paper_3r: x\n")
    return "broken.yaml", "broken.yaml: invalid YAML (line 2"


def _empty(folder: Path) -> tuple[str, str]:
    (folder / "empty.yaml").write_text("")
    return "empty.yaml", "empty.yaml: the file is empty"


def _missing(folder: Path) -> tuple[str, str]:
    return "does_not_exist.yaml", "does_not_exist.yaml: no such file"


def _bad_robot(folder: Path) -> tuple[str, str]:
    data = copy.deepcopy(BASE)
    data["robot"]["source"] = "paper_3rr"
    (folder / "robot.yaml").write_text(yaml.safe_dump(data))
    return "robot.yaml", "Did you mean 'paper_3r'?"


@pytest.mark.parametrize(
    "make",
    [_bad_gain, _bad_yaml, _empty, _missing, _bad_robot],
    ids=["bad-gain", "bad-yaml", "empty", "missing", "unknown-robot"],
)
def test_bad_config_exits_2_with_one_line(tmp_path: Path, make) -> None:
    config, fragment = make(tmp_path)
    proc = vservo("run", config, "--out", "out", cwd=tmp_path)
    line = assert_one_error_line(proc)
    assert fragment in line
    assert not (tmp_path / "out").exists()  # nothing written


def test_existing_non_empty_out_needs_force(work: Path, tmp_path: Path) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("keep me\n")
    proc = vservo("run", str(work / "short.yaml"), "--out", str(out), "--quiet", cwd=tmp_path)
    line = assert_one_error_line(proc)
    assert f"--out {out}" in line
    assert "--force" in line
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]

    proc = vservo(
        "run", str(work / "short.yaml"), "--out", str(out), "--quiet", "--force", cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "notes.txt").read_text() == "keep me\n"
    assert Result.load(out).t[-1] == pytest.approx(0.5)


def test_existing_empty_out_is_fine(work: Path, tmp_path: Path) -> None:
    out = tmp_path / "empty-out"
    out.mkdir()
    proc = vservo("run", str(work / "short.yaml"), "--out", str(out), "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (out / "result.npz").is_file()


# ------------------------------------------------------------------ early stop
def test_early_stop_exits_1_and_saves_the_partial_result(tmp_path: Path) -> None:
    # The target starts at (x_c, y_c) ≈ (214, 0) px and moves away within a fraction of
    # a second: tight bounds around the start make the run stop early.
    write_config(tmp_path, "tight.yaml", image_bounds=[[205.0, 225.0], [-8.0, 8.0]])
    proc = vservo("run", "tight.yaml", "--out", "partial", "--quiet", cwd=tmp_path)
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    out = tmp_path / "partial"
    result = Result.load(out)
    reason = result.summary["stop_reason"]
    assert reason is not None
    assert "outside the image" in reason
    assert result.stop_reason == reason
    assert 2 <= len(result.t) < 51
    assert result.t[-1] < 0.5
    np.testing.assert_allclose(np.diff(result.t), 0.01, atol=1e-12)
    for name in ("q", "p_v", "tau"):
        assert np.all(np.isfinite(result[name])), name  # no NaN padding kept
    # the recorded features stay inside the bounds: the stop came at the first exit
    assert np.all((result["p_v"][:, 0] >= 205.0) & (result["p_v"][:, 0] <= 225.0))
    assert np.all(np.abs(result["p_v"][:, 1]) <= 8.0)
    summary = strict_json((out / "summary.json").read_text())
    assert summary["converged"] is False
    assert summary["t_end"] == pytest.approx(result.t[-1])


# ------------------------------------------------------------------ Progress
def test_progress_prints_lines_when_not_a_tty() -> None:
    stream = io.StringIO()
    progress = Progress(stream, "demo")
    assert progress.tty is False
    for t in np.arange(101) * 0.02:
        progress(float(t), 2.0)
    progress.close()
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 11  # one line every 10 % of simulated time, 0 % to 100 %
    assert all(line.startswith("demo: t = ") for line in lines)
    assert lines[0].startswith("demo: t = 0.00/2 s (  0 %)")
    assert lines[5].startswith("demo: t = 1.00/2 s ( 50 %)")
    assert lines[-1].startswith("demo: t = 2.00/2 s (100 %)")
    assert all(line.endswith(" s wall") for line in lines)
    assert text.endswith("\n")


def test_progress_few_calls_print_each() -> None:
    stream = io.StringIO()
    progress = Progress(stream, "x")
    progress(0.0, 1.0)
    progress(0.05, 1.0)  # below the next 10 % mark: nothing
    progress(0.5, 1.0)
    assert len(stream.getvalue().splitlines()) == 2


class FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_draws_a_bar_on_a_terminal() -> None:
    stream = FakeTTY()
    progress = Progress(stream, "demo")
    assert progress.tty is True
    progress(0.0, 1.0)
    progress(1.0, 1.0)  # the final draw is never throttled
    text = stream.getvalue()
    assert text.startswith("\rdemo [")
    assert "[" + "#" * 30 + "]" in text
    assert text.endswith("\n")
    assert text.count("\n") == 1


def test_missing_viz_extra_is_reported_before_the_run(tmp_path, monkeypatch, capsys):
    from vservo import cli

    monkeypatch.setattr(cli, "_viz_missing", lambda: "visualization needs the 'viz' extra")
    code = cli.main(["run", "--html", str(tmp_path / "x.html"), "--out", str(tmp_path / "o")])
    assert code == 2
    assert "viz' extra" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # nothing was simulated


def test_same_config_twice_gives_a_bit_identical_result(work: Path) -> None:
    """Two processes, one config (the UR5 scene: base parameters, priors by meaning)."""
    data, _ = load_yaml("ur5_camera_only.yaml")
    data["simulation"]["duration"] = 0.5
    config = work / "twice.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False))
    outs = [work / "twice-a", work / "twice-b"]
    for out in outs:
        proc = vservo("run", str(config), "--quiet", "--out", str(out), cwd=work)
        assert proc.returncode == 0, proc.stderr
    a, b = ((out / "result.npz").read_bytes() for out in outs)
    assert a == b
    summaries = [strict_json((out / "summary.json").read_text()) for out in outs]
    for s in summaries:
        s.pop("wall_time")
    assert summaries[0] == summaries[1]


def test_summary_records_provenance(quiet_run) -> None:
    _, out = quiet_run
    prov = strict_json((out / "summary.json").read_text())["provenance"]
    assert set(prov["versions"]) == {"vservo", "pin", "example-robot-data", "numpy", "scipy",
                                     "python"}  # fmt: skip
    assert prov["versions"]["vservo"] == vservo_pkg.__version__
    assert prov["versions"]["python"] == platform.python_version()
    assert prov["cpu"] and prov["cpu_count"] >= 1


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (("--dt", "0.002"), "--dt is the RK4 step; this run uses integrator 'adaptive'"),
        (("--integrator", "rk4", "--dt", "0"), "--dt must be a positive number"),
        (("--integrator", "adaptive", "--dt", "0.002"), "--dt is the RK4 step"),
    ],
)
def test_integrator_flag_misuse_is_a_one_line_usage_error(work: Path, flags, message) -> None:
    config = write_config(work, "flags.yaml", duration=0.2)
    proc = vservo("run", str(config), "--quiet", "--out", str(work / "never"), *flags, cwd=work)
    assert proc.returncode == 2
    assert message in assert_one_error_line(proc)
    assert not (work / "never").exists()


def test_integrator_flags_are_recorded_in_the_saved_config(work: Path) -> None:
    config = write_config(work, "rk4.yaml", duration=0.2)
    out = work / "rk4-out"
    proc = vservo("run", str(config), "--quiet", "--out", str(out), "--integrator", "rk4", cwd=work)
    assert proc.returncode == 0, proc.stderr
    summary = strict_json((out / "summary.json").read_text())
    assert summary["integrator"] == "rk4 (dt = 1 ms)"
    assert summary["config"]["simulation"]["integrator"] == "rk4"
    assert summary["config"]["simulation"]["dt"] == 0.001
    assert summary["steps"] == 200


def test_inspect_prints_the_start_and_exits_0(work: Path) -> None:
    proc = vservo("inspect", "ur5_camera_only.yaml", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert "initial features: x = 0.00 px, y = 0.00 px" in proc.stdout
    assert "shoulder_link.Izz" in proc.stdout  # the base parameters, by name


def test_inspect_of_a_config_with_the_target_out_of_view_is_a_usage_error(work: Path) -> None:
    config = write_config(work, "outside.yaml", image_bounds=[[-100.0, 100.0], [-100.0, 100.0]])
    proc = vservo("inspect", str(config), cwd=work)
    assert "camera: initial configuration: target outside the image" in assert_one_error_line(proc)


def test_version(work: Path) -> None:
    proc = vservo("--version", cwd=work)
    assert proc.returncode == 0 and proc.stdout.strip() == f"vservo {vservo_pkg.__version__}"


def test_a_zero_playback_speed_is_refused_before_the_run(work: Path) -> None:
    proc = vservo("run", "--viz", "--speed", "0", cwd=work)
    assert proc.returncode == 2
    assert "argument --speed: must be a number > 0" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_inspect_of_an_image_point_config(work: Path) -> None:
    proc = vservo("inspect", "ur5_eye_in_hand_points.yaml", cwd=work)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "camera on frame 'tool0' (eye-in-hand), target (4 points) on frame 'universe'" in out
    assert "(RMS point error 147.18 px)" in out
    assert "m_33" in out and "m_34" not in out  # the 11 adapted entries, m_34 fixed


def test_set_overrides_are_applied_and_recorded(work: Path) -> None:
    out = work / "set-out"
    proc = vservo(
        "run", "short.yaml", "--quiet", "--out", str(out),
        "--set", "simulation.duration=0.1", "--set", "kinematic_loop.params.K_o=3",
        cwd=work,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    config = strict_json((out / "summary.json").read_text())["config"]
    assert config["simulation"]["duration"] == 0.1
    assert config["kinematic_loop"]["params"]["K_o"] == 3


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("simulation.durration=1", "--set simulation.durration: "),
        ("simulation.durration=1", "Did you mean 'duration'?"),
        ("nonsense", "expected PATH=VALUE"),
        ("simulation.duration=[1, 2", "invalid YAML"),
        ("simulation.duration=-1", "simulation.duration: must be > 0"),
    ],
)
def test_a_bad_set_is_a_one_line_usage_error(work: Path, item: str, message: str) -> None:
    never = work / "never-set"
    proc = vservo("run", "short.yaml", "--quiet", "--out", str(never), "--set", item, cwd=work)
    assert message in assert_one_error_line(proc)
    assert not never.exists()


def test_a_short_paper_run_loads_only_what_it_uses(tmp_path) -> None:
    """Start-up: a paper run imports neither numpy.random, importlib.metadata, Dask,
    matplotlib nor meshcat, and builds the parser of its own subcommand only."""
    code = (
        "import json, sys, argparse\n"
        "built = []\n"
        "init = argparse.ArgumentParser.__init__\n"
        "def spy(self, *a, **k):\n"
        "    built.append(k.get('prog'))\n"
        "    init(self, *a, **k)\n"
        "argparse.ArgumentParser.__init__ = spy\n"
        "from vservo.cli import main\n"
        f"code = main(['run', '--set', 'simulation.duration=0.01', '--quiet', '--out', "
        f"{str(tmp_path / 'run')!r}])\n"
        "heavy = ('numpy.random', 'importlib.metadata', 'dask', 'matplotlib', 'meshcat')\n"
        "print(json.dumps([code, [m for m in heavy if m in sys.modules], built]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    ).stdout
    code, loaded, built = json.loads(out.splitlines()[-1])
    assert code == 0 and loaded == []
    assert built == ["vservo", "vservo run"]
