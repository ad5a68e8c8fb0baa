"""Controllers (and a regressor) defined outside vservo, for the ``module:Class`` registry tests.

Importable as ``plugin_controllers`` when ``tests/`` is on ``sys.path`` (pytest puts it there;
the tests also prepend it explicitly).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    DynamicInput,
    StateBlock,
)
from vservo.controllers.gains import as_spd_matrix
from vservo.model.dynamic_regressors import FullInertial

__all__ = ["Damping", "NotAController", "ScaledFull", "damping_factory"]


class Damping(DynamicController):
    """Stateless damping on the velocity error: ``τ = −K σ`` with ``σ = θ̇ − u``.

    Parameters
    ----------
    K : gain (n×n)
        Damping [N·m·s/rad].
    """

    def __init__(self, K=1.0) -> None:
        self.K = K

    def configure(self, ctx: ControllerContext) -> None:
        self.K_ = as_spd_matrix(self.K, ctx.n, "K")

    def state_blocks(self) -> list[StateBlock]:
        return []

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        sigma = inp.v - inp.u
        return -(self.K_ @ sigma), np.zeros(0), {"sigma": sigma}


class NotAController:
    """A class that is not a controller."""


def damping_factory() -> Damping:
    """A function, not a class."""
    return Damping()


class ScaledFull(FullInertial):
    """A dynamic regressor defined outside vservo (the full inertial one, renamed)."""
