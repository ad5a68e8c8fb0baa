"""Helpers for the compare/sweep tests: controllers that raise or overflow mid-run, tiny configs.

Importable as ``sweep_helpers`` when ``tests/`` is on ``sys.path`` (pytest puts it there; the
Dask tests put it on the workers' ``PYTHONPATH``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vservo.controllers.base import ControllerContext, DynamicController, DynamicInput, StateBlock
from vservo.experiments.spec import ExperimentSpec
from vservo.experiments.sweep import SweepEffect

__all__ = ["Exploding", "GainEffect", "Overflowing", "sweep_data", "tiny_base"]


class GainEffect(SweepEffect):
    """A plugin sweep effect: the kinematic gain ``K_k`` becomes the value times ``factor``."""

    unit = "1/s"
    options = ("factor",)

    def apply(self, spec: ExperimentSpec, value: Any, options: dict[str, Any]) -> ExperimentSpec:
        return spec.set("kinematic_loop.params.K_k", float(value) * options.get("factor", 1.0))


class Exploding(DynamicController):
    """Damping ``τ = −σ`` that raises ``RuntimeError`` once ``t >= at`` [s]."""

    def __init__(self, at: float = 0.05) -> None:
        self.at = at

    def configure(self, ctx: ControllerContext) -> None:
        self.n_ = ctx.n

    def state_blocks(self) -> list[StateBlock]:
        return []

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        if t >= self.at:
            raise RuntimeError(f"boom at t = {t:.3f}")
        return -(inp.v - inp.u), np.zeros(0), {}


class Overflowing(Exploding):
    """Damping whose torque overflows to ``inf`` (a numpy RuntimeWarning) once ``t >= at``."""

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        tau = -(inp.v - inp.u)
        if t >= self.at:
            tau = np.full(self.n_, 1e300) * 1e300
        return tau, np.zeros(0), {}


def tiny_base(duration: float = 0.3) -> dict[str, Any]:
    """Overrides that make the paper scenario a fast test run."""
    return {
        "simulation": {
            "duration": duration,
            "integrator": "adaptive",
            "record_dt": 0.01,
            "metrics_window": duration / 2,
        }
    }


def sweep_data(duration: float = 0.3, **extra) -> dict:
    """A tiny sweep: two variants, a grid of two misalignments and a random focal error."""
    data = {
        "name": "tiny",
        "base": "paper_3r.yaml",
        "overrides": tiny_base(duration),
        "seed": 11,
        "variants": {
            "cascade": {},
            "computed torque": {"dynamic_loop": {"type": "computed_torque"}},
        },
        "parameters": {
            "misalignment": {
                "values": [90.0, 120.0],
                "effect": "paper_camera_angle",
                "prior_angle": 120.0,
            },
            "focal_error": {"uniform": [-0.1, 0.1], "effect": "prior_focal_error"},
        },
    }
    data.update(extra)
    return data
