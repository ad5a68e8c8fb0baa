"""CascadeRunner: state layout, name clashes, stop conditions, reporting of true values."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from vservo.controllers import StateBlock
from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.experiment import experiment_from_dict, load_experiment
from vservo.model.camera import Camera, SphereTarget, rotation_from_sequence
from vservo.model.robot import Robot
from vservo.simulation.integrators import make_integrator


class _Clashing:
    """Mixin: a dynamic loop that reports a diagnostic the kinematic loop also reports."""

    def compute(self, t, x, inp):
        tau, x_dot, diag = super().compute(t, x, inp)
        return tau, x_dot, {**diag, "e_o": np.zeros(2)}


def test_layout_names_every_block_and_initial_state_is_flat():
    runner = load_experiment().runner()
    assert list(runner.state_slices) == ["p_xyo", "a_perp", "a_z", "a_d"]
    x0 = runner.initial_state()
    assert x0.size == runner.state_size == 3 + 3 + 2 + 4 + 2 + 6
    np.testing.assert_array_equal(x0[runner.state_slices["a_perp"]], [-5.67, -4.35, 9.82, 7.53])
    assert runner.rhs(0.0, x0).shape == x0.shape


def test_diagnostic_clash_between_loops_is_a_config_error():
    from vservo.controllers import SlotineLiAdaptive

    class Clashing(_Clashing, SlotineLiAdaptive):
        pass

    exp = load_experiment()
    exp.dynamic = Clashing(**exp.dynamic.get_params())
    with pytest.raises(
        ValueError,
        match=r"diagnostic 'e_o' of the dynamic loop \(Clashing\) clashes with a signal of the "
        "kinematic loop: rename it",
    ):
        exp.runner()


def test_a_diagnostic_named_like_a_runner_signal_is_refused_naming_the_runner():
    from vservo.controllers import SlotineLiAdaptive

    class Shadowing(SlotineLiAdaptive):
        def compute(self, t, x, inp):
            tau, x_dot, diag = super().compute(t, x, inp)
            return tau, x_dot, {**diag, "tau": tau}

    exp = load_experiment()
    exp.dynamic = Shadowing(**exp.dynamic.get_params())
    with pytest.raises(ValueError, match=r"'tau' of the dynamic loop .* signal of the runner"):
        exp.runner()


def test_each_loop_owns_its_signals_in_the_result():
    exp = load_experiment()
    exp.duration = 0.05
    result = exp.run()
    sources = result.summary["signal_sources"]
    assert sources["kinematic"][:3] == ["p_xyo", "a_perp", "a_z"]  # state blocks first
    assert "jacobian_ratio" in sources["kinematic"]  # then its diagnostics
    assert sources["dynamic"] == ["a_d", "sigma"]
    assert set(result.loop_signals("dynamic")) == {"a_d", "sigma"}
    assert not set(sources["kinematic"]) & set(sources["dynamic"])
    assert "q" not in result.loop_signals("kinematic")  # the runner's own
    with pytest.raises(ValueError, match="loop must be"):
        result.loop_signals("plant")


def test_state_block_clash_is_reported():
    from vservo.controllers import SlotineLiAdaptive

    class Reusing(SlotineLiAdaptive):
        def state_blocks(self):
            return [StateBlock("a_z", self.a_d0_)]

    exp = load_experiment()
    exp.dynamic = Reusing(**exp.dynamic.get_params())
    with pytest.raises(ValueError, match="state block name 'a_z' is already used"):
        exp.runner()


def test_target_behind_camera_at_start_is_a_config_error(tmp_path):
    data, _ = load_yaml(None)
    data = copy.deepcopy(data)
    data["camera"]["rotation"] = [["x", 0.0]]  # looking up, away from the arm below
    with pytest.raises(ConfigError, match="behind the camera"):
        experiment_from_dict(data, "away.yaml")


def test_leaving_the_image_stops_with_reason_and_keeps_data():
    exp = load_experiment()
    exp.camera = Camera(
        np.array([581.816, 581.816]),
        np.zeros(2),
        rotation_from_sequence([("x", 180.0)]),
        np.array([0.0, 0.0, 1.0]),
        np.array([[150.0, 230.0], [-20.0, 20.0]]),
    )
    exp.duration = 5.0
    exp.integrator = make_integrator("adaptive")
    result = exp.run()
    assert result.stop_reason is not None and "outside the image" in result.stop_reason
    assert 0.0 < result.t[-1] < 5.0
    assert np.all(np.isfinite(result["p_v"]))
    assert result.summary["converged"] is False


def test_true_parameters_are_reported_not_used():
    runner = load_experiment().runner()
    truth = runner.true_parameters()
    np.testing.assert_allclose(truth["a_perp"], [15.127216, 15.127216, 0.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(truth["a_z"], [0.026, 0.026])
    np.testing.assert_allclose(truth["a_d"][4], 9.92772)


def test_nominal_robot_must_match_the_plant_size():
    from vservo.simulation.runner import CascadeRunner

    exp = load_experiment()
    with pytest.raises(ValueError, match="joints"):
        CascadeRunner(
            exp.plant,
            exp.camera,
            SphereTarget(beta=0.1),
            exp.reference,
            exp.kinematic.clone(),
            exp.dynamic.clone(),
            exp.q0,
            nominal=Robot.load("ur5"),
        )


def test_torques_beyond_the_urdf_effort_limits_are_flagged():
    from vservo import load_experiment

    exp = load_experiment("panda_camera_only.yaml")
    runner = exp.runner()
    flagged = runner._over_effort([100.0, 0.0, 0.0, 87.0, 13.0, 0.0, -0.0])
    assert flagged == {"panda_joint1": [100.0, 87.0], "panda_joint5": [13.0, 12.0]}
    exp.duration = 0.05
    summary = exp.run().summary
    assert summary["over_effort_limit"] == {}  # the shipped scene stays within them


@pytest.mark.parametrize("config", ["paper_3r.yaml", "panda_camera_only.yaml"])
def test_a_runner_pickles_and_comes_back_with_its_compiled_rhs(config):
    """Runners go to worker processes; the compiled rhs (closures over kernels, views of
    Pinocchio's data) is left out of the pickle and bound again on loading."""
    import pickle

    runner = load_experiment(config).runner()
    x = runner.initial_state()
    x[runner.plant.n : 2 * runner.plant.n] = 0.1
    loaded = pickle.loads(pickle.dumps(runner))
    assert (loaded._compiled is None) == (runner._compiled is None)
    if runner._compiled is not None:
        assert loaded._compiled.runner is loaded and loaded._compiled.data is loaded._data
    np.testing.assert_array_equal(loaded.rhs(0.4, x), runner.rhs(0.4, x))
