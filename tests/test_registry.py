"""Tests of vservo.controllers.registry: names, ``module:Class`` plugins, parameter binding,
errors."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from vservo.controllers import IndirectAdaptiveIBVS, SlotineLiAdaptive, registry
from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    DynamicInput,
    KinematicController,
    ParameterError,
)
from vservo.controllers.registry import RegistryError, available, make_controller, register, resolve
from vservo.experiments.experiment import experiment_from_dict
from vservo.model.robot import Robot

TESTS = Path(__file__).resolve().parent
CONFIG = TESTS.parent / "configs" / "paper_3r.yaml"
PLUGIN = "plugin_controllers:Damping"


@pytest.fixture(autouse=True)
def plugin_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(TESTS))


@pytest.fixture(scope="module")
def paper_config() -> dict:
    return yaml.safe_load(CONFIG.read_text())


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.load("paper_3r")


def kinematic_params(config: dict) -> dict:
    return copy.deepcopy(config["kinematic_loop"]["params"])


def dynamic_params(config: dict) -> dict:
    return copy.deepcopy(config["dynamic_loop"]["params"])


# ------------------------------------------------------------------- resolution
def test_resolve_builtin_names() -> None:
    assert resolve("kinematic", "indirect_adaptive_ibvs") is IndirectAdaptiveIBVS
    assert resolve("dynamic", "slotine_li") is SlotineLiAdaptive


def test_available_lists_builtins() -> None:
    assert available("kinematic")["indirect_adaptive_ibvs"] is IndirectAdaptiveIBVS
    assert available("dynamic")["slotine_li"] is SlotineLiAdaptive
    # a copy: mutating it does not register anything
    available("dynamic")["bogus"] = SlotineLiAdaptive
    assert "bogus" not in available("dynamic")


def test_resolve_module_class_reference() -> None:
    import plugin_controllers

    cls = resolve("dynamic", PLUGIN)
    assert cls is plugin_controllers.Damping
    assert issubclass(cls, DynamicController)


def test_resolve_builtin_by_module_reference() -> None:
    cls = resolve("dynamic", "vservo.controllers.slotine_li:SlotineLiAdaptive")
    assert cls is SlotineLiAdaptive


def test_plugin_controller_instantiates_configures_and_computes(robot: Robot) -> None:
    ctrl = make_controller("dynamic", PLUGIN, {"K": [1.0, 2.0, 3.0]})
    assert ctrl.get_params() == {"K": [1.0, 2.0, 3.0]}
    ctrl.configure(ControllerContext(robot))
    assert ctrl.state_size() == 0
    assert ctrl.initial_state().shape == (0,)
    q, v, u = np.zeros(3), np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.1, 0.1])
    tau, x_dot, diag = ctrl.compute(0.0, np.zeros(0), DynamicInput(q, v, u, np.zeros(3)))
    np.testing.assert_allclose(tau, -np.array([1.0, 2.0, 3.0]) * (v - u))
    assert x_dot.shape == (0,)
    np.testing.assert_allclose(diag["sigma"], v - u)


def test_plugin_controller_runs_in_an_experiment(paper_config: dict) -> None:
    config = copy.deepcopy(paper_config)
    config["dynamic_loop"] = {"type": PLUGIN, "params": {"K": 3.0}}
    config["simulation"]["duration"] = 0.1
    exp = experiment_from_dict(config, "<plugin test>")
    assert type(exp.dynamic).__name__ == "Damping"
    result = exp.run()
    assert result.stop_reason is None
    assert result.t[-1] == pytest.approx(0.1)
    np.testing.assert_allclose(result["tau"], -3.0 * result["sigma"], atol=1e-12)
    assert "a_d" not in result  # the stateless plugin adds no state block


def test_did_you_mean_for_a_misspelled_name() -> None:
    with pytest.raises(RegistryError) as info:
        resolve("dynamic", "slotine_lee")
    message = str(info.value)
    assert "unknown dynamic controller 'slotine_lee'" in message
    assert "Did you mean 'slotine_li'?" in message
    assert "slotine_li," in message.split("Valid: ", 1)[1]
    assert "package.module:Class" in message


def test_misspelled_kinematic_name() -> None:
    with pytest.raises(RegistryError, match="Did you mean 'indirect_adaptive_ibvs'"):
        resolve("kinematic", "indirect_adaptiv_ibvs")


def test_unrelated_name_gets_no_suggestion() -> None:
    with pytest.raises(RegistryError) as info:
        resolve("dynamic", "zzzz")
    assert "Did you mean" not in str(info.value)
    assert "slotine_li," in str(info.value).split("Valid: ", 1)[1]


def test_builtin_name_of_the_other_loop_is_unknown() -> None:
    with pytest.raises(RegistryError, match="unknown kinematic controller 'slotine_li'"):
        resolve("kinematic", "slotine_li")


def test_wrong_loop_class_rejected() -> None:
    with pytest.raises(
        RegistryError,
        match=r"'plugin_controllers:Damping' is not a "
        r"KinematicController subclass",
    ):
        resolve("kinematic", PLUGIN)
    with pytest.raises(RegistryError, match="is not a DynamicController subclass"):
        resolve("dynamic", "vservo.controllers:IndirectAdaptiveIBVS")


@pytest.mark.parametrize(
    "name",
    [
        "plugin_controllers:NotAController",
        "plugin_controllers:damping_factory",
        "collections:OrderedDict",
    ],
)
def test_non_controller_objects_rejected(name: str) -> None:
    with pytest.raises(RegistryError, match="is not a DynamicController subclass"):
        resolve("dynamic", name)


@pytest.mark.parametrize(
    ("name", "detail"),
    [("plugin_controllers:Missing", "Missing"), ("no_such_module_vservo:Foo", "no_such_module")],
)
def test_unimportable_reference(name: str, detail: str) -> None:
    with pytest.raises(RegistryError) as info:
        resolve("dynamic", name)
    assert f"cannot import {name!r}" in str(info.value)
    assert detail in str(info.value)


def test_register_rejects_non_controllers() -> None:
    class Loopless:
        loop = ""

    with pytest.raises(
        RegistryError, match="must subclass KinematicController or DynamicController"
    ):
        register("loopless", Loopless)  # type: ignore[arg-type]


def test_register_a_plugin_by_name(monkeypatch: pytest.MonkeyPatch) -> None:
    import plugin_controllers

    dynamic = registry.CONTROLLERS["dynamic"]
    monkeypatch.setattr(dynamic, "_members", dict(dynamic._members))
    assert register("damping", plugin_controllers.Damping) is plugin_controllers.Damping
    assert resolve("dynamic", "damping") is plugin_controllers.Damping
    assert "damping" in available("dynamic")
    assert "damping" not in available("kinematic")


# ------------------------------------------------------------------- parameters
def test_make_builtins_with_paper_params(paper_config: dict) -> None:
    kin = make_controller("kinematic", "indirect_adaptive_ibvs", kinematic_params(paper_config))
    dyn = make_controller("dynamic", "slotine_li", dynamic_params(paper_config))
    assert isinstance(kin, KinematicController) and isinstance(kin, IndirectAdaptiveIBVS)
    assert isinstance(dyn, SlotineLiAdaptive)
    assert kin.K_k == 2.0
    assert dyn.regressor == "paper_3r"


def test_unknown_param_reported_with_its_name(paper_config: dict) -> None:
    params = dynamic_params(paper_config)
    params["K_DD"] = 3.0
    with pytest.raises(ParameterError) as info:
        make_controller("dynamic", "slotine_li", params)
    exc = info.value
    assert exc.param == "K_DD"
    assert "unknown parameter of SlotineLiAdaptive" in exc.detail
    assert "Did you mean 'K_D'?" in exc.detail
    assert "Valid: a_d0, regressor, K_D, gamma_d" in exc.detail
    assert str(exc).startswith("K_DD: ")


def test_unknown_param_of_a_plugin() -> None:
    with pytest.raises(ParameterError) as info:
        make_controller("dynamic", PLUGIN, {"gain": 1.0})
    assert info.value.param == "gain"
    assert "Valid: K" in info.value.detail


@pytest.mark.parametrize(
    ("loop", "name", "drop", "missing"),
    [
        ("dynamic", "slotine_li", ["a_d0"], "a_d0"),
        ("kinematic", "indirect_adaptive_ibvs", ["a_z0"], "a_z0"),
        ("kinematic", "indirect_adaptive_ibvs", ["a_perp0", "a_z0"], "a_perp0"),
    ],
)
def test_missing_param_reported_with_its_name(
    paper_config: dict, loop: str, name: str, drop: list[str], missing: str
) -> None:
    params = dynamic_params(paper_config) if loop == "dynamic" else kinematic_params(paper_config)
    for key in drop:
        del params[key]
    with pytest.raises(ParameterError) as info:
        make_controller(loop, name, params)
    assert info.value.param == missing
    assert "no default" in info.value.detail


def test_make_controller_with_no_params_uses_defaults() -> None:
    ctrl = make_controller("dynamic", PLUGIN)
    assert ctrl.get_params() == {"K": 1.0}
    with pytest.raises(ParameterError) as info:
        make_controller("dynamic", "slotine_li", None)
    assert info.value.param == "a_d0"


def test_make_controller_unknown_name_is_a_registry_error() -> None:
    with pytest.raises(RegistryError):
        make_controller("dynamic", "nope", {})


@pytest.mark.parametrize("loop", ["kinematic", "dynamic"])
def test_get_set_params_and_clone_round_trip(paper_config: dict, robot: Robot, loop: str) -> None:
    if loop == "kinematic":
        name, params = "indirect_adaptive_ibvs", kinematic_params(paper_config)
        cls = IndirectAdaptiveIBVS
    else:
        name, params = "slotine_li", dynamic_params(paper_config)
        cls = SlotineLiAdaptive
    ctrl = make_controller(loop, name, params)
    got = ctrl.get_params()
    assert list(got) == cls.param_names()
    for key, value in params.items():  # stored unchanged
        assert got[key] == value
    # unspecified parameters keep their defaults
    assert set(got) - set(params) == set(cls.param_names()) - set(params)

    ctrl.configure(ControllerContext(robot, initial_features=np.array([210.0, 0.0, 100.0])))
    clone = ctrl.clone()
    assert type(clone) is cls
    assert clone is not ctrl
    assert clone.get_params() == got
    # a clone is unconfigured: no derived (trailing underscore) attributes
    assert not [a for a in vars(clone) if a.endswith("_")]
    assert [a for a in vars(ctrl) if a.endswith("_")]

    gain = "K_k" if loop == "kinematic" else "K_D"
    assert ctrl.set_params(**{gain: 7.5}) is ctrl
    assert ctrl.get_params()[gain] == 7.5
    assert clone.get_params()[gain] == params[gain]  # the clone is independent
    assert ctrl.clone().get_params()[gain] == 7.5
    # after set_params + configure, the new value is what the controller uses
    ctrl.configure(ControllerContext(robot, initial_features=np.array([210.0, 0.0, 100.0])))
    np.testing.assert_array_equal(getattr(ctrl, gain + "_"), 7.5 * np.eye(3))


def test_set_params_rejects_unknown_names(paper_config: dict) -> None:
    ctrl = make_controller("dynamic", "slotine_li", dynamic_params(paper_config))
    with pytest.raises(ParameterError) as info:
        ctrl.set_params(K_D=3.0, bogus=1)
    assert info.value.param == "bogus"
    assert "valid: a_d0, regressor, K_D, gamma_d" in info.value.detail


def test_param_names_exclude_self() -> None:
    assert SlotineLiAdaptive.param_names() == [
        "a_d0",
        "regressor",
        "K_D",
        "gamma_d",
        "adaptation_bandwidth",
    ]
    assert IndirectAdaptiveIBVS.param_names()[:3] == ["a_perp0", "a_z0", "parameterization"]
