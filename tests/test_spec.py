"""Tests of vservo.experiments.spec: the typed experiment spec, its edits, merging and paths."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from vservo import ExperimentSpec, experiment_from_dict
from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.spec import (
    ActuationSpec,
    LoopSpec,
    SectionSpec,
    SensingSpec,
    SimulationSpec,
    deep_merge,
    set_path,
)
from vservo.shipped import shipped_folder

SHIPPED = sorted(
    p.name
    for p in shipped_folder("configs").iterdir()
    if p.suffix == ".yaml" and "variants" not in load_yaml(p)[0]
)


def paper() -> ExperimentSpec:
    return ExperimentSpec.load("paper_3r.yaml")


# ----------------------------------------------------------------------------- structure
@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_experiment_round_trips(name: str) -> None:
    data, label = load_yaml(name)
    spec = ExperimentSpec.from_dict(data, label)
    assert spec.to_dict() == data
    assert ExperimentSpec.from_dict(spec.to_dict(), label) == spec
    assert spec.source == label


def test_sections_are_typed_and_immutable() -> None:
    spec = paper()
    assert isinstance(spec.kinematic_loop, LoopSpec)
    assert spec.kinematic_loop.type == "indirect_adaptive_ibvs"
    assert isinstance(spec.simulation, SimulationSpec)
    assert spec.simulation.duration == 30.0
    assert spec.sensing is None and spec.actuation is None  # not given
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.name = "other"  # type: ignore[misc]


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ("simulation.durration", r"simulation\.durration: unknown key\. Did you mean 'duration'\?"),
        ("kinematic_loop.parms", r"kinematic_loop\.parms: unknown key\. Did you mean 'params'\?"),
        ("sensing.outliers.prob", r"sensing\.outliers\.prob: unknown key"),
        ("camerra", r"camerra: unknown key\. Did you mean 'camera'\?"),
    ],
)
def test_an_unknown_key_at_any_depth_is_refused_at_once(path: str, message: str) -> None:
    spec = paper()
    if path.startswith("sensing"):
        spec = spec.set("sensing.outliers", {"probability": 0.1, "scale": 5.0})
    with pytest.raises(ConfigError, match=message):
        spec.set(path, 1.0)


def test_structure_is_checked_without_loading_anything() -> None:
    data = paper().to_dict()
    data["robot"]["source"] = "no_such_robot"
    spec = ExperimentSpec.from_dict(data, "<t>")  # structure fine: no robot is loaded
    with pytest.raises(ConfigError, match=r"<t>: robot\.source"):
        spec.build()


def test_required_keys_and_mappings() -> None:
    data = paper().to_dict()
    del data["dynamic_loop"]
    with pytest.raises(ConfigError, match=r"dynamic_loop: missing \(required\)"):
        ExperimentSpec.from_dict(data, "<t>")
    with pytest.raises(ConfigError, match=r"simulation: expected a mapping, got int"):
        paper().set("simulation", 5)
    with pytest.raises(ConfigError, match=r"kinematic_loop\.type: missing \(required\)"):
        paper().set("kinematic_loop", {"params": {}})
    with pytest.raises(ConfigError, match="this is a comparison file"):
        ExperimentSpec.from_dict({"base": "paper_3r.yaml", "variants": {}}, "c.yaml")


def test_a_null_is_a_key_not_given() -> None:
    spec = paper().set("simulation.metrics_window", None)
    assert spec.simulation.metrics_window is None
    assert "metrics_window" not in spec.to_dict()["simulation"]
    assert spec.build().window == 10.0  # the builder's default


def test_the_builder_accepts_every_key_the_spec_lists() -> None:
    """The spec is the one list of keys: the builder's checks read the same lists."""
    from vservo.experiments import config

    assert config.SENSING_KEYS == SensingSpec.keys()
    assert config.ACTUATION_KEYS == ActuationSpec.keys()
    assert "metrics_window" in SimulationSpec.keys()
    exp = paper().set({"simulation.controller_rate": 4000.0, "sensing.frame_rate": 4000.0})
    assert exp.build().clock is not None


# ----------------------------------------------------------------------------- edits
def test_set_scale_add_return_new_specs_and_leave_the_old_one() -> None:
    spec = paper()
    edited = spec.set({"simulation.duration": 2.0, "robot.q0[1]": 0.5})
    assert edited.simulation.duration == 2.0 and edited.robot.q0[1] == 0.5
    assert spec.simulation.duration == 30.0 and spec.robot.q0[1] != 0.5
    k = np.asarray(spec.kinematic_loop.params["K_k"], float)
    assert np.allclose(
        spec.scale("kinematic_loop.params.K_k", 2.0).kinematic_loop.params["K_k"], 2 * k
    )
    q1 = spec.robot.q0[0]
    assert spec.add("robot.q0[0]", 0.25).robot.q0[0] == pytest.approx(q1 + 0.25)
    assert edited.source == spec.source
    with pytest.raises(ConfigError, match="no value to scale"):
        spec.scale("simulation.dt", 2.0)
    with pytest.raises(TypeError):
        spec.set("simulation.duration")


def test_an_edited_spec_builds_what_the_edited_mapping_builds() -> None:
    """Bit-identical: the spec path and the mapping path are the same build."""
    changes = {"simulation.duration": 0.2, "kinematic_loop.params.K_o": 3.0}
    via_spec = paper().set(changes).build().run()
    data, label = load_yaml("paper_3r.yaml")
    data["simulation"]["duration"] = 0.2
    data["kinematic_loop"]["params"]["K_o"] = 3.0
    via_dict = experiment_from_dict(data, label).run()
    for key, value in via_dict.signals.items():
        assert np.array_equal(value, via_spec.signals[key]), key


def test_merge_drops_a_loops_params_when_its_type_changes() -> None:
    spec = paper()
    out = spec.merge({"dynamic_loop": {"type": "computed_torque"}})
    assert out.dynamic_loop == LoopSpec(type="computed_torque")
    kept = spec.merge({"kinematic_loop": {"params": {"K_o": 3.0}}})
    assert kept.kinematic_loop.params["K_o"] == 3.0
    assert kept.kinematic_loop.params["K_k"] == spec.kinematic_loop.params["K_k"]
    with pytest.raises(ConfigError, match=r"overrides\.simulation\.nope: null deletes a key"):
        spec.merge({"simulation": {"nope": None}}, "overrides")


def test_apply_a_sweep_effect() -> None:
    spec = paper().apply("paper_camera_angle", 30.0, prior_angle=120.0)
    assert spec.camera.rotation == [["x", 180.0], ["z", 90.0]]
    with pytest.raises(
        ConfigError, match=r"unknown sweep effect 'paper_camera_angel'\. Did you mean"
    ):
        paper().apply("paper_camera_angel", 1.0)


def test_a_spec_pickles_for_dask_workers() -> None:
    spec = paper().set("simulation.duration", 1.0)
    again = pickle.loads(pickle.dumps(spec))
    assert again == spec and again.source == spec.source


def test_section_base_round_trips_nested_sections() -> None:
    sens = paper().set(
        "sensing", {"outliers": {"probability": 0.1, "scale": 4.0}, "quantize": True}
    )
    assert sens.sensing.outliers.probability == 0.1
    assert sens.to_dict()["sensing"] == {
        "quantize": True,
        "outliers": {"probability": 0.1, "scale": 4.0},
    }
    assert isinstance(sens.sensing.outliers, SectionSpec)


# ----------------------------------------------------------------------------- merging
def test_deep_merge_merges_mappings_and_replaces_other_values() -> None:
    base = {"a": {"x": 1, "y": [1, 2]}, "b": 2}
    over = {"a": {"y": [3], "z": {"k": 1}}, "c": 3}
    out = deep_merge(base, over)
    assert out == {"a": {"x": 1, "y": [3], "z": {"k": 1}}, "b": 2, "c": 3}
    assert base == {"a": {"x": 1, "y": [1, 2]}, "b": 2}  # inputs untouched
    out["a"]["y"].append(9)
    assert over["a"]["y"] == [3]


def test_deep_merge_null_deletes_and_replace_marker() -> None:
    base = {"a": {"x": 1, "y": 2}, "b": 2}
    assert deep_merge(base, {"a": {"x": None}}) == {"a": {"y": 2}, "b": 2}
    assert deep_merge(base, {"b": None}) == {"a": {"x": 1, "y": 2}}
    assert deep_merge(base, {"a": {"__replace__": True, "z": 5}}) == {"a": {"z": 5}, "b": 2}


def test_deep_merge_errors_name_the_key_path() -> None:
    with pytest.raises(ConfigError, match=r"variants\.v\.a\.nope: null deletes a key"):
        deep_merge({"a": {"x": 1}}, {"a": {"nope": None}}, "variants.v")
    with pytest.raises(ConfigError, match="__replace__ must be true or false"):
        deep_merge({"a": {}}, {"a": {"__replace__": "yes"}})


# ----------------------------------------------------------------------------- paths
def test_set_path_sets_scales_and_creates_entries() -> None:
    cfg = {"robot": {"q0": [1.0, 2.0, 3.0]}, "k": {"v": [1.0, 2.0]}}
    set_path(cfg, "robot.q0[1]", 5.0)
    set_path(cfg, "k.v", 2.0, "scale")
    set_path(cfg, "new.key", 1)
    assert cfg == {"robot": {"q0": [1.0, 5.0, 3.0]}, "k": {"v": [2.0, 4.0]}, "new": {"key": 1}}


@pytest.mark.parametrize("path", ["a..b", "a[x]", "a[0", ""])
def test_bad_paths_are_refused(path: str) -> None:
    with pytest.raises(ConfigError, match="bad path"):
        set_path({}, path, 1.0)


def test_scaling_text_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"cannot scale 'rk4'"):
        set_path({"s": {"i": "rk4"}}, "s.i", 2.0, "scale")


def test_the_readme_example_runs() -> None:
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    block = readme.split("**Changing a config.**", 1)[1].split("```python\n", 1)[1]
    namespace: dict = {}
    exec(block.split("```", 1)[0], namespace)  # our own README's example
    result = namespace["result"]
    assert result.stop_reason is None
    assert result.summary["config"]["simulation"]["duration"] == 5.0
