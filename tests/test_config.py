"""Tests of config validation: a corpus of bad experiment files derived from paper_3r.yaml.

Every bad file must raise :class:`vservo.experiments.config.ConfigError` whose message names the
file,
the offending key path and, where there is a choice, the valid choices.
"""

from __future__ import annotations

import copy
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.experiment import Experiment, experiment_from_dict, load_experiment

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "paper_3r.yaml"
URDF = ROOT / "robots" / "paper_3r.urdf"
BASE = yaml.safe_load(CONFIG.read_text())


def write(tmp_path: Path, data, name: str = "experiment.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def load_error(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_experiment(path)
    return str(info.value)


# ------------------------------------------------------------------- the corpus
@dataclass(frozen=True)
class Case:
    id: str
    mutate: Callable[[dict], None]
    key: str  # the offending key path, as it must appear in the message
    expect: tuple[str, ...] = ()  # further fragments: what is wrong, valid choices


def _set(path: str, value) -> Callable[[dict], None]:
    """Mutation setting ``a.b.c`` to ``value`` (creating nothing but the last key)."""

    def mutate(data: dict) -> None:
        *parents, last = path.split(".")
        node = data
        for key in parents:
            node = node[key]
        node[last] = value

    return mutate


def _delete(path: str) -> Callable[[dict], None]:
    def mutate(data: dict) -> None:
        *parents, last = path.split(".")
        node = data
        for key in parents:
            node = node[key]
        del node[last]

    return mutate


def _rename_top(old: str, new: str) -> Callable[[dict], None]:
    def mutate(data: dict) -> None:
        data[new] = data.pop(old)

    return mutate


def _both(*mutations: Callable[[dict], None]) -> Callable[[dict], None]:
    def mutate(data: dict) -> None:
        for m in mutations:
            m(data)

    return mutate


NAN = float("nan")

CASES = [
    Case(
        "unknown-top-level-key",
        _rename_top("simulation", "simulaton"),
        "simulaton",
        ("unknown key", "Did you mean 'simulation'?", "Valid keys: robot, camera"),
    ),
    Case("missing-section", _delete("camera"), "camera", ("missing (required)",)),
    Case("missing-key", _delete("camera.focal"), "camera.focal", ("missing (required)",)),
    Case(
        "section-not-a-mapping", _set("target", 0.1), "target", ("expected a mapping, got float",)
    ),
    Case(
        "unknown-robot-name",
        _set("robot.source", "paper_3rr"),
        "robot.source",
        ("unknown robot 'paper_3rr'", "Did you mean 'paper_3r'?"),
    ),
    Case(
        "unknown-target-frame",
        _set("robot.target_frame", "tipp"),
        "robot.target_frame",
        ("no frame 'tipp'", "Available frames:", "link3", "target"),
    ),
    Case("q0-wrong-shape", _set("robot.q0", [0.0, 0.5]), "robot.q0", ("expected 3 numbers",)),
    Case(
        "q0-not-numbers",
        _set("robot.q0", ["a", "b", "c"]),
        "robot.q0",
        ("expected a list of numbers",),
    ),
    Case(
        "unknown-kinematic-type",
        _set("kinematic_loop.type", "ibvs"),
        "kinematic_loop.type",
        (
            "unknown kinematic controller 'ibvs'",
            "Valid: ",
            "indirect_adaptive_ibvs",
            "package.module:Class",
        ),
    ),
    Case(
        "unknown-dynamic-type",
        _set("dynamic_loop.type", "slotine"),
        "dynamic_loop.type",
        (
            "unknown dynamic controller 'slotine'",
            "Did you mean 'slotine_li'?",
            "Valid: ",
            "slotine_li, ",
        ),
    ),
    Case(
        "unknown-controller-param",
        _set("kinematic_loop.params.K_kk", 2.0),
        "kinematic_loop.params.K_kk",
        ("unknown parameter", "Did you mean 'K_k'?", "Valid:"),
    ),
    Case(
        "missing-controller-param",
        _delete("dynamic_loop.params.a_d0"),
        "dynamic_loop.params.a_d0",
        ("no default",),
    ),
    Case(
        "negative-gain",
        _set("kinematic_loop.params.K_k", -1),
        "kinematic_loop.params.K_k",
        ("positive definite",),
    ),
    Case(
        "zero-gain",
        _set("dynamic_loop.params.K_D", 0.0),
        "dynamic_loop.params.K_D",
        ("positive definite",),
    ),
    Case(
        "non-spd-matrix-gain",
        _set("kinematic_loop.params.K_o", [[1.0, 2.0], [2.0, 1.0]]),
        "kinematic_loop.params.K_o",
        ("positive definite", "eigenvalues"),
    ),
    Case(
        "non-symmetric-gain",
        _set("kinematic_loop.params.K_o", [[1.0, 0.5], [0.0, 1.0]]),
        "kinematic_loop.params.K_o",
        ("symmetric",),
    ),
    Case(
        "gain-wrong-shape",
        _set("dynamic_loop.params.gamma_d", [1.0, 2.0]),
        "dynamic_loop.params.gamma_d",
        ("6 diagonal entries",),
    ),
    Case(
        "bounds-lower-above-upper",
        _set("kinematic_loop.params.bounds_perp", [28.28, 2.0]),
        "kinematic_loop.params.bounds_perp",
        ("lower < upper",),
    ),
    Case(
        "estimate-wrong-size",
        _set("kinematic_loop.params.a_perp0", [1.0, 2.0]),
        "kinematic_loop.params.a_perp0",
        ("expected 4 numbers",),
    ),
    Case("nan-in-q0", _set("robot.q0", [NAN, 0.0, 0.0]), "robot.q0", ("must be finite",)),
    Case(
        "nan-in-camera-position",
        _set("camera.position", [0.0, NAN, 1.0]),
        "camera.position",
        ("must be finite",),
    ),
    Case(
        "nan-in-reference-offset",
        _set("reference.offset", [210.0, -60.0, NAN]),
        "reference.offset",
        ("must be finite",),
    ),
    Case(
        "nan-in-controller-param",
        _set("kinematic_loop.params.a_z0", [NAN, 0.021]),
        "kinematic_loop.params.a_z0",
        ("must be finite",),
    ),
    Case(
        "inf-duration",
        _set("simulation.duration", math.inf),
        "simulation.duration",
        ("must be finite",),
    ),
    Case(
        "negative-duration",
        _set("simulation.duration", -1.0),
        "simulation.duration",
        ("must be > 0",),
    ),
    Case(
        "duration-not-a-number",
        _set("simulation.duration", "long"),
        "simulation.duration",
        ("expected a number",),
    ),
    Case(
        "zero-dt",
        _both(_set("simulation.integrator", "rk4"), _set("simulation.dt", 0.0)),
        "simulation.dt",
        ("must be > 0",),
    ),
    Case(
        "dt-with-adaptive",
        _set("simulation.dt", 1e-3),
        "simulation.dt",
        ("only used with integrator: rk4",),
    ),
    Case(
        "rtol-with-rk4",
        _both(_set("simulation.integrator", "rk4"), _set("simulation.rtol", 1e-6)),
        "simulation.rtol",
        ("only used with integrator: adaptive",),
    ),
    Case(
        "unknown-integrator",
        _set("simulation.integrator", "euler"),
        "simulation.integrator",
        ("unknown integrator 'euler'. Valid: adaptive, rk4, or 'package.module:Class'",),
    ),
    Case(
        "unknown-adaptive-method",
        _set("simulation.method", "rk45"),
        "simulation.method",
        ("'rk45' is not one of: dopri5, bs23",),
    ),
    Case(
        "beta-and-radius", _set("target.radius", 0.01), "target", ("exactly one of beta or radius",)
    ),
    Case(
        "neither-beta-nor-radius",
        _delete("target.beta"),
        "target",
        ("exactly one of beta or radius",),
    ),
    Case("negative-beta", _set("target.beta", -0.1), "target.beta", ("must be > 0",)),
    Case(
        "rotation-not-a-rotation",
        _set("camera.rotation", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]),
        "camera.rotation",
        ("not a rotation",),
    ),
    Case(
        "rotation-wrong-shape",
        _set("camera.rotation", [[1.0, 0.0], [0.0, 1.0]]),
        "camera.rotation",
        ("3x3",),
    ),
    Case(
        "rotation-unknown-axis",
        _set("camera.rotation", [["w", 180.0]]),
        "camera.rotation",
        ("unknown axis 'w'", "valid axes: x, y, z"),
    ),
    Case(
        "reference-area-not-positive",
        _set("reference.offset", [210.0, -60.0, 2.0]),
        "reference",
        ("reference area must stay positive",),
    ),
    Case(
        "reference-term-unknown-key",
        lambda d: d["reference"]["terms"][0].update(amplitud=[1.0, 1.0, 1.0]),
        "reference.terms[0].amplitud",
        ("Did you mean 'amplitude'?",),
    ),
    Case(
        "reference-unknown-type",
        _set("reference.type", "spline"),
        "reference.type",
        ("sum_of_sines",),
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_config(tmp_path: Path, case: Case) -> None:
    data = copy.deepcopy(BASE)
    case.mutate(data)
    path = write(tmp_path, data)
    message = load_error(path)
    assert str(path) in message, message
    assert f"{case.key}:" in message, message
    # the key path is the one right after the file name
    assert message.startswith(f"{path}: "), message
    for fragment in case.expect:
        assert fragment in message, (fragment, message)
    assert "\n" not in message  # one line, for the CLI


def test_the_corpus_starts_from_a_valid_file(tmp_path: Path) -> None:
    # Without mutation the same round trip loads: every failure above is the mutation's.
    exp = load_experiment(write(tmp_path, copy.deepcopy(BASE)))
    assert isinstance(exp, Experiment)


def test_nan_is_written_as_yaml_nan(tmp_path: Path) -> None:
    data = copy.deepcopy(BASE)
    data["robot"]["q0"] = [NAN, 0.0, 0.0]
    path = write(tmp_path, data)
    assert ".nan" in path.read_text()
    assert "robot.q0: must be finite" in load_error(path)


def test_initial_target_outside_image_bounds(tmp_path: Path) -> None:
    data = copy.deepcopy(BASE)
    data["camera"]["image_bounds"] = [[300.0, 640.0], [-240.0, 240.0]]  # start: x_c ≈ 214
    path = write(tmp_path, data)
    message = load_error(path)
    assert message.startswith(f"{path}: ")
    assert "initial configuration: target outside the image" in message


# ------------------------------------------------------------------ file level
def test_invalid_yaml_syntax_reports_the_line(tmp_path: Path) -> None:
    lines = CONFIG.read_text().splitlines()
    index = next(i for i, line in enumerate(lines) if line.strip().startswith("K_k:"))
    lines[index] = lines[index] + ": 3.0"  # "K_k: 2.0: 3.0" - mapping values not allowed
    path = tmp_path / "broken.yaml"
    path.write_text("\n".join(lines) + "\n")
    message = load_error(path)
    assert message.startswith(f"{path}: invalid YAML")
    assert f"line {index + 1}," in message
    assert "mapping values are not allowed here" in message


def test_unclosed_bracket(tmp_path: Path) -> None:
    path = tmp_path / "bracket.yaml"
    path.write_text("name: x\nrobot:\n  q0: [0, 1\ncamera:\n  focal: 1\n")
    message = load_error(path)
    assert str(path) in message
    assert "invalid YAML (line 4" in message


@pytest.mark.parametrize(
    "text", ["", "\n\n", "# only a comment\n"], ids=["empty", "blank", "comment"]
)
def test_empty_file(tmp_path: Path, text: str) -> None:
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert load_error(path) == f"{path}: the file is empty"


def test_top_level_not_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "list.yaml"
    path.write_text("- robot\n- camera\n")
    assert load_error(path) == f"{path}: the top level must be a mapping of sections"


def test_python_object_tag_is_rejected_by_safe_loading(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    data = copy.deepcopy(BASE)
    text = yaml.safe_dump(data, sort_keys=False)
    text = text.replace(
        "name: paper_3r", f'name: !!python/object/apply:os.system ["touch {marker}"]', 1
    )
    assert "!!python/object/apply:os.system" in text
    path = tmp_path / "evil.yaml"
    path.write_text(text)
    message = load_error(path)
    assert str(path) in message
    assert "invalid YAML (line 1" in message
    assert "python/object/apply:os.system" in message
    assert not marker.exists()  # the command never ran


def test_echo_object_tag_from_the_brief(tmp_path: Path) -> None:
    path = tmp_path / "evil.yaml"
    path.write_text('description: !!python/object/apply:os.system ["echo hi"]\n')
    message = load_error(path)
    assert "could not determine a constructor" in message


def test_nonexistent_config_path(tmp_path: Path) -> None:
    path = tmp_path / "nope" / "missing.yaml"
    message = load_error(path)
    assert message.startswith(f"{path}: no such file")
    assert "paper_3r.yaml" in message  # the shipped configs usable by name


def test_config_path_is_a_folder(tmp_path: Path) -> None:
    message = load_error(tmp_path)
    assert str(tmp_path) in message
    assert "is a folder, not a config file" in message


# ------------------------------------------------------------------ good files
def test_shipped_default_loads() -> None:
    exp = load_experiment()
    assert isinstance(exp, Experiment)
    assert exp.name == "paper_3r"
    assert exp.source == "<default paper_3r.yaml>"
    assert exp.duration == 30.0
    assert exp.integrator.describe().startswith("adaptive dopri5")
    assert exp.record_dt == 0.01
    assert exp.window == 10.0
    np.testing.assert_allclose(exp.q0, [0.0, -math.pi / 4, math.pi / 2])
    assert exp.plant.n == 3
    assert exp.nominal is exp.plant
    assert exp.config == BASE


def test_shipped_config_by_name_from_any_folder(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    exp = load_experiment("paper_3r.yaml")
    assert exp.name == "paper_3r"
    assert exp.source == "<shipped paper_3r.yaml>"


def test_repo_config_file_loads_and_matches_default() -> None:
    exp = load_experiment(CONFIG)
    assert exp.source == str(CONFIG)
    assert exp.config == load_experiment().config


def test_name_defaults_to_file_stem(tmp_path: Path) -> None:
    data = copy.deepcopy(BASE)
    del data["name"]
    exp = load_experiment(write(tmp_path, data, "my_scenario.yaml"))
    assert exp.name == "my_scenario"


def test_adaptive_integrator_section(tmp_path: Path) -> None:
    data = copy.deepcopy(BASE)
    data["simulation"] = {
        "duration": 2.0,
        "integrator": "adaptive",
        "method": "bs23",
        "rtol": 1e-5,
        "atol": 1e-7,
    }
    exp = load_experiment(write(tmp_path, data))
    assert exp.integrator.describe() == "adaptive bs23 (rtol = 1e-05, atol = 1e-07)"
    assert exp.duration == 2.0


def test_relative_urdf_resolves_next_to_the_config(tmp_path: Path, monkeypatch) -> None:
    config_dir = tmp_path / "experiments"
    (config_dir / "models").mkdir(parents=True)
    shutil.copy(URDF, config_dir / "models" / "arm.urdf")
    data = copy.deepcopy(BASE)
    data["robot"]["source"] = "models/arm.urdf"
    path = write(config_dir, data)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # resolution must not depend on the working folder
    exp = load_experiment(path)
    assert Path(exp.plant.source) == config_dir / "models" / "arm.urdf"
    shipped = load_experiment()
    q = np.array([0.3, -0.4, 1.1])
    np.testing.assert_allclose(
        exp.plant.target_position(q), shipped.plant.target_position(q), atol=1e-12
    )


def test_relative_urdf_missing_next_to_the_config(tmp_path: Path, monkeypatch) -> None:
    data = copy.deepcopy(BASE)
    data["robot"]["source"] = "models/arm.urdf"
    path = write(tmp_path, data)
    # a file with that relative name in the working folder must not be picked up
    cwd = tmp_path / "cwd"
    (cwd / "models").mkdir(parents=True)
    shutil.copy(URDF, cwd / "models" / "arm.urdf")
    monkeypatch.chdir(cwd)
    message = load_error(path)
    assert str(path) in message
    assert str(tmp_path / "models" / "arm.urdf") in message
    assert "does not exist" in message


EYE_IN_HAND_BAD = [  # (what to change in ur5_eye_in_hand_sphere.yaml, the message's pattern)
    (
        {"camera": {"mount": {"frame": "hand", "position": [0, 0, 0.05]}}},
        r"camera\.mount\.frame: robot 'ur5' has no frame 'hand'",
    ),
    (
        {"camera": {"mount": {"frame": "tool0", "position": [0, 0]}}},
        r"camera\.mount\.position: expected 3 numbers",
    ),
    (
        {
            "camera": {
                "mount": {"frame": "tool0", "position": [0, 0, 0.05], "rotation": [["x", 180]]}
            }
        },
        r"camera: initial configuration: target behind the camera \(z_c = -0\.50 m\) \(check "
        r"camera\.mount, robot\.q0\)",
    ),
    (
        {"camera": {"rotation": [["z", 0]]}},
        r"camera\.rotation: give the camera's pose under mount",
    ),
    (
        {"kinematic_loop": {"params": {"parameterization": "camera_geometry"}}},
        r"kinematic_loop\.params\.parameterization: robot 'ur5': the target is fixed to the base",
    ),
    (
        {
            "kinematic_loop": {
                "type": "calibrated_ibvs",
                "params": {
                    "focal": [600, 600],
                    "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                    "position": [0, 0, 0.05],
                    "radius": 0.01,
                },
                "prior": None,
            }
        },
        r"CalibratedIBVS assumes a camera fixed in the world; the camera rides the robot frame "
        r"'tool0'",
    ),
]


@pytest.mark.parametrize(("change", "message"), EYE_IN_HAND_BAD)
def test_a_camera_on_the_hand_gets_clear_errors(change, message):
    data, _ = load_yaml("ur5_eye_in_hand_sphere.yaml")
    for section, values in change.items():
        for key, value in values.items():
            if value is None:
                data[section].pop(key, None)
            elif key == "mount":
                data[section]["mount"] = value
            else:
                data[section][key] = value
    with pytest.raises(ConfigError, match=message):
        experiment_from_dict(data, "eye_in_hand.yaml")


def test_the_libyaml_loader_reads_every_shipped_config_as_the_reference_parser_does():
    """Configs parse with libyaml when PyYAML has it; the pure-Python parser is the reference."""
    from vservo.experiments import config
    from vservo.shipped import shipped_folder

    texts = [e.read_text() for e in shipped_folder("configs").iterdir() if e.name.endswith(".yaml")]
    texts.append("a: 1e9\nb: [1.5e-3, -2E+4, .5e1]\nc: &x {d: 1}\ne: *x\n")
    for text in texts:
        assert yaml.load(text, Loader=config._FastLoader) == yaml.load(text, Loader=config._Loader)
    assert config.parse_value("a: 1e9", "t") == {"a": 1e9}
