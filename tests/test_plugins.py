"""Entry-point plugins (group ``vservo.controllers``): lazy, named errors, never fatal."""

from __future__ import annotations

import copy
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest
import yaml

from vservo.controllers import registry
from vservo.controllers.registry import RegistryError, make_controller, resolve
from vservo.experiments.experiment import experiment_from_dict
from vservo.plugins import Registry

TESTS = Path(__file__).resolve().parent
GROUP = registry.ENTRY_POINT_GROUP


def _eps(**values: str) -> dict[str, metadata.EntryPoint]:
    return {n: metadata.EntryPoint(name=n, value=v, group=GROUP) for n, v in values.items()}


@pytest.fixture
def fake_plugins(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.syspath_prepend(str(TESTS))
    eps = _eps(
        damping="plugin_controllers:Damping",
        broken_import="vservo_no_such_plugin_module:Controller",
        broken_attr="plugin_controllers:DoesNotExist",
        not_a_controller="plugin_controllers:NotAController",
    )
    monkeypatch.setattr(Registry, "entry_points", lambda self: eps)
    return eps


def test_an_entry_point_resolves_by_name(fake_plugins):
    import plugin_controllers

    assert resolve("dynamic", "damping") is plugin_controllers.Damping
    ctrl = make_controller("dynamic", "damping", {"K": 4.0})
    assert ctrl.get_params() == {"K": 4.0}


def test_an_entry_point_runs_in_an_experiment(fake_plugins):
    data = yaml.safe_load((TESTS.parent / "configs" / "paper_3r.yaml").read_text())
    data = copy.deepcopy(data)
    data["dynamic_loop"] = {"type": "damping", "params": {"K": 3.0}}
    data["simulation"]["duration"] = 0.05
    result = experiment_from_dict(data, "<entry point>").run()
    assert result.stop_reason is None


@pytest.mark.parametrize(
    ("name", "detail"),
    [
        ("broken_import", "ModuleNotFoundError: No module named 'vservo_no_such_plugin_module'"),
        ("broken_attr", "AttributeError"),
    ],
)
def test_a_broken_entry_point_gives_a_clear_registry_error(fake_plugins, name, detail):
    with pytest.raises(RegistryError) as info:
        resolve("dynamic", name)
    message = str(info.value)
    assert f"plugin dynamic controller {name!r}" in message
    assert fake_plugins[name].value in message
    assert "failed to load" in message and detail in message


def test_an_entry_point_that_is_not_a_controller_is_rejected(fake_plugins):
    with pytest.raises(RegistryError, match="is not a DynamicController subclass"):
        resolve("dynamic", "not_a_controller")


def test_plugins_are_suggested_and_builtins_win(fake_plugins):
    with pytest.raises(RegistryError) as info:
        resolve("dynamic", "dampin")
    assert "Did you mean 'damping'?" in str(info.value)
    assert "broken_import" in str(info.value)  # listed, not loaded
    # a registered name is resolved without touching entry points
    assert resolve("dynamic", "slotine_li").__name__ == "SlotineLiAdaptive"


def test_broken_plugins_do_not_break_the_listing(fake_plugins):
    from vservo.reports.catalog import catalog

    dynamic = {c["name"]: c for c in catalog()["controllers"]["dynamic"]}
    assert dynamic["damping"]["params"] == {"K": 1.0}
    assert dynamic["damping"]["origin"].startswith("plugin")
    broken = catalog()["controllers"]["?"]
    assert {c["name"] for c in broken} == {"broken_import", "broken_attr", "not_a_controller"}


def test_installed_broken_plugin_does_not_break_import_vservo(tmp_path):
    """A real (dist-info) installation of a broken and a good plugin, in a fresh interpreter."""
    dist = tmp_path / "vservo_fake_plugins-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: vservo-fake-plugins\nVersion: 0.1\n"
    )
    (dist / "entry_points.txt").write_text(
        f"[{GROUP}]\n"
        "broken = vservo_no_such_plugin_module:X\n"
        "damping = plugin_controllers:Damping\n"
    )
    code = (
        "import vservo\n"
        "from vservo.controllers.registry import RegistryError, resolve\n"
        "print(resolve('dynamic', 'damping').__name__)\n"
        "try:\n"
        "    resolve('dynamic', 'broken')\n"
        "except RegistryError as exc:\n"
        "    print('RegistryError:', exc)\n"
    )
    env_path = f"{tmp_path}:{TESTS}"
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "Damping"
    assert lines[1].startswith("RegistryError: plugin dynamic controller 'broken'")
    assert "vservo_no_such_plugin_module" in lines[1]


# ------------------------------------------------------------------ every family
def test_one_registry_serves_every_family() -> None:
    from vservo.experiments.sweep.effects import EFFECTS, MassScale
    from vservo.model.dynamic_regressors import DYNAMIC_REGRESSORS, FullInertial
    from vservo.model.features import FEATURE_MODELS, ImagePoints
    from vservo.model.kinematic_regressors import KINEMATIC_REGRESSORS, CameraOnly
    from vservo.simulation.integrators import INTEGRATORS, RK4

    families = {
        "vservo.controllers": registry.CONTROLLERS["dynamic"],
        "vservo.kinematic_regressors": KINEMATIC_REGRESSORS,
        "vservo.dynamic_regressors": DYNAMIC_REGRESSORS,
        "vservo.integrators": INTEGRATORS,
        "vservo.feature_models": FEATURE_MODELS,
        "vservo.sweep_effects": EFFECTS,
    }
    for group, family in families.items():
        assert isinstance(family, Registry) and family.group == group
    assert KINEMATIC_REGRESSORS.resolve("camera_only") is CameraOnly
    assert (
        DYNAMIC_REGRESSORS.resolve("vservo.model.dynamic_regressors:FullInertial") is FullInertial
    )
    assert INTEGRATORS.resolve("rk4") is RK4
    assert FEATURE_MODELS.resolve("image_points") is ImagePoints
    assert EFFECTS.resolve("mass_scale") is MassScale


def test_a_regressor_plugin_by_module_class_runs_in_an_experiment(monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(TESTS))
    data = yaml.safe_load((TESTS.parent / "configs" / "ur5_camera_only.yaml").read_text())
    data["dynamic_loop"]["params"]["regressor"] = "plugin_controllers:ScaledFull"
    data["simulation"]["duration"] = 0.05
    exp = experiment_from_dict(data, "<regressor plugin>")
    import plugin_controllers

    runner = exp.runner()
    assert type(runner.dynamic.regressor_) is plugin_controllers.ScaledFull
    assert exp.run().stop_reason is None


def test_a_family_refuses_foreign_classes_and_suggests_names() -> None:
    from vservo.model.dynamic_regressors import DynamicRegressor, FullInertial

    family: Registry = Registry("widget", DynamicRegressor, "vservo.no_such_group")

    @family.register("full_copy")
    class Copy(FullInertial):
        """A registered subclass."""

    assert family.resolve("full_copy") is Copy and family.names() == ["full_copy"]
    with pytest.raises(ValueError, match="must subclass DynamicRegressor to be a widget"):
        family.register("dict", dict)
    with pytest.raises(ValueError, match=r"unknown widget 'full_cpy'\. Did you mean 'full_copy'"):
        family.resolve("full_cpy")
    with pytest.raises(ValueError, match="'builtins:dict' is not a DynamicRegressor subclass"):
        family.resolve("builtins:dict")
    with pytest.raises(ValueError, match="spec must be a type name or a dict"):
        family.build(3)
