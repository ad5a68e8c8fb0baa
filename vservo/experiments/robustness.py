"""Margin of a scenario: does its verdict survive a perturbation at the level of roundoff?

A scenario whose outcome flips when ``q0`` moves by a micro-radian, or a prior by a part per
million, is tuned to one machine's last bits: another CPU (other BLAS kernels, other rounding)
may see the other outcome. :func:`perturbed` makes such a neighbour of an experiment, and
:func:`verdict` reduces a run to what must not change:

* ``"converged"`` — reached the final time with window RMS errors within the convergence
  thresholds of :mod:`vservo.simulation.metrics`;
* ``"ran"`` — reached the final time without converging;
* ``"stopped: <cause>"`` — stopped early, with the cause of the stop reason without its
  numbers (``"stopped: step size underflow"``, ``"stopped: estimated feature Jacobian
  singular"``...), so the same failure at a slightly other time is the same verdict.

The test suite reruns every shipped config this way (``tests/test_robustness.py``).
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import numpy as np

from vservo.experiments.experiment import Experiment

__all__ = ["PRIOR_PARAMS", "perturbed", "verdict"]

PRIOR_PARAMS = (
    "a_perp0",
    "a_z0",
    "a_d0",
    "p_xyo0",
    "focal",
    "beta",
    "phi0",
    "position",
    "principal_point",
    "rotation",
)
"""Controller parameters that hold a prior belief (initial estimates, believed camera)."""


def _scaled(value: Any, rng: np.random.Generator, size: float) -> Any:
    """Every number in ``value`` (nested lists) times ``1 + size · N(0, 1)``; strings kept."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int | float):
        return float(value) * (1.0 + size * rng.standard_normal())
    if isinstance(value, list | tuple):
        return [_scaled(v, rng, size) for v in value]
    if isinstance(value, np.ndarray):
        return value * (1.0 + size * rng.standard_normal(value.shape))
    return value


def perturbed(exp: Experiment, seed: int, size: float = 1e-6) -> Experiment:
    """A neighbour of ``exp``: ``q0 + size · N(0, 1)`` [rad] and priors ``× (1 + size · N(0, 1))``.

    The priors are the parameters of both loops named in :data:`PRIOR_PARAMS` (after priors by
    meaning were resolved into vectors). ``exp`` itself is not changed.
    """
    rng = np.random.default_rng(seed)
    q0 = exp.q0 + size * rng.standard_normal(exp.q0.shape)
    loops = []
    for controller in (exp.kinematic, exp.dynamic):
        params = controller.get_params()
        changed = {k: _scaled(v, rng, size) for k, v in params.items() if k in PRIOR_PARAMS}
        loops.append(controller.clone().set_params(**changed))
    return dataclasses.replace(exp, q0=q0, kinematic=loops[0], dynamic=loops[1])


def verdict(summary: dict[str, Any]) -> str:
    """``"converged"``, ``"ran"`` or ``"stopped: <cause>"`` of a run's summary (module docs)."""
    reason = summary.get("stop_reason")
    if reason:
        cause = re.sub(r"\s*\([^)]*\)", "", str(reason)).split(" at t = ")[0].strip()
        return f"stopped: {cause}"
    return "converged" if summary.get("converged") else "ran"
