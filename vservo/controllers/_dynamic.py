"""Helpers shared by the dynamic-loop built-ins (parameter validation, nominal dynamics)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from vservo.controllers.base import ControllerContext, ParameterError
from vservo.controllers.gains import as_vector
from vservo.model.dynamic_regressors import DynamicRegressor, make_dynamic_regressor
from vservo.model.robot import Robot

__all__ = ["NominalDynamics", "build_regressor", "positive_vector"]


def build_regressor(spec, ctx: ControllerContext, param: str = "regressor") -> DynamicRegressor:
    """A :class:`DynamicRegressor` from a config spec (or an instance); errors name ``param``."""
    if isinstance(spec, DynamicRegressor):
        return spec
    try:
        return make_dynamic_regressor(spec, ctx.robot)
    except ValueError as exc:
        raise ParameterError(param, str(exc)) from exc


def positive_vector(value, size: int, name: str, strict: bool = False) -> np.ndarray:
    """A scalar (broadcast to ``size``) or ``size`` numbers, all ``≥ 0`` (``> 0`` if strict)."""
    if np.ndim(value) == 0:
        try:
            value = np.full(size, float(value))
        except (TypeError, ValueError) as exc:
            raise ParameterError(name, f"expected a number or {size} numbers") from exc
    vec = as_vector(value, size, name)
    if (np.any(vec <= 0.0)) if strict else np.any(vec < 0.0):
        raise ParameterError(name, f"must be {'>' if strict else '>='} 0, got {vec.tolist()}")
    return vec


class NominalDynamics:
    """Inverse dynamics ``M(q) a + C(q, v) v + g(q)`` of the nominal robot (one rnea call).

    Owns its ``pin.Data`` (a scratch workspace: results depend only on the arguments).
    """

    def __init__(self, robot: Robot) -> None:
        self.model = robot.model
        self.data = robot.new_data()

    def inverse(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``M(q) a + C(q, v) v + g(q)`` [N·m], a fresh array."""
        return pin.rnea(self.model, self.data, q, v, a).copy()
