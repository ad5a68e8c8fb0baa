"""vservo.controllers.base: the named state layout the built-ins read their state through."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.controllers.base import StateBlock, StateLayout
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
