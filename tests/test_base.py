"""vservo.controllers.base: the named state layout the built-ins read their state through."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers import IndirectAdaptiveIBVS
from vservo.controllers.base import ParameterError, StateBlock, StateLayout
from vservo.experiments.experiment import load_experiment


def test_a_layout_cuts_the_flat_state_into_named_views() -> None:
    blocks = [StateBlock("p_xyo", [1.0, 2.0]), StateBlock("a_perp", np.arange(4.0)),
              StateBlock("a_z", [9.0])]  # fmt: skip
    layout = StateLayout.of(blocks)
    x = np.concatenate([b.initial for b in blocks])
    p_xyo, a_perp, a_z = layout.split(x)
    assert layout.size == 7 and layout.names == ("p_xyo", "a_perp", "a_z")
    assert p_xyo.tolist() == [1.0, 2.0] and a_z.tolist() == [9.0]
    np.testing.assert_array_equal(a_perp, np.arange(4.0))
    assert np.shares_memory(a_perp, x)  # views, not copies
    assert layout.named(x)["a_z"].tolist() == [9.0]
    assert StateLayout.of([]).size == 0 and StateLayout.of([]).split(x) == ()


@pytest.mark.parametrize("config", ["paper_3r.yaml", "paper_3r_direct_mrac.yaml"])
def test_the_builtins_layout_is_their_declared_state(config) -> None:
    """The loops that used to slice by hand-written offsets read the blocks they declare."""
    runner = load_experiment(config).runner()
    loop = runner.kinematic
    x = runner.initial_state()[runner._sk]
    named = loop.layout_.named(x)
    assert list(named) == [b.name for b in loop.state_blocks()]
    full = runner.initial_state()
    for block in loop.state_blocks():
        np.testing.assert_array_equal(named[block.name], block.initial)
        np.testing.assert_array_equal(named[block.name], full[runner.state_slices[block.name]])


class Capped(IndirectAdaptiveIBVS):
    """A subclass that adds one parameter and forwards the rest with ``**kwargs``."""

    def __init__(self, a_perp0, a_z0, u_max=1.0, **kwargs) -> None:
        super().__init__(a_perp0, a_z0, **kwargs)
        self.u_max = u_max


def test_parameters_forwarded_through_kwargs_are_parameters_too() -> None:
    paper = {"type": "paper_3r", "placement": "above"}
    ctrl = Capped([-5.67, -4.35, 9.82, 7.53], [0.027, 0.021], u_max=2.0,
                  parameterization=paper, K_k=3.0)  # fmt: skip
    names = Capped.param_names()
    assert names[:3] == ["a_perp0", "a_z0", "u_max"]
    assert names[3:] == [n for n in IndirectAdaptiveIBVS.param_names() if n not in names[:3]]
    params = ctrl.get_params()
    assert (params["u_max"], params["parameterization"], params["K_k"]) == (2.0, paper, 3.0)
    twin = ctrl.clone()
    assert type(twin) is Capped and twin is not ctrl and twin.get_params() == params
    assert twin.set_params(K_o=5.0).K_o == 5.0
    with pytest.raises(ParameterError, match="unknown parameter"):
        twin.set_params(K_x=1.0)


def test_a_kwargs_subclass_builds_from_a_config_with_a_prior() -> None:
    """The prior reads the forwarded ``parameterization`` default; ``params`` reach the parent."""
    from vservo.experiments.spec import ExperimentSpec

    spec = ExperimentSpec.load()  # the paper scenario
    params = {k: v for k, v in spec.kinematic_loop.params.items() if k not in ("a_perp0", "a_z0")}
    exp = spec.set({
        "kinematic_loop.type": "test_base:Capped",
        "kinematic_loop.params": {**params, "u_max": 3.0},
        "kinematic_loop.basis": None,
        "kinematic_loop.prior": {"rotate": [["z", 10.0]]},
    }).build()  # fmt: skip
    assert type(exp.kinematic) is Capped and exp.kinematic.u_max == 3.0
    assert exp.kinematic.parameterization == params["parameterization"]
    assert len(exp.kinematic.a_perp0) == 4  # the paper parameterization's prior
