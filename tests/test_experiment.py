"""An experiment configures its loops once per run: the runner build_experiment configured to
check the parameters is the one the first run uses, unless something it was built from changed."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers.indirect_ibvs import IndirectAdaptiveIBVS
from vservo.controllers.slotine_li import SlotineLiAdaptive
from vservo.experiments.experiment import load_experiment
from vservo.experiments.spec import ExperimentSpec
from vservo.simulation.digital import DigitalController


@pytest.fixture
def configures(monkeypatch) -> dict[str, int]:
    """How many times each built-in loop of the paper scenario was configured."""
    count = {"kinematic": 0, "dynamic": 0}
    for cls, loop in ((IndirectAdaptiveIBVS, "kinematic"), (SlotineLiAdaptive, "dynamic")):
        original = cls.configure

        def counted(self, ctx, _original=original, _loop=loop):
            count[_loop] += 1
            return _original(self, ctx)

        monkeypatch.setattr(cls, "configure", counted)
    return count


def short(name: str = "paper_3r.yaml", duration: float = 0.2):
    return ExperimentSpec.load(name).set("simulation.duration", duration).build()


def test_build_and_run_configure_each_loop_once(configures) -> None:
    exp = short()
    assert configures == {"kinematic": 1, "dynamic": 1}
    first = exp.run()
    assert configures == {"kinematic": 1, "dynamic": 1}
    second = exp.run()  # a runner serves one run: the second configures afresh
    assert configures == {"kinematic": 2, "dynamic": 2}
    for name in first.signals:  # and the reused runner gives the same run, bit for bit
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)


def test_a_sampled_run_reuses_its_runner_too(configures) -> None:
    exp = short("paper_3r_camera_60hz.yaml", 0.1)
    exp.run()
    assert configures == {"kinematic": 1, "dynamic": 1}


@pytest.mark.parametrize("edit", ["gain in place", "new loop", "q0 in place", "new q0"])
def test_an_edit_after_building_is_run_not_the_stale_runner(configures, edit) -> None:
    exp, untouched = short(), short()
    if edit == "gain in place":
        exp.dynamic.K_D = 2.0 * np.asarray(exp.dynamic.K_D, float)
    elif edit == "new loop":
        exp.dynamic = exp.dynamic.clone().set_params(K_D=4.0)
    elif edit == "q0 in place":
        exp.q0[0] += 1e-3
    else:
        exp.q0 = exp.q0 + 1e-3
    edited, reference = exp.run(), untouched.run()
    assert not np.array_equal(edited["q"], reference["q"])
    assert configures["dynamic"] == 3  # two builds, and the edited run's own runner


def test_the_digital_controller_takes_the_configured_runner(configures) -> None:
    exp = load_experiment("paper_3r_controller_1khz.yaml")
    DigitalController.from_experiment(exp)
    assert configures == {"kinematic": 1, "dynamic": 1}


def test_a_pickled_experiment_leaves_its_runner_behind() -> None:
    import pickle

    exp = short()
    assert exp._ready
    clone = pickle.loads(pickle.dumps(exp))
    assert clone._ready == []
    np.testing.assert_array_equal(clone.run()["q"], exp.run()["q"])
